// The stride-2 transforms of conv2d_winograd (conv_winograd.h), included once per ISA
// translation unit beside winograd_f2x3_transforms_impl.h (internal linkage there too).
//
// 1-D, two outputs of a 3-tap stride-2 filter read x(−1..3): y0 = w0 x(−1) + w1 x0 + w2 x1,
// y1 = w0 x1 + w1 x2 + w2 x3. The odd samples x(−1), x1, x3 meet the taps (w0, w2) as a
// stride-1 2-tap filter, Winograd F(2, 2) (3 multiplies); the even ones x0, x2 meet w1 alone
// (2). Five multiplies for two outputs instead of six:
//   Bᵀ d = (x(−1) − x1, x1, x3 − x1, x0, x2),  G g = (w0, w0 + w2, w2, w1, w1),
//   y0 = m0 + m1 + m3,  y1 = m1 + m2 + m4.
// Nested in 2-D: a 5x5 input patch per 2x2 output tile, 25 products per (co, ci) pair instead of
// 36 (1.44x fewer), and only ±1 coefficients, so the transforms add no rounding growth beyond a
// few additions. A tile (ty, tx) reads input rows 4ty − 1 .. 4ty + 3 and columns 4tx − 1 ..
// 4tx + 3, padding 1 (zeros outside the image); neighbouring tiles share one row and column.
#pragma once
#include <algorithm>
#include <cstring>

#include "winograd_f2x3_transforms_impl.h"  // wino_output_for, the shared output walk

