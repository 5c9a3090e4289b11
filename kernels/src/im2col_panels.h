// The im2col step of conv2d_packed (private): one K block of the im2col matrix for a block of
// output pixels, laid out as the micro-kernels' 16-pixel panels:
//   dst[(q·kc + r)·16 + l] = col[kk0 + r][p0 + 16q + l],  col[(ci, ky, kx)][p] = x[ci][iy][ix]
//   with iy = oy·stride + ky − k/2, ix = ox·stride + kx − k/2, 0 outside the image and for
//   lanes past `count` (the last panel is zero-padded to 16).
// Every variant writes the same bits (it is a copy), so the convolution's result does not depend
// on which one ran; im2col_panels_test.cpp checks that bit for bit.
//   im2col_panels_baseline  (im2col_panels.cpp): the build's baseline ISA (SSE2 on x86-64,
//                           NEON on ARM) and plain C++; every shape.
//   im2col_panels__avx512 / __avx2: one masked vector load per panel row and output-row run,
//                           no per-element branches; 1x1, and k ≤ kIm2colMaxK at stride 1 or 2
//                           (every DarkNet/fusion conv). Other shapes go to the baseline.
#pragma once
#include <algorithm>
#include <cstddef>

#include "osmi/kernels/dispatch.h"

namespace osmi::kernels::detail {

struct Im2colSrc {
  const float* x;    // [cin][h][w]
  int cin, h, w;
  int k, stride;     // square kernel, padding k/2
  int ow, npix;      // output width, output pixels
  int next_block;    // pixels per block: the next block's input is prefetched into L2
};

inline constexpr int kIm2colMaxK = 7;
inline constexpr int kIm2colMaxPixels = 384;  // largest pixel block (count) a caller passes
inline constexpr int kIm2colPanel = 16;        // pixels per panel
inline constexpr int kIm2colMaxPanels = kIm2colMaxPixels / kIm2colPanel + 2;

// Input span the next pixel block (s.next_block pixels from p0 + s.next_block) reads from each
// channel: every variant prefetches it into L2 on the channel's first tap, because each channel
// row of a block is a separate short stream, too many for the hardware prefetchers. Lines of 16
// floats from `begin`, capped at 128 so a tall block cannot flood L2; none after the last block.
struct Im2colPrefetch {
  std::size_t begin = 0, lines = 0;
};
inline Im2colPrefetch im2col_next_block_span(const Im2colSrc& s, int p0) {
  Im2colPrefetch pf;
  if (p0 + s.next_block >= s.npix) return pf;
  const int pad = s.k / 2;
  const int q0 = p0 + s.next_block, q1 = std::min(s.npix, q0 + s.next_block) - 1;
  const int iy0 = std::max(0, (q0 / s.ow) * s.stride - pad);
  const int iy1 = std::min(s.h - 1, (q1 / s.ow) * s.stride - pad + s.k - 1);
  pf.begin = static_cast<std::size_t>(iy0) * s.w;
  pf.lines = std::min<std::size_t>(128, (static_cast<std::size_t>(iy1 + 1) * s.w - pf.begin + 15) / 16);
  return pf;
}

using Im2colFn = void (*)(const Im2colSrc& s, int p0, int count, int kk0, int kc, float* dst);

void im2col_panels_baseline(const Im2colSrc& s, int p0, int count, int kk0, int kc, float* dst);
#if OSMI_KERNELS_X86
void im2col_panels__avx2(const Im2colSrc& s, int p0, int count, int kk0, int kc, float* dst);
void im2col_panels__avx512(const Im2colSrc& s, int p0, int count, int kk0, int kc, float* dst);
#endif

// The variant for `isa` (the baseline where that ISA has none).
Im2colFn im2col_panels_for(Isa isa);

}  // namespace osmi::kernels::detail
