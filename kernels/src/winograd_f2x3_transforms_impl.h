// The body of winograd_f2x3_transforms.h, included once per ISA translation unit (internal
// linkage there, so each copy keeps its own ISA's code). Every loop that matters runs over
// contiguous tile columns, so it vectorises at the TU's width; the one strided access, the
// even/odd split of an input row, is a two-element interleave the vectoriser turns into
// permutes.
#pragma once
#include <algorithm>
#include <cstring>

#include "activation.h"
#include "winograd_f2x3_transforms.h"

namespace osmi::kernels::detail {
namespace {

constexpr int kWinoPanel = 16;

// Tiles [t0, t0 + nt) of a grid tw tiles wide, row by row: f(ty, txa, n) for the n tiles from
// tile column txa of tile row ty.
template <class F>
inline void for_each_tile_row(int t0, int nt, int tw, F&& f) {
  const int ty0 = t0 / tw, ty1 = (t0 + nt - 1) / tw;
  for (int ty = ty0; ty <= ty1; ++ty) {
    const int txa = ty == ty0 ? t0 - ty * tw : 0;
    const int txb = ty == ty1 ? t0 + nt - ty * tw : tw;  // exclusive
    f(ty, txa, txb - txa);
  }
}

// The n tiles from tile column txa of tile row ty, as runs that stay inside one 16-tile panel of
// V: f(dst, k0, len) for tiles k0 .. k0 + len of the segment, dst = V[ξ = 0] at the run's first
// tile for input channel cl (plane ξ at dst + ξ·xi_stride).
template <class F>
inline void for_each_panel_run(const WinoInput& a, int ty, int txa, int n, int cl, F&& f) {
  for (int k0 = 0; k0 < n;) {
    const int tl = ty * a.tw + txa + k0 - a.t0;
    const int q = tl / kWinoPanel, l = tl % kWinoPanel;
    const int len = std::min(n - k0, kWinoPanel - l);
    f(a.v + (static_cast<size_t>(q) * a.kc + cl) * kWinoPanel + l, k0, len);
    k0 += len;
  }
}

// Zeroes the lanes past nt of the last panel in each of the planes for input channel cl: the
// micro-kernels read whole panels.
inline void zero_panel_tail(const WinoInput& a, int planes, size_t xi_stride, int cl) {
  if (a.nt % kWinoPanel == 0) return;
  const int q = a.nt / kWinoPanel, l = a.nt % kWinoPanel;
  for (int xi = 0; xi < planes; ++xi)
    std::memset(a.v + xi * xi_stride + (static_cast<size_t>(q) * a.kc + cl) * kWinoPanel + l, 0,
                sizeof(float) * (kWinoPanel - l));
}

// One input row's samples at the tile columns' odd and even positions, for tile columns
// j = 0..n of a segment starting at tile column txa: po[j] = x(2(txa+j) − 1), pe[j] = x(2(txa+j)),
// 0 outside [0, w) or for a row outside the image (row == nullptr).
inline void split_row(const float* row, int w, int txa, int n, float* __restrict po, float* __restrict pe) {
  if (!row) {
    std::memset(po, 0, sizeof(float) * (n + 1));
    std::memset(pe, 0, sizeof(float) * (n + 1));
    return;
  }
  const int lo = txa == 0 ? 1 : 0;
  const int hi = std::min(n, (w - 1) / 2 - txa);  // last j with 2(txa+j) < w
  auto at = [&](int x) { return x >= 0 && x < w ? row[x] : 0.0f; };
  for (int j = 0; j < std::min(lo, n + 1); ++j) {
    po[j] = at(2 * (txa + j) - 1);
    pe[j] = at(2 * (txa + j));
  }
  const float* __restrict src = row + 2 * txa;
  for (int j = lo; j <= hi; ++j) {
    po[j] = src[2 * j - 1];
    pe[j] = src[2 * j];
  }
  for (int j = std::max(lo, hi + 1); j <= n; ++j) {
    po[j] = at(2 * (txa + j) - 1);
    pe[j] = at(2 * (txa + j));
  }
}

// Column part of Bᵀ d B for len (<= 16) tile columns of one row i of T: V[4i + c] into
// d + c·xs. The pointers are parameters so their __restrict holds: written inline with block-scope
// restrict pointers, GCC kept this loop scalar (perf: half of the input transform's time). The
// full-panel case, the common one, gets a constant trip count and so one vector per line.
inline void column_part_run(const float* __restrict o, const float* __restrict e, float* __restrict d0,
                            float* __restrict d1, float* __restrict d2, float* __restrict d3, int len) {
  for (int k = 0; k < len; ++k) {
    d0[k] = o[k] - o[k + 1];
    d1[k] = e[k] + o[k + 1];
    d2[k] = o[k + 1] - e[k];
    d3[k] = e[k] - e[k + 1];
  }
}
// The four rows of T (O[i], E[i]: row i at odd and even positions) for one panel run: V[4i + c]
// into d + (4i + c)·xs, one call per panel run.
[[gnu::noinline]] void column_parts(float* const* O, float* const* E, float* d, size_t xs, int k0, int len) {
  for (int i = 0; i < 4; ++i, d += 4 * xs) {
    if (len == kWinoPanel)
      column_part_run(O[i] + k0, E[i] + k0, d, d + xs, d + 2 * xs, d + 3 * xs, kWinoPanel);
    else
      column_part_run(O[i] + k0, E[i] + k0, d, d + xs, d + 2 * xs, d + 3 * xs, len);
  }
}

void wino_input_impl(const WinoInput& a) {
  const int h = a.h, w = a.w, tw = a.tw, kc = a.kc;
  const size_t xi_stride = wino_v_plane_floats(a.nt, kc);
  constexpr int kLen = kWinoMaxTb + 2;
  float* po[4];
  float* pe[4];
  float* O[4];
  float* E[4];
  for (int i = 0; i < 4; ++i) {
    po[i] = a.work + (2 * i) * kLen;
    pe[i] = a.work + (2 * i + 1) * kLen;
    O[i] = a.work + (8 + 2 * i) * kLen;
    E[i] = a.work + (9 + 2 * i) * kLen;
  }
  for (int cl = a.cl0; cl < a.cl1; ++cl) {
    const float* xc = a.x + static_cast<size_t>(a.ci0 + cl) * h * w;
    for_each_tile_row(a.t0, a.nt, tw, [&](int ty, int txa, int n) {
      for (int r = 0; r < 4; ++r) {
        const int iy = 2 * ty - 1 + r;
        split_row(iy >= 0 && iy < h ? xc + static_cast<size_t>(iy) * w : nullptr, w, txa, n, po[r], pe[r]);
      }
      // Row part of Bᵀ d: T0 = d0 − d2, T1 = d1 + d2, T2 = d2 − d1, T3 = d1 − d3, at odd (O) and
      // even (E) positions.
      {
        const float *__restrict o0 = po[0], *__restrict o1 = po[1], *__restrict o2 = po[2], *__restrict o3 = po[3];
        const float *__restrict e0 = pe[0], *__restrict e1 = pe[1], *__restrict e2 = pe[2], *__restrict e3 = pe[3];
        float *__restrict O0 = O[0], *__restrict O1 = O[1], *__restrict O2 = O[2], *__restrict O3 = O[3];
        float *__restrict E0 = E[0], *__restrict E1 = E[1], *__restrict E2 = E[2], *__restrict E3 = E[3];
        for (int j = 0; j <= n; ++j) {
          O0[j] = o0[j] - o2[j];
          O1[j] = o1[j] + o2[j];
          O2[j] = o2[j] - o1[j];
          O3[j] = o1[j] - o3[j];
          E0[j] = e0[j] - e2[j];
          E1[j] = e1[j] + e2[j];
          E2[j] = e2[j] - e1[j];
          E3[j] = e1[j] - e3[j];
        }
      }
      // Column part, tile column tx = txa + k reading T(2tx − 1 .. 2tx + 2) = O[k], E[k], O[k+1],
      // E[k+1]: V[4i] = O[k] − O[k+1], V[4i+1] = E[k] + O[k+1], V[4i+2] = O[k+1] − E[k],
      // V[4i+3] = E[k] − E[k+1]; written in runs that stay inside one 16-tile panel.
      for_each_panel_run(a, ty, txa, n, cl,
                         [&](float* dst, int k0, int len) { column_parts(O, E, dst, xi_stride, k0, len); });
    });
    zero_panel_tail(a, 16, xi_stride, cl);
  }
}

// dst[k] = act(src[k] + b) (+ r[k]), the activation a compile-time constant so the loop vectorises.
template <Act A>
inline void epilogue_row(const float* __restrict src, float b, float slope, const float* __restrict r,
                         float* __restrict dst, int cnt) {
  if (r) {
    for (int k = 0; k < cnt; ++k) dst[k] = apply_act(src[k] + b, A, slope) + r[k];
  } else {
    for (int k = 0; k < cnt; ++k) dst[k] = apply_act(src[k] + b, A, slope);
  }
}

// Aᵀ m of stride 1 for len tiles at once, one 4-entry column or row of M per tile:
// s0 = m0 + m1 + m2, s1 = m1 − m2 − m3. Each array is contiguous over the tiles (M is
// [ξ][co][tile]), so the loop vectorises across tiles.
inline void f2_output_rows(const float* __restrict m0, const float* __restrict m1, const float* __restrict m2,
                           const float* __restrict m3, float* __restrict s0, float* __restrict s1, int len) {
  for (int k = 0; k < len; ++k) {
    s0[k] = m0[k] + m1[k] + m2[k];
    s1[k] = m1[k] - m2[k] - m3[k];
  }
}
// The same for a row of Aᵀ M, the two results interleaved: tile k's output columns at y[2k], y[2k + 1].
inline void f2_output_cols(const float* __restrict m0, const float* __restrict m1, const float* __restrict m2,
                           const float* __restrict m3, float* __restrict y, int len) {
  for (int k = 0; k < len; ++k) {
    y[2 * k] = m0[k] + m1[k] + m2[k];
    y[2 * k + 1] = m1[k] - m2[k] - m3[k];
  }
}

// y = Aᵀ M A of stride 1 for the n tiles of a row segment (M[ξ] of tile k at q[ξ·ms + k]), the
// two output rows into rows[0], rows[1] at 2k, 2k + 1: Aᵀ M for every tile, then · A.
struct F2x3OutputTile {
  static constexpr int kOut = 2;
  static void apply_run(const float* q, size_t ms, int n, float* const* rows) {
    alignas(64) float s[2][4][kWinoMaxTb];  // s[r][c][k] = (Aᵀ M)[r][c] of tile k
    for (int c = 0; c < 4; ++c)
      f2_output_rows(q + c * ms, q + (4 + c) * ms, q + (8 + c) * ms, q + (12 + c) * ms, s[0][c], s[1][c], n);
    for (int r = 0; r < 2; ++r) f2_output_cols(s[r][0], s[r][1], s[r][2], s[r][3], rows[r], n);
  }
};

// The output transform's walk over channels and tile rows, the per-tile Aᵀ M A from Tile
// (F2x3OutputTile, stride 2's or F(4x4, 3x3)'s: Tile::kOut output rows and columns per tile),
// then bias, activation and residual along whole output rows.
template <Act A, class Tile>
void wino_output_act(const WinoOutput& a) {
  constexpr int kOut = Tile::kOut;
  const int h = a.h, w = a.w, tw = a.tw;
  const size_t hw = static_cast<size_t>(h) * w;
  const size_t ms = a.ms;
  float buf[kOut][kOut * kWinoMaxTb];
  float* rows[kOut];
  for (int r = 0; r < kOut; ++r) rows[r] = buf[r];
  for (int co = a.co0; co < a.co1; ++co) {
    const float* mc = a.m + static_cast<size_t>(co - a.m_co0) * a.tb;
    const float b = a.bias ? a.bias[co] : 0.0f;
    float* yc = a.y + co * hw;
    const float* rc = a.res ? a.res + co * hw : nullptr;
    for_each_tile_row(a.t0, a.nt, tw, [&](int ty, int txa, int n) {
      const float* __restrict q = mc + (ty * tw + txa - a.t0);
      const int xa = kOut * txa, cnt = std::min(kOut * (txa + n), w) - xa;
      // The output rows (and residual rows) are cold: a store that misses waits for its line
      // (perf put a third of this walk's time on the epilogue's stores). Asking for the lines
      // now lets those misses overlap Aᵀ M A below.
      for (int r = 0; r < kOut && kOut * ty + r < h; ++r) {
        const size_t off = static_cast<size_t>(kOut * ty + r) * w + xa;
        for (int x = 0; x < cnt; x += 16) {
          __builtin_prefetch(yc + off + x, 1);
          if (rc) __builtin_prefetch(rc + off + x, 0);
        }
      }
      Tile::apply_run(q, ms, n, rows);
      for (int r = 0; r < kOut && kOut * ty + r < h; ++r) {
        const size_t off = static_cast<size_t>(kOut * ty + r) * w + xa;
        epilogue_row<A>(rows[r], b, a.slope, rc ? rc + off : nullptr, yc + off, cnt);
      }
    });
  }
}

template <class Tile>
void wino_output_for(const WinoOutput& a) {
  switch (a.act) {
    case Act::None: wino_output_act<Act::None, Tile>(a); break;
    case Act::ReLU: wino_output_act<Act::ReLU, Tile>(a); break;
    case Act::LeakyReLU: wino_output_act<Act::LeakyReLU, Tile>(a); break;
    case Act::Sigmoid: wino_output_act<Act::Sigmoid, Tile>(a); break;
  }
}

void wino_output_impl(const WinoOutput& a) { wino_output_for<F2x3OutputTile>(a); }

}  // namespace
}  // namespace osmi::kernels::detail
