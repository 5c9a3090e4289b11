// im2col_panels for ISAs with masked vector loads (AVX-512, AVX2), included by
// im2col_panels__<isa>.cpp with a row policy R:
//   R::V                          one 16-float panel row in registers
//   R::zero()                     all lanes 0
//   R::load(src)                  lane l = src[l], l < 16
//   R::or_s1(v, m, src)           v | lane l = src[l] where bit l of m is set, 0 elsewhere
//   R::or_s2(v, m, src)           v | lane l = src[2l] where bit 2l of m (32 bits) is set
//   R::load_s2(src)               lane l = src[2l], l < 16 (reads src[0..31], no mask)
//   R::store(dst, v)              16 floats
// Masked-off lanes are never read (both ISAs suppress faults on them), so a panel row is one
// masked load per output-row run the panel spans, whatever the borders: the baseline's
// per-run branches (interior, left/right border, top/bottom) become precomputed lane masks.
// A panel that is one run over all 16 lanes with every tap of kernel column kx inside the row
// (the interior of any image wider than 16 outputs) takes plain loads instead: no mask to
// expand, no OR (`full`).
// A lane belongs to at most one run and starts at 0, so OR-ing the runs in is exact (the bits of
// -0.0 and NaN payloads survive), and every variant writes the baseline's bits.
#pragma once
#include <algorithm>
#include <cstddef>
#include <cstdint>

#include "im2col_panels.h"

