// 3x3 stride-1 convolution by Winograd's minimal filtering F(2x2, 3x3) (Lavin & Gray 2016) on
// the packed-GEMM micro-kernels. Each 2x2 output tile is computed from a 4x4 input patch d:
//   V = Bᵀ d B (input transform),  U = G g Gᵀ (weights, once at load),
//   M_ξ[co][t] = Σ_ci U_ξ[co][ci] · V_ξ[ci][t]  for the 16 positions ξ (16 GEMMs, K = cin),
//   y = Aᵀ M A (output transform), then bias, activation, residual as conv2d_packed.
// 16 multiplies per tile and (co, ci) pair instead of 36: 2.25x fewer FLOPs than the direct
// convolution. The transforms add only ±1 and ±1/2 combinations, so the rounding error stays
// within a small multiple of the direct convolution's (the test derives its bound from Σ|U||V|).
// Same NCHW layout, padding 1, as conv2d_packed; the result does not depend on the thread count.
//
// Stride 2 (DarkNet's downsampling convs) by the polyphase transform of
// winograd_f2x3s2_transforms_impl.h: per 2x2 output tile a 5x5 input patch, 25 products per
// (co, ci) pair instead of 36 (1.44x fewer FLOPs), all coefficients ±1 (G has 0/1 entries), so
// its rounding error is that of a few additions more than the direct convolution's. Same
// driver, 25 GEMMs per K block instead of 16.
//
// Stride 1 also by F(4x4, 3x3) (WinoTile::k4x4, winograd_f4x3_transforms_impl.h): a 6x6 patch
// per 4x4 output tile, 36 products per (co, ci) pair instead of 144 (4x fewer FLOPs), with
// transform coefficients up to 8, so more rounding error: against PyTorch on a 256-channel 30x40
// conv, max|d| 2.2e-3 against F(2x2, 3x3)'s 4.9e-4 and the direct convolution's 3.8e-4 (the
// test's Σ|U||V| bound grows with the coefficients). Same driver, 36 GEMMs per K block on a quarter of the tiles.
//
// Weight layout (format::kPackingWinogradF2x3, session-converted or stored by osmi-convert
// --winograd-weights; stride 2: format::kPackingWinogradF2x3S2, 25 planes; F(4x4, 3x3):
// format::kPackingWinogradF4x3, 36 planes): the 16 matrices U_ξ
// [cout][cin], each cut into tiles of 12 output channels stored ci-major:
//   packed[((ξ·tiles + t)·cin + ci)·12 + i] = U_ξ[12t + i][ci], zero rows past cout.
// U is computed in double from the [cout][cin][3][3] weights and rounded once.
#pragma once
#include <cstddef>

#include "osmi/kernels/reference.h"