namespace osmi::kernels::detail {
namespace {

constexpr int kS2Panel = 16;

// One input row's samples at the four phases of the tile columns j = 0..n of a segment from
// tile column txa: p[φ][j] = x(4(txa + j) + φ − 1) for φ = 0..3 (φ = 0 is the column shared
// with the previous tile, and p[0][j + 1] the tile's last column), 0 outside [0, w) or for a row
// outside the image (row == nullptr).
inline void split_row4(const float* row, int w, int txa, int n, float* const p[4]) {
  if (!row) {
    for (int f = 0; f < 4; ++f) std::memset(p[f], 0, sizeof(float) * (n + 1));
    return;
  }
  auto at = [&](int x) { return x >= 0 && x < w ? row[x] : 0.0f; };
  // Interior: 4(txa + j) − 1 >= 0 and 4(txa + j) + 2 < w.
  const int lo = txa == 0 ? 1 : 0;
  const int hi = std::min(n, (w - 3) / 4 - txa);  // last j with 4(txa + j) + 2 < w (may be < lo)
  for (int j = 0; j < std::min(lo, n + 1); ++j)
    for (int f = 0; f < 4; ++f) p[f][j] = at(4 * (txa + j) + f - 1);
  const float* __restrict src = row + 4 * txa - 1;
  float *__restrict p0 = p[0], *__restrict p1 = p[1], *__restrict p2 = p[2], *__restrict p3 = p[3];
  for (int j = lo; j <= hi; ++j) {
    p0[j] = src[4 * j];
    p1[j] = src[4 * j + 1];
    p2[j] = src[4 * j + 2];
    p3[j] = src[4 * j + 3];
  }
  for (int j = std::max(lo, hi + 1); j <= n; ++j)
    for (int f = 0; f < 4; ++f) p[f][j] = at(4 * (txa + j) + f - 1);
}

// Column part for len (<= 16) tile columns of one row i of T (its four phase arrays):
// V[5i + c] into d + c·xs: (P0[k] − P2[k], P2[k], P0[k+1] − P2[k], P1[k], P3[k]).
inline void s2_column_part_run(const float* __restrict p0, const float* __restrict p1,
                               const float* __restrict p2, const float* __restrict p3,
                               float* __restrict d0, float* __restrict d1, float* __restrict d2,
                               float* __restrict d3, float* __restrict d4, int len) {
  for (int k = 0; k < len; ++k) {
    d0[k] = p0[k] - p2[k];
    d1[k] = p2[k];
    d2[k] = p0[k + 1] - p2[k];
    d3[k] = p1[k];
    d4[k] = p3[k];
  }
}
// All five rows of T (trow[i]: row i's phase arrays) for one panel run: V[5i + c] into
// d + (5i + c)·xs (one call per run, as f4_column_parts).
[[gnu::noinline]] void s2_column_parts(float* const* const* trow, float* d, size_t xs, int k0, int len) {
  for (int i = 0; i < 5; ++i, d += 5 * xs) {
    float* const* p = trow[i];
    if (len == kS2Panel)
      s2_column_part_run(p[0] + k0, p[1] + k0, p[2] + k0, p[3] + k0, d, d + xs, d + 2 * xs, d + 3 * xs,
                         d + 4 * xs, kS2Panel);
    else
      s2_column_part_run(p[0] + k0, p[1] + k0, p[2] + k0, p[3] + k0, d, d + xs, d + 2 * xs, d + 3 * xs,
                         d + 4 * xs, len);
  }
}

// WinoInput for stride 2 (V laid out as winograd_f2x3_transforms.h says), ξ = 5·row + column of the 5x5 patch.
// `work` holds 28·(kWinoMaxTb + 2) floats.
void wino_s2_input_impl(const WinoInput& a) {
  const int h = a.h, w = a.w, tw = a.tw, kc = a.kc;
  const size_t xi_stride = wino_v_plane_floats(a.nt, kc);
  constexpr int kLen = kWinoMaxTb + 2;
  // r[row][φ]: the five input rows split by phase; t0, t2: the rows of T that are differences
  // (T1 = row 2, T3 = row 1, T4 = row 3 are the split rows themselves).
  float* r[5][4];
  float* t0[4];
  float* t2[4];
  for (int i = 0; i < 5; ++i)
    for (int f = 0; f < 4; ++f) r[i][f] = a.work + (4 * i + f) * kLen;
  for (int f = 0; f < 4; ++f) {
    t0[f] = a.work + (20 + f) * kLen;
    t2[f] = a.work + (24 + f) * kLen;
  }
  float* const* trow[5] = {t0, r[2], t2, r[1], r[3]};
  for (int cl = a.cl0; cl < a.cl1; ++cl) {
    const float* xc = a.x + static_cast<size_t>(a.ci0 + cl) * h * w;
    for_each_tile_row(a.t0, a.nt, tw, [&](int ty, int txa, int n) {
      for (int i = 0; i < 5; ++i) {
        const int iy = 4 * ty - 1 + i;
        split_row4(iy >= 0 && iy < h ? xc + static_cast<size_t>(iy) * w : nullptr, w, txa, n, r[i]);
      }
      // Row part: T0 = row0 − row2, T2 = row4 − row2, at every phase.
      for (int f = 0; f < 4; ++f) {
        const float *__restrict a0 = r[0][f], *__restrict a2 = r[2][f], *__restrict a4 = r[4][f];
        float *__restrict d0 = t0[f], *__restrict d2 = t2[f];
        for (int j = 0; j <= n; ++j) {
          d0[j] = a0[j] - a2[j];
          d2[j] = a4[j] - a2[j];
        }
      }
      for_each_panel_run(a, ty, txa, n, cl, [&](float* dst, int k0, int len) {
        s2_column_parts(trow, dst, xi_stride, k0, len);
      });
    });
    zero_panel_tail(a, 25, xi_stride, cl);
  }
}

// WinoOutput for stride 2 (h, w: the output's size): y = Aᵀ M A with Aᵀ = [1 1 0 1 0; 0 1 1 0 1]
// per tile, in the stride-1 output transform's walk (wino_output_for). Aᵀ m for len tiles, one
// 5-entry column or row of M per tile, contiguous over the tiles: s0 = m0 + m1 + m3,
// s1 = m1 + m2 + m4.
inline void s2_output_rows(const float* __restrict m0, const float* __restrict m1, const float* __restrict m2,
                           const float* __restrict m3, const float* __restrict m4, float* __restrict s0,
                           float* __restrict s1, int len) {
  for (int k = 0; k < len; ++k) {
    s0[k] = m0[k] + m1[k] + m3[k];
    s1[k] = m1[k] + m2[k] + m4[k];
  }
}
// The same for a row of Aᵀ M, the two results interleaved: tile k's output columns at y[2k], y[2k + 1].
inline void s2_output_cols(const float* __restrict m0, const float* __restrict m1, const float* __restrict m2,
                           const float* __restrict m3, const float* __restrict m4, float* __restrict y, int len) {
  for (int k = 0; k < len; ++k) {
    y[2 * k] = m0[k] + m1[k] + m3[k];
    y[2 * k + 1] = m1[k] + m2[k] + m4[k];
  }
}
struct F2x3S2OutputTile {
  static constexpr int kOut = 2;
  static void apply_run(const float* q, size_t ms, int n, float* const* rows) {
    alignas(64) float s[2][5][kWinoMaxTb];  // s[r][c][k] = (Aᵀ M)[r][c] of tile k
    for (int c = 0; c < 5; ++c)
      s2_output_rows(q + c * ms, q + (5 + c) * ms, q + (10 + c) * ms, q + (15 + c) * ms, q + (20 + c) * ms, s[0][c],
                     s[1][c], n);
    for (int r = 0; r < 2; ++r) s2_output_cols(s[r][0], s[r][1], s[r][2], s[r][3], s[r][4], rows[r], n);
  }
};

void wino_s2_output_impl(const WinoOutput& a) { wino_output_for<F2x3S2OutputTile>(a); }

}  // namespace
}  // namespace osmi::kernels::detail
