// Flash-style attention core over the vexp_simd.h traits (private; instantiated per ISA in
// flash_attention__<isa>.cpp).
//
// For one head and a chunk of query rows: walk the keys in blocks of KB = KV*N; for each group
// of MR query rows compute the MR x KB score block S = (Q K^T) * scale in registers (K is
// pre-transposed to [lk_pad/64][d][64] so a key block is KV vector loads per d from one
// contiguous stream, the Q element a
// broadcast: a GEMM micro-tile), then the online softmax: m' = max(m, rowmax S), P = exp(S - m'),
// l = l * exp(m - m') + rowsum P, O = O * exp(m - m') + P V (O accumulates in the output rows,
// MR x DV vectors at a time). Only one MR x KB block of scores exists at any time (on the stack);
// O is divided by l after the last block. Key block outer, row groups inner, so a K/V block is
// reused from L1/L2 by every row group of the chunk.
#pragma once
#include <algorithm>
#include <limits>

#include "attention_isa.h"
#include "vexp_simd.h"

namespace osmi::kernels {
namespace {

constexpr int kFlashMaxRows = 48;  // query rows per chunk (attention_heads splits on this)

// O rows (r < rows) = alpha_r * O + P[:, 0..kn) V[k0.., c0..c0+DV*N) (alpha ignored if first).
template <typename T, int MR, int DV, int KB>
inline void flash_pv(const float (*p)[KB], const float* alpha, bool first, int kn,
                     const float* v, int ldv, float* const* orow, int rows, int c0) {
  using V = typename T::V;
  V acc[MR][DV];
#pragma GCC unroll 8
  for (int r = 0; r < MR; ++r)
#pragma GCC unroll 8
    for (int c = 0; c < DV; ++c)
      acc[r][c] = first ? T::zero()
                        : T::mul(T::load(orow[r] + c0 + c * T::N), T::set1(alpha[r]));
  for (int j = 0; j < kn; ++j) {
    const float* vj = v + static_cast<size_t>(j) * ldv + c0;
    V vv[DV];
#pragma GCC unroll 8
    for (int c = 0; c < DV; ++c) vv[c] = T::load(vj + c * T::N);
#pragma GCC unroll 8
    for (int r = 0; r < MR; ++r) {
      const V pb = T::set1(p[r][j]);
#pragma GCC unroll 8
      for (int c = 0; c < DV; ++c) acc[r][c] = T::fma(pb, vv[c], acc[r][c]);
    }
  }
  // Constant trip counts wherever acc is indexed: a run-time `r < rows` loop gave the tile a
  // memory home (170-195 vector stack stores in the AVX-512/AVX2 instantiations before).
#pragma GCC unroll 8
  for (int r = 0; r < MR; ++r)
    if (r < rows)
#pragma GCC unroll 8
      for (int c = 0; c < DV; ++c) T::store(orow[r] + c0 + c * T::N, acc[r][c]);
}

// One key block for one group of up to MR rows. m, l: the rows' running max and denominator.
template <typename T, int MR, int KV>
inline void flash_block(const FlashArgs& a, const float* const* qrow, float* const* orow, int rows,
                        const float* kt, const float* v, int k0, float* m, float* l) {
  using V = typename T::V;
  constexpr int N = T::N, KB = KV * N;
  const int kn = std::min(KB, a.lk - k0);
  V acc[MR][KV];
#pragma GCC unroll 8
  for (int r = 0; r < MR; ++r)
#pragma GCC unroll 8
    for (int c = 0; c < KV; ++c) acc[r][c] = T::zero();
  for (int d = 0; d < a.dh; ++d) {
    const float* kd = kt + (static_cast<size_t>(k0 / 64) * a.dh + d) * 64 + k0 % 64;
    V kv[KV];
#pragma GCC unroll 8
    for (int c = 0; c < KV; ++c) kv[c] = T::load(kd + c * N);
#pragma GCC unroll 8
    for (int r = 0; r < MR; ++r) {
      const V qb = T::set1(qrow[r][d]);
#pragma GCC unroll 8
      for (int c = 0; c < KV; ++c) acc[r][c] = T::fma(qb, kv[c], acc[r][c]);
    }
  }
  alignas(64) float p[MR][KB];
  float alpha[MR];
  const V scale = T::set1(a.scale);
  constexpr float kNegInf = -std::numeric_limits<float>::infinity();
#pragma GCC unroll 8
  for (int r = 0; r < MR; ++r) {
#pragma GCC unroll 8
    for (int c = 0; c < KV; ++c) T::store(p[r] + c * N, T::mul(acc[r][c], scale));
    for (int j = kn; j < KB; ++j) p[r][j] = kNegInf;  // padding keys (K^T holds zeros there)
    V mv = T::load(p[r]);
#pragma GCC unroll 8
    for (int c = 1; c < KV; ++c) mv = T::max(mv, T::load(p[r] + c * N));
    const float mnew = std::max(m[r], T::hmax(mv));
    alpha[r] = vexp<F32x1>(m[r] - mnew);  // 0 on the first block (m = -inf)
    const V mn = T::set1(mnew);
    V sum = T::zero();
#pragma GCC unroll 8
    for (int c = 0; c < KV; ++c) {
      const V e = vexp<T>(T::sub(T::load(p[r] + c * N), mn));
      T::store(p[r] + c * N, e);
      sum = T::add(sum, e);
    }
    l[r] = l[r] * alpha[r] + T::hsum(sum);
    m[r] = mnew;
  }
  const bool first = k0 == 0;
  const int nv = a.dh / N;
  int c0 = 0;
  // MR x DV accumulators must stay in registers: 4 vectors per row only for short row tiles.
  if constexpr (MR * 4 <= 24)
    for (; c0 + 4 <= nv; c0 += 4) flash_pv<T, MR, 4, KB>(p, alpha, first, kn, v + static_cast<size_t>(k0) * a.ldv, a.ldv, orow, rows, c0 * N);
  for (; c0 + 2 <= nv; c0 += 2) flash_pv<T, MR, 2, KB>(p, alpha, first, kn, v + static_cast<size_t>(k0) * a.ldv, a.ldv, orow, rows, c0 * N);
  for (; c0 < nv; ++c0) flash_pv<T, MR, 1, KB>(p, alpha, first, kn, v + static_cast<size_t>(k0) * a.ldv, a.ldv, orow, rows, c0 * N);
}

// Rows [q0, q1) of head `head` (q1 - q0 <= kFlashMaxRows); needs dh % T::N == 0.
template <typename T, int MR, int KV>
void flash_rows(const FlashArgs& a, int head, int q0, int q1) {
  constexpr int KB = KV * T::N;
  static_assert(64 % KB == 0, "lk_pad is a multiple of 64");
  const size_t hoff = static_cast<size_t>(head) * a.dh;
  const float* kt = a.kt + hoff * a.lk_pad;
  const float* v = a.v + static_cast<size_t>(head) * a.v_head;
  // Running max / denominator per row; slots past q1 - q0 belong to the padding rows of the
  // last group (kFlashMaxRows is a multiple of MR, so they stay inside the array).
  static_assert(kFlashMaxRows % MR == 0);
  float m[kFlashMaxRows], l[kFlashMaxRows];
  for (int i = 0; i < kFlashMaxRows; ++i) m[i] = -std::numeric_limits<float>::infinity(), l[i] = 0.0f;
  for (int k0 = 0; k0 < a.lk; k0 += KB) {
    for (int g = q0; g < q1; g += MR) {
      const int rows = std::min(MR, q1 - g);
      // Rows past the end reuse the last real row's pointers (computed, never stored).
      const float* qrow[MR];
      float* orow[MR];
#pragma GCC unroll 8
      for (int r = 0; r < MR; ++r) {
        const size_t i = static_cast<size_t>(g + std::min(r, rows - 1));
        qrow[r] = a.q + i * a.ldq + hoff;
        orow[r] = a.o + i * a.ldo + hoff;
      }
      flash_block<T, MR, KV>(a, qrow, orow, rows, kt, v, k0, m + (g - q0), l + (g - q0));
    }
  }
  for (int i = q0; i < q1; ++i) {
    float* o = a.o + static_cast<size_t>(i) * a.ldo + hoff;
    const float inv = 1.0f / l[i - q0];
    for (int d = 0; d < a.dh; ++d) o[d] *= inv;
  }
}

}  // namespace
}  // namespace osmi::kernels
