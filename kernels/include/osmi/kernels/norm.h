// SIMD LayerNorm (with the residual add fused) and GroupNorm on the active ISA (dispatch.h), same
// semantics as layernorm_ref / groupnorm_*_ref (biased variance, two-pass mean then variance),
// but float32 accumulation in vector lanes instead of double: the error bound is
// O(reduction length x FLT_EPSILON) relative, which norm_simd_test checks. gamma/beta nullable.
#pragma once
#include <cstddef>

namespace osmi::kernels {

class ThreadPool;

// y = LayerNorm(x (+ residual)) over rows of length n. The sum x + residual is rounded to float
// first (PyTorch's norm(x + sublayer(x))). y may alias x or residual. Rows split over `pool`
// when non-null.
void layernorm(int m, int n, const float* x, const float* residual, const float* gamma,
               const float* beta, float eps, float* y, ThreadPool* pool);

// Tokens layout x [l][c]: per-channel column sums need 3c floats of scratch.
size_t groupnorm_tokens_scratch_floats(int c);
void groupnorm_tokens(int l, int c, int groups, const float* x, const float* gamma,
                      const float* beta, float eps, float* y, float* scratch);
// NCHW layout x [c][hw]: a group is one contiguous block of (c/groups) * hw floats.
void groupnorm_nchw(int c, int hw, int groups, const float* x, const float* gamma,
                    const float* beta, float eps, float* y);

}  // namespace osmi::kernels
