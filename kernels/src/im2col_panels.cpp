// im2col_panels_baseline: the build's baseline ISA (SSE2 on x86-64, NEON on ARM) and plain C++
// for every shape (im2col_panels.h), and the per-ISA dispatch.
#include <algorithm>
#include <cstring>

#if defined(__SSE2__)
#include <immintrin.h>
#elif defined(__ARM_NEON)
#include <arm_neon.h>
#endif

#include "im2col_panels.h"

namespace osmi::kernels::detail {
namespace {

constexpr int kPanel = kIm2colPanel;

// 16 floats, a compile-time size the compiler turns into a few vector moves (a variable-size
// memcpy is a library call that costs about as much as the copy itself at this size).
inline void copy_panel_row(float* dst, const float* src) { std::memcpy(dst, src, sizeof(float) * kPanel); }

// dst[l] = src[2 l] for the first lanes, 4 at a time, while the 8 floats each group reads lie
// in the row (`avail` floats from src); returns how many lanes it wrote. GCC leaves the plain
// strided loop scalar (one load and one store per float), which made the im2col of the first
// stride-2 conv (32 channels, 480x640) 40% of that layer's time.
inline int gather_even(const float* src, int len, int avail, float* dst) {
  int l = 0;
#if defined(__SSE2__)
  for (; l + 4 <= len && 2 * l + 8 <= avail; l += 4) {
    const __m128 a = _mm_loadu_ps(src + 2 * l), b = _mm_loadu_ps(src + 2 * l + 4);
    _mm_storeu_ps(dst + l, _mm_shuffle_ps(a, b, _MM_SHUFFLE(2, 0, 2, 0)));
  }
#elif defined(__ARM_NEON)
  for (; l + 4 <= len && 2 * l + 8 <= avail; l += 4) vst1q_f32(dst + l, vld2q_f32(src + 2 * l).val[0]);
#else
  (void)src, (void)len, (void)avail, (void)dst;
#endif
  return l;
}

// A run of panel lanes that lies in one output row.
struct Segment {
  int lane0, len, oy, ox0;
};
constexpr int kMaxPanels = kIm2colMaxPanels;

}  // namespace

PrefetchRuns im2col_block_runs(const Im2colSrc& s, int p0, int count, int kk0, int kc) {
  const int taps = s.k * s.k;
  const int c0 = (kk0 + taps - 1) / taps, c1 = std::min(s.cin, (kk0 + kc + taps - 1) / taps);
  const int q0 = p0, q1 = std::min(s.npix, p0 + count);
  if (c0 >= c1 || q0 >= q1) return {};
  size_t begin, end;  // floats of a channel plane
  if (s.k == 1 && s.stride == 1) {  // reads exactly its pixels
    begin = static_cast<size_t>(q0);
    end = static_cast<size_t>(q1);
  } else {  // whole input rows: those of its first output row's top tap to its last row's bottom
    const int pad = s.k / 2;
    const int iy0 = std::max(0, (q0 / s.ow) * s.stride - pad);
    const int iy1 = std::min(s.h - 1, ((q1 - 1) / s.ow) * s.stride - pad + s.k - 1);
    begin = static_cast<size_t>(iy0) * s.w;
    end = std::min(static_cast<size_t>(iy1 + 1) * s.w, begin + 128 * 16);
  }
  return plane_runs(s.x, static_cast<size_t>(s.h) * s.w, c0, c1 - c0, begin, end);
}

// col[kk0 + r][p0 + 16q + l] -> dst[(q * kc + r) * 16 + l], zero-padded (borders and lanes past
// `count`). Rows of the same (ci, ky, kx) are done for all panels of the block at once, so the
// index decomposition is paid once per row, and each output-row run is one memcpy (stride 1).
void im2col_panels_baseline(const Im2colSrc& j, int p0, int count, int kk0, int kc, float* dst) {
  const Im2colSrc& s = j;
  const int pad = s.k / 2, taps = s.k * s.k, panels = (count + kPanel - 1) / kPanel;
  const size_t plane = static_cast<size_t>(s.h) * s.w;
  const size_t panel_stride = static_cast<size_t>(kc) * kPanel;

  if (s.k == 1 && s.stride == 1) {  // col is x itself: [cin][npix]
    for (int r = 0; r < kc; ++r) {
      const float* src = j.x + static_cast<size_t>(kk0 + r) * plane + p0;
      for (int q = 0; q < panels; ++q) {
        float* d = dst + q * panel_stride + r * kPanel;
        const int lanes = std::min(kPanel, count - q * kPanel);
        if (lanes == kPanel) {
          copy_panel_row(d, src + q * kPanel);
          continue;
        }
        std::memcpy(d, src + q * kPanel, sizeof(float) * lanes);
        std::fill(d + lanes, d + kPanel, 0.0f);
      }
    }
    return;
  }

  Segment seg[kMaxPanels][kPanel];
  int nseg[kMaxPanels];
  for (int q = 0; q < panels; ++q) {
    const int lanes = std::min(kPanel, count - q * kPanel);
    nseg[q] = 0;
    for (int l = 0; l < lanes;) {
      const int p = p0 + q * kPanel + l, oy = p / j.ow, ox = p % j.ow;
      const int len = std::min(lanes - l, j.ow - ox);
      seg[q][nseg[q]++] = {l, len, oy, ox};
      l += len;
    }
  }
  for (int r = 0; r < kc; ++r) {
    const int kk = kk0 + r, ci = kk / taps, ky = (kk % taps) / s.k, kx = kk % s.k;
    const float* xc = j.x + static_cast<size_t>(ci) * plane;
    for (int q = 0; q < panels; ++q) {
      float* d = dst + q * panel_stride + r * kPanel;
      const int lanes = std::min(kPanel, count - q * kPanel);
      for (int si = 0; si < nseg[q]; ++si) {
        const Segment& sg = seg[q][si];
        float* o = d + sg.lane0;
        const int iy = sg.oy * s.stride + ky - pad;
        if (iy < 0 || iy >= s.h) {
          std::fill(o, o + sg.len, 0.0f);
          continue;
        }
        const float* row = xc + static_cast<size_t>(iy) * s.w;
        const int ix0 = sg.ox0 * s.stride + kx - pad;
        if (s.stride == 1 && sg.len == kPanel && ix0 >= 0 && ix0 + kPanel <= s.w) {
          copy_panel_row(o, row + ix0);  // the common interior case, fixed size: no call
        } else if (s.stride == 1) {
          const int lo = std::min(sg.len, std::max(0, -ix0));
          const int hi = std::max(lo, std::min(sg.len, s.w - ix0));
          std::fill(o, o + lo, 0.0f);
          std::memcpy(o + lo, row + ix0 + lo, sizeof(float) * (hi - lo));
          std::fill(o + hi, o + sg.len, 0.0f);
        } else if (ix0 >= 0 && ix0 + (sg.len - 1) * s.stride < s.w) {
          // Interior run of a strided conv: no bounds test.
          const float* rs = row + ix0;
          const int st = s.stride;
          int l = st == 2 ? gather_even(rs, sg.len, s.w - ix0, o) : 0;
          for (; l < sg.len; ++l) o[l] = rs[l * st];
        } else {
          for (int l = 0; l < sg.len; ++l) {
            const int ix = ix0 + l * s.stride;
            o[l] = ix >= 0 && ix < s.w ? row[ix] : 0.0f;
          }
        }
      }
      std::fill(d + lanes, d + kPanel, 0.0f);
    }
  }
}

Im2colFn im2col_panels_for(Isa isa) {
#if OSMI_KERNELS_X86
  if (isa == Isa::Avx512) return &im2col_panels__avx512;
  if (isa == Isa::Avx2) return &im2col_panels__avx2;
#endif
  (void)isa;
  return &im2col_panels_baseline;
}

}  // namespace osmi::kernels::detail
