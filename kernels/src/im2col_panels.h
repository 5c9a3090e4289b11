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
#include <cstddef>

#include "osmi/kernels/dispatch.h"
#include "prefetch_runs.h"

namespace osmi::kernels::detail {

struct Im2colSrc {
  const float* x;    // [cin][h][w]
  int cin, h, w;
  int k, stride;     // square kernel, padding k/2
  int ow, npix;      // output width, output pixels
};

inline constexpr int kIm2colMaxK = 7;
inline constexpr int kIm2colMaxPixels = 384;  // largest pixel block (count) a caller passes
inline constexpr int kIm2colPanel = 16;        // pixels per panel
inline constexpr int kIm2colMaxPanels = kIm2colMaxPixels / kIm2colPanel + 2;

// The input that the im2col of pixels [p0, p0 + count) reads for the K block [kk0, kk0 + kc),
// one run per channel (stride: a channel plane, h·w floats). Its channels are those whose first
// tap lies in the K block (a 1x1 stride-1 conv: exactly the block's channels), so consecutive
// K blocks cover each channel once. conv2d_packed prefetches a later block's runs into L2
// while a block computes: each channel row of a block is a separate short stream, too many for
// the hardware prefetchers. A k x k conv's run is the whole input rows the pixels touch,
// capped at 128 lines so a tall block cannot flood L2. No runs for an empty block. The copy
// itself does not prefetch.
PrefetchRuns im2col_block_runs(const Im2colSrc& s, int p0, int count, int kk0, int kc);

using Im2colFn = void (*)(const Im2colSrc& s, int p0, int count, int kk0, int kc, float* dst);

void im2col_panels_baseline(const Im2colSrc& s, int p0, int count, int kk0, int kc, float* dst);
#if OSMI_KERNELS_X86
void im2col_panels__avx2(const Im2colSrc& s, int p0, int count, int kk0, int kc, float* dst);
void im2col_panels__avx512(const Im2colSrc& s, int p0, int count, int kk0, int kc, float* dst);
#endif

// The variant for `isa` (the baseline where that ISA has none).
Im2colFn im2col_panels_for(Isa isa);

}  // namespace osmi::kernels::detail
