// The F(4x4, 3x3) transforms of conv2d_winograd (conv_winograd.h, WinoTile::k4x4), included once
// per ISA translation unit beside winograd_f2x3_transforms_impl.h (internal linkage there too).
//
// Lavin & Gray's F(4, 3) at the points 0, ±1, ±2, ∞: 1-D, four outputs of a 3-tap filter read
// d = x(−1..4) and cost 6 multiplies instead of 12,
//   Bᵀ = [4 0 −5 0 1 0; 0 −4 −4 1 1 0; 0 4 −4 −1 1 0; 0 −2 −1 2 1 0; 0 2 −1 −2 1 0; 0 4 0 −5 0 1],
//   G  = [¼ 0 0; −⅙ −⅙ −⅙; −⅙ ⅙ −⅙; 1⁄24 1⁄12 ⅙; 1⁄24 −1⁄12 ⅙; 0 0 1],
//   Aᵀ = [1 1 1 1 1 0; 0 1 −1 2 −2 0; 0 1 1 4 4 0; 0 1 −1 8 −8 1].
// Nested in 2-D: a 6x6 input patch per 4x4 output tile, 36 products per (co, ci) pair instead of
// 144 (4x fewer; F(2x2, 3x3) saves 2.25x). The price is accuracy: the coefficients up to 8 (and
// G's sixths, rounded once with U) let the rounding error grow by about an order of magnitude
// over F(2x2, 3x3)'s, which is why the runtime uses it only where the model's parity with
// PyTorch still holds (conv_winograd_tile). A tile (ty, tx) reads input rows 4ty − 1 .. 4ty + 4
// and columns 4tx − 1 .. 4tx + 4, padding 1; neighbouring tiles share two rows and columns, so
// an input row is split into the four phases of stride 4 (split_row4, as at stride 2) and tile k
// reads phases 0..3 at k and phases 0, 1 at k + 1.
#pragma once
#include <algorithm>
#include <cstring>

#include "winograd_f2x3_transforms_impl.h"    // wino_output_for, the shared output walk
#include "winograd_f2x3s2_transforms_impl.h"  // split_row4