namespace osmi::kernels::detail {

namespace im2col_impl {

constexpr int kPanel = kIm2colPanel;
constexpr int kMaxPanels = kIm2colMaxPanels;

// One run of panel lanes inside one output row, with its source masks per kernel column kx:
// lane l of the panel row reads row[base + kx + S·l] (S = stride), valid where the mask says.
struct Run {
  int oy;
  int base;  // ox0·S − k/2 − S·lane0
  uint32_t mask[kIm2colMaxK];
  uint32_t full;  // bit kx: the run is its panel's only one, over all lanes, mask[kx] all valid
};

// The mask of a run over all kPanel lanes: bit S·l for every lane l.
template <int S>
constexpr uint32_t kAllLanes = [] {
  uint32_t m = 0;
  for (int i = 0; i < kPanel; ++i) m |= uint32_t(1) << (S * i);
  return m;
}();

// Runs of each panel (panel q: runs[first[q] .. first[q + 1])); returns their count, or -1 if
// they do not fit in max_runs.
template <int S>
int build_runs(const Im2colSrc& s, int p0, int count, Run* runs, int* first, int max_runs) {
  const int pad = s.k / 2, panels = (count + kPanel - 1) / kPanel;
  int n = 0;
  for (int q = 0; q < panels; ++q) {
    first[q] = n;
    const int lanes = std::min(kPanel, count - q * kPanel);
    for (int l = 0; l < lanes;) {
      const int p = p0 + q * kPanel + l, oy = p / s.ow, ox = p % s.ow;
      const int len = std::min(lanes - l, s.ow - ox);
      if (n == max_runs) return -1;
      Run& r = runs[n++];
      r.oy = oy;
      r.base = ox * S - pad - S * l;
      for (int kx = 0; kx < s.k; ++kx) {
        uint32_t m = 0;
        for (int i = l; i < l + len; ++i) {
          const int ix = r.base + kx + S * i;
          if (ix >= 0 && ix < s.w) m |= uint32_t(1) << (S * i);
        }
        r.mask[kx] = m;
      }
      r.full = 0;
      if (l == 0 && len == kPanel) {
        // Stride 2 loads 2·16 floats, one past the last lane's: it must be in the row too.
        for (int kx = 0; kx < s.k; ++kx)
          if (r.mask[kx] == kAllLanes<S> && r.base + kx + S * kPanel - 1 < s.w) r.full |= uint32_t(1) << kx;
      }
      l += len;
    }
  }
  first[panels] = n;
  return n;
}

template <class R>
void pointwise(const Im2colSrc& s, int p0, int count, int kk0, int kc, float* dst) {
  const size_t plane = static_cast<size_t>(s.h) * s.w;
  const size_t panel_stride = static_cast<size_t>(kc) * kPanel;
  const int panels = (count + kPanel - 1) / kPanel;
  const int tail = count - (panels - 1) * kPanel;
  const uint32_t tail_mask = tail == kPanel ? 0xFFFFu : (uint32_t(1) << tail) - 1;
  for (int r = 0; r < kc; ++r) {
    const float* src = s.x + static_cast<size_t>(kk0 + r) * plane + p0;
    float* d = dst + r * kPanel;
    for (int q = 0; q < panels; ++q) {
      R::store(d + q * panel_stride, q + 1 < panels ? R::load(src + q * kPanel)
                                                    : R::or_s1(R::zero(), tail_mask, src + q * kPanel));
    }
  }
}

template <class R, int S>
void spatial(const Im2colSrc& s, int p0, int count, int kk0, int kc, float* dst) {
  constexpr int kMaxRuns = kMaxPanels * 4;  // a panel spans > 4 rows only when ow < 5
  Run runs[kMaxRuns];
  int first[kMaxPanels + 1];
  if (build_runs<S>(s, p0, count, runs, first, kMaxRuns) < 0) {
    im2col_panels_baseline(s, p0, count, kk0, kc, dst);
    return;
  }
  const int pad = s.k / 2, taps = s.k * s.k, panels = (count + kPanel - 1) / kPanel;
  const size_t plane = static_cast<size_t>(s.h) * s.w;
  const size_t panel_stride = static_cast<size_t>(kc) * kPanel;
  int ci = kk0 / taps, ky = (kk0 % taps) / s.k, kx = kk0 % s.k;
  for (int r = 0; r < kc; ++r) {
    const float* xc = s.x + static_cast<size_t>(ci) * plane;
    float* d = dst + r * kPanel;
    for (int q = 0; q < panels; ++q) {
      if (runs[first[q]].full >> kx & 1) {  // one run, all lanes valid
        const Run& run = runs[first[q]];
        const int iy = run.oy * S + ky - pad;
        if (iy >= 0 && iy < s.h) {
          const float* src = xc + static_cast<std::ptrdiff_t>(iy) * s.w + run.base + kx;
          R::store(d + q * panel_stride, S == 1 ? R::load(src) : R::load_s2(src));
          continue;
        }
      }
      typename R::V v = R::zero();
      for (int i = first[q]; i < first[q + 1]; ++i) {
        const Run& run = runs[i];
        const int iy = run.oy * S + ky - pad;
        if (iy < 0 || iy >= s.h) continue;
        // May point before the row; only the masked lanes, all inside it, are read.
        const float* src = xc + static_cast<std::ptrdiff_t>(iy) * s.w + run.base + kx;
        v = S == 1 ? R::or_s1(v, run.mask[kx], src) : R::or_s2(v, run.mask[kx], src);
      }
      R::store(d + q * panel_stride, v);
    }
    if (++kx == s.k) {
      kx = 0;
      if (++ky == s.k) ky = 0, ++ci;
    }
  }
}

}  // namespace im2col_impl

template <class R>
void im2col_panels_t(const Im2colSrc& s, int p0, int count, int kk0, int kc, float* dst) {
  if (s.k == 1 && s.stride == 1) return im2col_impl::pointwise<R>(s, p0, count, kk0, kc, dst);
  if (s.k > kIm2colMaxK || count > kIm2colMaxPixels) return im2col_panels_baseline(s, p0, count, kk0, kc, dst);
  if (s.stride == 1) return im2col_impl::spatial<R, 1>(s, p0, count, kk0, kc, dst);
  if (s.stride == 2) return im2col_impl::spatial<R, 2>(s, p0, count, kk0, kc, dst);
  im2col_panels_baseline(s, p0, count, kk0, kc, dst);
}

}  // namespace osmi::kernels::detail
