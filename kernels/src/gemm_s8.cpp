// Int8 GEMM: packing, the driver (16-column panels x 4-row tiles, panels split over the pool),
// the portable scalar tile and the run-time choice of tile (gemm_s8.h).
#include <cstring>

#include "gemm_s8_ukernel.h"
#include "osmi/kernels/dispatch.h"
#include "osmi/kernels/gemm_s8.h"
#include "osmi/kernels/thread_pool.h"

namespace osmi::kernels {
namespace detail {

void s8_tile_scalar(const int8_t* const rows[kS8Mr], int k, const int8_t* panel,
                    int32_t out[kS8Mr][16]) {
  for (int r = 0; r < kS8Mr; ++r)
    for (int j = 0; j < 16; ++j) out[r][j] = 0;
  const int groups = (k + 3) / 4;
  for (int g = 0; g < groups; ++g) {
    const int8_t* b = panel + size_t(g) * 64;
    for (int t = 0; t < 4 && 4 * g + t < k; ++t)
      for (int r = 0; r < kS8Mr; ++r) {
        const int32_t a = rows[r][4 * g + t];
        for (int j = 0; j < 16; ++j) out[r][j] += a * b[4 * j + t];
      }
  }
}

}  // namespace detail

namespace {

int panels(int n) { return (n + 15) / 16; }
int groups(int k) { return (k + 3) / 4; }

bool sizes_ok(int m, int n, int k, int ldx, int ldy) {
  return m >= 1 && n >= 1 && k >= 1 && k <= kGemmS8MaxK && ldx >= k && ldy >= n;
}

detail::S8TileFn tile_for(GemmS8Path p) {
  switch (p) {
#if defined(__aarch64__)
    case GemmS8Path::NeonDotProd: return &detail::s8_tile_neon_dotprod;
    case GemmS8Path::Neon: return &detail::s8_tile_neon;
#endif
    default: return &detail::s8_tile_scalar;
  }
}

struct S8Job {
  detail::S8TileFn tile;
  int m, n, k;
  const int8_t* x;
  int ldx;
  const int8_t* w;
  int32_t* y;  // exactly one of y / yf is set
  int ldy;
  const float *xs, *ws, *bias;
  float* yf;
};

// One 16-column panel, every row tile.
void run_panel(const S8Job& j, int p) {
  const int8_t* panel = j.w + size_t(p) * groups(j.k) * 64;
  const int c0 = 16 * p, nc = j.n - c0 < 16 ? j.n - c0 : 16;
  int32_t out[detail::kS8Mr][16];
  for (int i0 = 0; i0 < j.m; i0 += detail::kS8Mr) {
    const int rows = j.m - i0 < detail::kS8Mr ? j.m - i0 : detail::kS8Mr;
    const int8_t* rp[detail::kS8Mr];
    for (int r = 0; r < detail::kS8Mr; ++r)
      rp[r] = j.x + size_t(i0 + (r < rows ? r : rows - 1)) * j.ldx;
    j.tile(rp, j.k, panel, out);
    for (int r = 0; r < rows; ++r) {
      const size_t row = size_t(i0 + r) * j.ldy + c0;
      if (j.y) {
        std::memcpy(j.y + row, out[r], sizeof(int32_t) * nc);
      } else {
        for (int c = 0; c < nc; ++c) {
          const float v = float(out[r][c]) * (j.xs[i0 + r] * j.ws[c0 + c]);
          j.yf[row + c] = j.bias ? v + j.bias[c0 + c] : v;
        }
      }
    }
  }
}

void run(const S8Job& j, ThreadPool* pool) {
  const int np = panels(j.n);
  if (pool && pool->threads() > 1 && np > 1)
    pool->parallel_for(np, [&](int p) { run_panel(j, p); });
  else
    for (int p = 0; p < np; ++p) run_panel(j, p);
}

}  // namespace

size_t packed_weight_s8_bytes(int n, int k) {
  if (n < 1 || k < 1) return 0;
  return size_t(panels(n)) * 16 * size_t(groups(k)) * 4;
}

bool pack_weight_s8(int n, int k, const int8_t* w, int8_t* packed) {
  if (n < 1 || k < 1 || k > kGemmS8MaxK) return false;
  const int g_n = groups(k);
  for (int p = 0; p < panels(n); ++p)
    for (int g = 0; g < g_n; ++g) {
      int8_t* dst = packed + (size_t(p) * g_n + g) * 64;
      for (int j = 0; j < 16; ++j)
        for (int t = 0; t < 4; ++t) {
          const int row = 16 * p + j, col = 4 * g + t;
          dst[4 * j + t] = (row < n && col < k) ? w[size_t(row) * k + col] : int8_t(0);
        }
    }
  return true;
}

GemmS8Path gemm_s8_path() {
  if (active_isa() != Isa::Neon) return GemmS8Path::Scalar;
#if defined(__aarch64__)
  return (arm_features_active() & kArmDotProd) ? GemmS8Path::NeonDotProd : GemmS8Path::Neon;
#else
  return GemmS8Path::Scalar;  // armv7: no int8 NEON tile (the model runs FP32)
#endif
}

const char* gemm_s8_path_name(GemmS8Path p) {
  switch (p) {
    case GemmS8Path::Scalar: return "scalar";
    case GemmS8Path::Neon: return "neon";
    case GemmS8Path::NeonDotProd: return "neon_dotprod";
  }
  return "?";
}

bool gemm_s8(int m, int n, int k, const int8_t* x, int ldx, const int8_t* packed_w, int32_t* y,
             int ldy, ThreadPool* pool) {
  if (!sizes_ok(m, n, k, ldx, ldy)) return false;
  run(S8Job{tile_for(gemm_s8_path()), m, n, k, x, ldx, packed_w, y, ldy, nullptr, nullptr,
            nullptr, nullptr},
      pool);
  return true;
}

bool gemm_s8_dequant(int m, int n, int k, const int8_t* x, int ldx, const int8_t* packed_w,
                     const float* x_scale, const float* w_scale, const float* bias, float* y,
                     int ldy, ThreadPool* pool) {
  if (!sizes_ok(m, n, k, ldx, ldy) || !x_scale || !w_scale) return false;
  run(S8Job{tile_for(gemm_s8_path()), m, n, k, x, ldx, packed_w, nullptr, ldy, x_scale, w_scale,
            bias, y},
      pool);
  return true;
}

void gemm_s8_ref(int m, int n, int k, const int8_t* x, int ldx, const int8_t* w, int32_t* y,
                 int ldy) {
  for (int i = 0; i < m; ++i)
    for (int j = 0; j < n; ++j) {
      int32_t acc = 0;
      for (int kk = 0; kk < k; ++kk) acc += int32_t(x[size_t(i) * ldx + kk]) * w[size_t(j) * k + kk];
      y[size_t(i) * ldy + j] = acc;
    }
}

}  // namespace osmi::kernels
