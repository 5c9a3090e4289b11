// FP16-weight GEMM: binary16 conversion, packing, the driver (16-column panels x 6-row tiles,
// panels split over the pool), the portable scalar tile, the shared epilogue (gemm_f16w.h).
#include <cstring>

#include "activation.h"
#include "gemm_f16w_ukernel.h"
#include "osmi/kernels/dispatch.h"
#include "osmi/kernels/gemm_f16w.h"
#include "osmi/kernels/thread_pool.h"

namespace osmi::kernels {

// Bit-exact round-to-nearest-even (F. Giesen's float_to_half_fast3_rtne): normal results round
// by integer carry into the exponent; subnormal ones by adding a float whose ulp is 2^-24, so
// the FPU's own RNE does the rounding (the sum is a normal float, so FTZ/DAZ cannot touch it).
uint16_t f32_to_f16_bits(float v) {
  uint32_t f;
  std::memcpy(&f, &v, 4);
  const uint32_t sign = f & 0x80000000u;
  f ^= sign;
  uint16_t o;
  if (f >= (127u + 16u) << 23) {  // >= 65536, inf or NaN
    o = f > (255u << 23) ? 0x7e00 : 0x7c00;
  } else if (f < (113u << 23)) {  // < 2^-14: FP16 subnormal or zero
    const uint32_t magic_bits = ((127u - 15u) + (23u - 10u) + 1u) << 23;  // 0.5f
    float mf, vf;
    std::memcpy(&mf, &magic_bits, 4);
    std::memcpy(&vf, &f, 4);
    vf += mf;
    uint32_t r;
    std::memcpy(&r, &vf, 4);
    o = uint16_t(r - magic_bits);
  } else {
    const uint32_t mant_odd = (f >> 13) & 1u;
    f += (uint32_t(15 - 127) << 23) + 0xfffu;  // rebias (wraps as intended), add half-ulp - 1
    f += mant_odd;                              // ties to even
    o = uint16_t(f >> 13);
  }
  return uint16_t(o | (sign >> 16));
}

float f16_bits_to_f32(uint16_t h) {
  const uint32_t sign = uint32_t(h & 0x8000u) << 16;
  const uint32_t exp = (h >> 10) & 0x1fu, mant = h & 0x3ffu;
  uint32_t bits;
  if (exp == 0) {
    // Subnormal (or zero): mant * 2^-24, exact in FP32 and at least 2^-24, so never flushed.
    const float v = float(mant) * 5.9604644775390625e-8f;
    std::memcpy(&bits, &v, 4);
    bits |= sign;
  } else if (exp == 31) {
    bits = sign | 0x7f800000u | (mant << 13);
  } else {
    bits = sign | ((exp + 112u) << 23) | (mant << 13);
  }
  float out;
  std::memcpy(&out, &bits, 4);
  return out;
}

namespace detail {

void f16w_tile_scalar(const float* const rows[kF16wMr], int k, const uint16_t* panel,
                      float out[kF16wMr][16]) {
  for (int r = 0; r < kF16wMr; ++r)
    for (int j = 0; j < 16; ++j) out[r][j] = 0.0f;
  float b[16];
  for (int kk = 0; kk < k; ++kk, panel += 16) {
    for (int j = 0; j < 16; ++j) b[j] = f16_bits_to_f32(panel[j]);
    for (int r = 0; r < kF16wMr; ++r) {
      const float a = rows[r][kk];
      for (int j = 0; j < 16; ++j) out[r][j] += a * b[j];
    }
  }
}

}  // namespace detail

namespace {

struct F16wJob {
  detail::F16wTileFn tile;
  int m, n, k;
  const float* x;
  int ldx;
  const uint16_t* w;
  float* y;
  int ldy;
  const GemmEpilogue* ep;
};

void run_panel(const F16wJob& j, int p) {
  constexpr int mr = detail::kF16wMr;
  const uint16_t* panel = j.w + size_t(p) * 16 * j.k;
  const int c0 = 16 * p, nc = j.n - c0 < 16 ? j.n - c0 : 16;
  const GemmEpilogue& ep = *j.ep;
  float out[mr][16];
  for (int i0 = 0; i0 < j.m; i0 += mr) {
    const int rows = j.m - i0 < mr ? j.m - i0 : mr;
    const float* rp[mr];
    for (int r = 0; r < mr; ++r) rp[r] = j.x + size_t(i0 + (r < rows ? r : rows - 1)) * j.ldx;
    j.tile(rp, j.k, panel, out);
    for (int r = 0; r < rows; ++r) {
      float* yr = j.y + size_t(i0 + r) * j.ldy + c0;
      const float* res = ep.residual ? ep.residual + size_t(i0 + r) * ep.ldr + c0 : nullptr;
      for (int c = 0; c < nc; ++c) {
        float v = out[r][c];
        if (ep.bias) v += ep.bias[c0 + c];
        v = apply_act(v, ep.act, ep.slope);
        if (res) v += res[c];
        yr[c] = v;
      }
    }
  }
}

}  // namespace

bool pack_weight_nk_f16(int n, int k, const float* w, uint16_t* packed) {
  bool ok = true;
  const int np = (n + 15) / 16;
  for (int p = 0; p < np; ++p)
    for (int kk = 0; kk < k; ++kk)
      for (int j = 0; j < 16; ++j) {
        const int row = 16 * p + j;
        const uint16_t h = row < n ? f32_to_f16_bits(w[size_t(row) * k + kk]) : uint16_t(0);
        ok &= (h & 0x7c00u) != 0x7c00u;  // exponent all ones: overflowed, inf or NaN
        packed[(size_t(p) * k + kk) * 16 + j] = h;
      }
  return ok;
}

GemmF16wPath gemm_f16w_path() {
#if defined(__aarch64__)
  if (active_isa() == Isa::Neon) return GemmF16wPath::Neon;
#endif
  return GemmF16wPath::Scalar;
}

const char* gemm_f16w_path_name(GemmF16wPath p) {
  return p == GemmF16wPath::Neon ? "neon_fcvtl" : "scalar";
}

void gemm_packed_f16w(int m, int n, int k, const float* x, int ldx, const uint16_t* packed_w,
                      float* y, int ldy, const GemmEpilogue& ep, ThreadPool* pool) {
  if (m < 1 || n < 1 || k < 1) return;
  detail::F16wTileFn tile = &detail::f16w_tile_scalar;
#if defined(__aarch64__)
  if (gemm_f16w_path() == GemmF16wPath::Neon) tile = &detail::f16w_tile_neon;
#endif
  const F16wJob job{tile, m, n, k, x, ldx, packed_w, y, ldy, &ep};
  const int np = (n + 15) / 16;
  if (pool && pool->threads() > 1 && np > 1)
    pool->parallel_for(np, [&](int p) { run_panel(job, p); });
  else
    for (int p = 0; p < np; ++p) run_panel(job, p);
}

}  // namespace osmi::kernels
