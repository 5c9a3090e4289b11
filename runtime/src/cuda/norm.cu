// LayerNorm (+ residual) and GroupNorm (tokens and NCHW) as in layernorm_ref / groupnorm_ref:
// two passes (mean, then the biased variance of the deviations) with float64 accumulation, then
// the affine. One block per row (LayerNorm) or per group (GroupNorm). In place (y == x) is safe:
// each thread rereads only the elements it later overwrites, after the last barrier.
#include "cuda/device_common.cuh"
#include "cuda/device_kernels.h"
#include "cuda/launch_config.h"

namespace osmi::cuda {
namespace {

__global__ void __launch_bounds__(kRowThreads) layernorm_kernel(const LayerNormStep s) {
  __shared__ double red[33];
  const size_t base = static_cast<size_t>(blockIdx.x) * s.n;
  const float* x = s.x + base;
  const float* r = s.res ? s.res + base : nullptr;
  auto val = [&](int i) { return r ? x[i] + r[i] : x[i]; };
  double sum = 0.0;
  for (int i = threadIdx.x; i < s.n; i += blockDim.x) sum += val(i);
  const double mean = block_sum(sum, red) / s.n;
  double sq = 0.0;
  for (int i = threadIdx.x; i < s.n; i += blockDim.x) {
    const double d = val(i) - mean;
    sq += d * d;
  }
  const double inv_std = rsqrt(block_sum(sq, red) / s.n + static_cast<double>(s.eps));
  float* y = s.y + base;
  for (int i = threadIdx.x; i < s.n; i += blockDim.x)
    y[i] = static_cast<float>((val(i) - mean) * inv_std * s.gamma[i] + s.beta[i]);
}

__global__ void __launch_bounds__(kRowThreads) groupnorm_kernel(const GroupNormStep s) {
  __shared__ double red[33];
  const int g = blockIdx.x, cg = s.c / s.groups;
  const int count = cg * s.positions;
  const bool channels_contiguous = s.ch_stride == 1;  // tokens: walk channels fastest
  auto index = [&](int i, int* ch) {
    int p;
    if (channels_contiguous) { p = i / cg; *ch = g * cg + i % cg; }
    else { *ch = g * cg + i / s.positions; p = i % s.positions; }
    return static_cast<size_t>(p) * s.pos_stride + static_cast<size_t>(*ch) * s.ch_stride;
  };
  int ch;
  double sum = 0.0;
  for (int i = threadIdx.x; i < count; i += blockDim.x) sum += s.x[index(i, &ch)];
  const double mean = block_sum(sum, red) / count;
  double sq = 0.0;
  for (int i = threadIdx.x; i < count; i += blockDim.x) {
    const double d = s.x[index(i, &ch)] - mean;
    sq += d * d;
  }
  const double inv_std = rsqrt(block_sum(sq, red) / count + static_cast<double>(s.eps));
  for (int i = threadIdx.x; i < count; i += blockDim.x) {
    const size_t idx = index(i, &ch);
    const double ga = s.gamma ? s.gamma[ch] : 1.0, be = s.beta ? s.beta[ch] : 0.0;
    s.y[idx] = static_cast<float>((s.x[idx] - mean) * inv_std * ga + be);
  }
}

}  // namespace

cudaError_t launch_layernorm(const LayerNormStep& s, cudaStream_t stream) {
  if (s.m <= 0 || s.n <= 0) return cudaSuccess;
  const LaunchDims d = rows_launch(s.m);
  layernorm_kernel<<<d.gx, d.block, 0, stream>>>(s);
  return cudaGetLastError();
}

cudaError_t launch_groupnorm(const GroupNormStep& s, cudaStream_t stream) {
  if (s.groups <= 0 || s.positions <= 0 || s.c <= 0) return cudaSuccess;
  const LaunchDims d = rows_launch(s.groups);
  groupnorm_kernel<<<d.gx, d.block, 0, stream>>>(s);
  return cudaGetLastError();
}

}  // namespace osmi::cuda