namespace osmi::kernels::detail {
namespace {

constexpr int kF4Panel = 16;

// Bᵀ d for one 6-sample column or row: the common subexpressions of rows 1–4.
struct F4InputRow {
  float v0, v1, v2, v3, v4, v5;
  static inline F4InputRow of(float d0, float d1, float d2, float d3, float d4, float d5) {
    const float a = d4 - 4.0f * d2, b = d3 - 4.0f * d1, c = d4 - d2, e = 2.0f * (d3 - d1);
    return {4.0f * d0 - 5.0f * d2 + d4, a + b, a - b, c + e, c - e, 4.0f * d1 - 5.0f * d3 + d5};
  }
};

// Bᵀ applied across six sample arrays, len entries: t_i[j] = Bᵀ[i] · (r0[j] .. r5[j]). The row
// part passes the six input rows of one phase; the column part one row of T as its phases
// (P0, P1, P2, P3, P0 + 1, P1 + 1), the tile's six columns. (The inputs only read, so their
// restrict holds though P0 and P0 + 1 overlap.)
inline void f4_row_part(const float* __restrict r0, const float* __restrict r1, const float* __restrict r2,
                        const float* __restrict r3, const float* __restrict r4, const float* __restrict r5,
                        float* __restrict t0, float* __restrict t1, float* __restrict t2, float* __restrict t3,
                        float* __restrict t4, float* __restrict t5, int len) {
  for (int j = 0; j < len; ++j) {
    const F4InputRow v = F4InputRow::of(r0[j], r1[j], r2[j], r3[j], r4[j], r5[j]);
    t0[j] = v.v0;
    t1[j] = v.v1;
    t2[j] = v.v2;
    t3[j] = v.v3;
    t4[j] = v.v4;
    t5[j] = v.v5;
  }
}
// Column part for len (<= 16) tile columns of the six rows of T (t[i]: row i's four phase
// arrays), from tile k0: V[6i + c] into d + (6i + c)·xs, one call per panel run (a run is only
// 16 tiles, two vectors a line). The full-panel case gets a constant trip count.
[[gnu::noinline]] void f4_column_parts(float* const (*t)[4], float* d, size_t xs, int k0, int len) {
  for (int i = 0; i < 6; ++i, d += 6 * xs) {
    const float *p0 = t[i][0] + k0, *p1 = t[i][1] + k0, *p2 = t[i][2] + k0, *p3 = t[i][3] + k0;
    if (len == kF4Panel)
      f4_row_part(p0, p1, p2, p3, p0 + 1, p1 + 1, d, d + xs, d + 2 * xs, d + 3 * xs, d + 4 * xs, d + 5 * xs, kF4Panel);
    else
      f4_row_part(p0, p1, p2, p3, p0 + 1, p1 + 1, d, d + xs, d + 2 * xs, d + 3 * xs, d + 4 * xs, d + 5 * xs, len);
  }
}

// WinoInput for F(4x4, 3x3) (V laid out as winograd_f2x3_transforms.h says), ξ = 6·row + column of the 6x6 patch.
// `work` holds kWinoF4WorkRows·(kWinoMaxTb + 2) floats.
void wino_f4_input_impl(const WinoInput& a) {
  const int h = a.h, w = a.w, tw = a.tw, kc = a.kc;
  const size_t xi_stride = wino_v_plane_floats(a.nt, kc);
  constexpr int kLen = kWinoMaxTb + 2;
  float* r[6][4];  // the six input rows split by phase
  float* t[6][4];  // the rows of T = Bᵀ d, by phase
  for (int i = 0; i < 6; ++i)
    for (int f = 0; f < 4; ++f) {
      r[i][f] = a.work + (4 * i + f) * kLen;
      t[i][f] = a.work + (24 + 4 * i + f) * kLen;
    }
  for (int cl = a.cl0; cl < a.cl1; ++cl) {
    const float* xc = a.x + static_cast<size_t>(a.ci0 + cl) * h * w;
    for_each_tile_row(a.t0, a.nt, tw, [&](int ty, int txa, int n) {
      for (int i = 0; i < 6; ++i) {
        const int iy = 4 * ty - 1 + i;
        split_row4(iy >= 0 && iy < h ? xc + static_cast<size_t>(iy) * w : nullptr, w, txa, n, r[i]);
      }
      for (int f = 0; f < 4; ++f)
        f4_row_part(r[0][f], r[1][f], r[2][f], r[3][f], r[4][f], r[5][f], t[0][f], t[1][f], t[2][f], t[3][f],
                    t[4][f], t[5][f], n + 1);
      for_each_panel_run(a, ty, txa, n, cl, [&](float* dst, int k0, int len) {
        f4_column_parts(t, dst, xi_stride, k0, len);
      });
    });
    zero_panel_tail(a, 36, xi_stride, cl);
  }
}

// Aᵀ m for len tiles at once, one 6-entry column or row of M per tile: s_r[k] from m_c[k]. Each
// array is contiguous over the tiles (M is [ξ][co][tile]), so the loop vectorises across tiles;
// the pointers are parameters so their __restrict holds.
inline void f4_output_rows(const float* __restrict m0, const float* __restrict m1, const float* __restrict m2,
                           const float* __restrict m3, const float* __restrict m4, const float* __restrict m5,
                           float* __restrict s0, float* __restrict s1, float* __restrict s2,
                           float* __restrict s3, int len) {
  for (int k = 0; k < len; ++k) {
    const float a = m1[k] + m2[k], b = m1[k] - m2[k], c = m3[k] + m4[k], d = m3[k] - m4[k];
    s0[k] = m0[k] + a + c;
    s1[k] = b + 2.0f * d;
    s2[k] = a + 4.0f * c;
    s3[k] = b + 8.0f * d + m5[k];
  }
}
// The same for a row of Aᵀ M, its four results interleaved: tile k's output columns at
// y[4k .. 4k + 3].
inline void f4_output_cols(const float* __restrict m0, const float* __restrict m1, const float* __restrict m2,
                           const float* __restrict m3, const float* __restrict m4, const float* __restrict m5,
                           float* __restrict y, int len) {
  for (int k = 0; k < len; ++k) {
    const float a = m1[k] + m2[k], b = m1[k] - m2[k], c = m3[k] + m4[k], d = m3[k] - m4[k];
    y[4 * k] = m0[k] + a + c;
    y[4 * k + 1] = b + 2.0f * d;
    y[4 * k + 2] = a + 4.0f * c;
    y[4 * k + 3] = b + 8.0f * d + m5[k];
  }
}

// y = Aᵀ M A for the n tiles of a row segment (M of tile k at q[ξ·ms + k]), their four output
// rows into rows[r] at 4k .. 4k + 3: first Aᵀ M for every tile (its six columns), then · A.
struct F4x3OutputTile {
  static constexpr int kOut = 4;
  static void apply_run(const float* q, size_t ms, int n, float* const* rows) {
    alignas(64) float s[4][6][kWinoMaxTb];  // s[r][c][k] = (Aᵀ M)[r][c] of tile k
    for (int c = 0; c < 6; ++c)
      f4_output_rows(q + c * ms, q + (6 + c) * ms, q + (12 + c) * ms, q + (18 + c) * ms, q + (24 + c) * ms,
                     q + (30 + c) * ms, s[0][c], s[1][c], s[2][c], s[3][c], n);
    for (int r = 0; r < 4; ++r)
      f4_output_cols(s[r][0], s[r][1], s[r][2], s[r][3], s[r][4], s[r][5], rows[r], n);
  }
};

void wino_f4_output_impl(const WinoOutput& a) { wino_output_for<F4x3OutputTile>(a); }

}  // namespace
}  // namespace osmi::kernels::detail
