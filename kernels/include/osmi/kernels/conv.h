// Convolution (NCHW, batch 1, square kernel, padding k/2, BN folded into weight + bias) as an
// implicit GEMM on the packed-GEMM micro-kernels (gemm.h):
//   y[co][p] = act(sum_kk W[co][kk] · col[kk][p] + bias[co]) (+ residual[co][p]),
//   kk = (ci, ky, kx) over cin·k·k, p = output pixel (oy·ow + ox).
// Output channels are the broadcast operand (tiles of 12 rows, pre-packed below); the im2col
// matrix `col` is built on the fly for a block of output pixels in caller scratch, as 16-pixel
// panels, so the output is written straight in NCHW with 16/32-pixel vector stores.
//
// Weight layout (format::kPackingConvRowTile12): the [cout][cin·k·k] matrix cut into tiles of
// 12 output channels, each stored k-major: packed[(t·K + kk)·12 + i] = W[12t + i][kk], zero rows
// past cout; size conv_weight_floats(). 12 is a multiple of every ISA's MR (AVX-512 12,
// AVX2/NEON 6, scalar 4), so one converted file serves every CPU.
#pragma once
#include <cstddef>

#include "osmi/kernels/reference.h"

namespace osmi::kernels {

class ThreadPool;

inline constexpr int kConvRowTile = 12;

size_t conv_weight_floats(const Conv2dShape& s);  // round_up(cout, 12) · cin·k·k
void pack_conv_weight(const Conv2dShape& s, const float* w, float* packed);  // w [cout][cin][k][k]

// Scratch for conv2d_packed with a pool of `threads` threads (1 without a pool).
size_t conv2d_scratch_floats(const Conv2dShape& s, int threads);

// Same semantics as conv2d_ref (bias, residual nullable; residual [cout][oh][ow] added after
// the activation). Uses the active ISA; splits pixel blocks and channel blocks over `pool`.
// The result does not depend on the thread count. No allocation. y must not overlap x or the
// residual (y holds partial sums between K blocks).
void conv2d_packed(const Conv2dShape& s, const float* x, const float* packed_w, const float* bias,
                   const float* residual, Act act, float slope, float* y, float* scratch,
                   ThreadPool* pool);

}  // namespace osmi::kernels