namespace osmi::kernels {

class ThreadPool;

// The transform's output tile: F(2x2, 3x3) (stride 1, and stride 2 by the polyphase transform)
// or F(4x4, 3x3) (stride 1 only). Every function below takes it, F(2x2, 3x3) by default.
enum class WinoTile { k2x2, k4x4 };

// The shapes conv2d_winograd runs: 3x3, stride 1 or 2 (padding 1); F(4x4, 3x3) stride 1 only.
inline bool conv_winograd_applies(const Conv2dShape& s, WinoTile tile = WinoTile::k2x2) {
  return s.k == 3 && (s.stride == 1 || (s.stride == 2 && tile == WinoTile::k2x2));
}
// The side of the transform's patch, and of U per channel pair: 4 at stride 1, 5 at stride 2,
// 6 for F(4x4, 3x3) (the U planes are its square; a stored U has shape [Cout,Cin,patch,patch]).
inline int conv_winograd_patch(int stride, WinoTile tile = WinoTile::k2x2) {
  return stride == 2 ? 5 : tile == WinoTile::k4x4 ? 6 : 4;
}

// The shapes where it beats conv2d_packed (what the runtime picks): with fewer than 16 input
// channels each of the 16 GEMMs is a K <= 15 micro-kernel call per tile, mostly prologue and
// epilogue (DarkNet's first conv, 3 -> 32: 0.98x at 1 thread, 0.69x at 2, measured). Stride 2
// saves 1.44x in FLOPs, not 2.25x, so its short-K overhead weighs more: measured on Zen 3
// (AVX2), DarkNet's 3x3/2 convs at 480x640, direct / Winograd time, 1 and 2 threads:
// cin 32 0.90x / 0.88x, 64 1.14x / 1.06x, 128 1.11x / 1.16x, 256 1.32x / 1.16x, 512 1.04x / 1.30x
// (session 14, medians). After session 16's faster transforms, three interleaved runs put cin 64
// (dn3) at 1.21-1.24x / 1.10-1.23x by best times, cin 32 (dn1) at 0.97-1.04x / 0.94-1.14x: so
// stride 2 pays from 64 input channels.
inline bool conv_winograd_pays(const Conv2dShape& s) {
  return conv_winograd_applies(s) && s.cin >= (s.stride == 2 ? 64 : 16);
}

// The tile the runtime runs a shape conv_winograd_pays for with: F(4x4, 3x3) at stride 1 when its
// tiles fill at least four 16-tile panels (64 tiles: a feature map of about 32x32 and up), else
// F(2x2, 3x3). Below that the 16-tile column panels of its 36 GEMMs run mostly empty (15x20 is
// 20 tiles in two panels) while its U, 4x the weights against 16/9, streams from memory on
// every call. Measured on Zen 3 (AVX2), F(2x2)/F(4x4) time at 1 and 2 threads, interleaved
// medians: 30x40 256->512 1.50x / 1.36x, 256->256 1.88x / 1.40x; 60x80 128->256 1.33x / 1.28x;
// 120x160 64->128 1.35x / 1.86x; 240x320 32->64 1.44x / 1.28x; but 15x20 512->1024 0.95x / 0.90x,
// 768->768 0.86x / 0.93x.
inline WinoTile conv_winograd_tile(const Conv2dShape& s) {
  const int tiles = ((s.out_h() + 3) / 4) * ((s.out_w() + 3) / 4);
  return s.stride == 1 && tiles >= 64 ? WinoTile::k4x4 : WinoTile::k2x2;
}

// patch² (16, 25 or 36) · round_up(cout, 12) · cin
size_t conv_winograd_weight_floats(const Conv2dShape& s, WinoTile tile = WinoTile::k2x2);
// w [cout][cin][3][3]. With a pool the output-channel tiles are packed in parallel (same bits).
void pack_conv_weight_winograd(const Conv2dShape& s, const float* w, float* packed,
                               ThreadPool* pool = nullptr, WinoTile tile = WinoTile::k2x2);
// The same from conv2d_packed's layout (conv.h, format::kPackingConvRowTile12), bit for bit.
void pack_conv_weight_winograd_from_tiles(const Conv2dShape& s, const float* tiles12, float* packed,
                                          ThreadPool* pool = nullptr, WinoTile tile = WinoTile::k2x2);

// Whether packed_u holds, bit for bit, what the packers above write for output channel co and
// input channel ci of the weights (tiles12 = conv2d_packed's layout, else [cout][cin][3][3]):
// the 16 (25, 36) U entries of that pair, checked where a model file brings U pre-packed (the runtime
// samples pairs, so a U from another layout or transform is refused without redoing it all).
bool conv_winograd_u_matches(const Conv2dShape& s, const float* w, bool tiles12, const float* packed_u,
                             int co, int ci, WinoTile tile = WinoTile::k2x2);

// Scratch for conv2d_winograd with a pool of `threads` threads (1 without a pool).
size_t conv2d_winograd_scratch_floats(const Conv2dShape& s, int threads, WinoTile tile = WinoTile::k2x2);

// conv2d_ref's semantics for a shape conv_winograd_applies() accepts (bias, residual nullable;
// residual added after the activation), rounding aside. Uses the active ISA's micro-kernels;
// splits tile blocks and channel blocks over `pool`. No allocation. y must not overlap x or
// the residual.
void conv2d_winograd(const Conv2dShape& s, const float* x, const float* packed_u, const float* bias,
                     const float* residual, Act act, float slope, float* y, float* scratch,
                     ThreadPool* pool, WinoTile tile = WinoTile::k2x2);

}  // namespace osmi::kernels
