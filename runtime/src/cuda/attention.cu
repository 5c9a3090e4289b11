// Fused scaled dot-product attention over projected q [lq][e], k/v [lk][e] (cuda_plan.h
// AttentionStep): one warp per (query row, head) walks the keys in blocks of 32 with an online
// softmax (running max and sum, accumulator rescaled when the max grows), so the lq x lk score
// matrix never exists in memory. Lane j scores key kb + j; the weighted sum of V is spread over
// the lanes by head dimension (dh / 32 accumulators each, dh <= kMaxHeadDim).
#include <cmath>

#include "cuda/device_common.cuh"
#include "cuda/device_kernels.h"
#include "cuda/launch_config.h"

namespace osmi::cuda {
namespace {

constexpr int kMaxAcc = kMaxHeadDim / 32;

__global__ void __launch_bounds__(kAttnWarps * 32) attention_kernel(const AttentionStep s) {
  extern __shared__ float q_smem[];  // [kAttnWarps][dh]
  const int warp = threadIdx.x >> 5, lane = threadIdx.x & 31;
  const int head = blockIdx.y;
  const int qi = blockIdx.x * kAttnWarps + warp;
  const int dh = s.e / s.heads;
  if (qi >= s.lq) return;  // whole warps only; no block-wide barrier follows
  float* q = q_smem + warp * dh;
  const float scale = 1.0f / sqrtf(static_cast<float>(dh));  // PyTorch scales q before q k^T
  const float* qrow = s.q + static_cast<size_t>(qi) * s.e + head * dh;
  for (int d = lane; d < dh; d += 32) q[d] = qrow[d] * scale;
  __syncwarp();

  float acc[kMaxAcc];
#pragma unroll
  for (int c = 0; c < kMaxAcc; ++c) acc[c] = 0.0f;
  float run_max = -INFINITY, run_sum = 0.0f;
  for (int kb = 0; kb < s.lk; kb += kAttnKeyBlock) {
    const int key = kb + lane;
    float score = -INFINITY;
    if (key < s.lk) {
      const float* krow = s.k + static_cast<size_t>(key) * s.e + head * dh;
      float dot = 0.0f;
      for (int d = 0; d < dh; ++d) dot = fmaf(q[d], krow[d], dot);
      score = dot;
    }
    const float new_max = fmaxf(run_max, warp_max(score));  // finite: key kb is valid
    const float correction = expf(run_max - new_max);       // 0 on the first block
    const float p = key < s.lk ? expf(score - new_max) : 0.0f;
    run_sum = run_sum * correction + warp_sum(p);
#pragma unroll
    for (int c = 0; c < kMaxAcc; ++c) acc[c] *= correction;
    const int nk = min(kAttnKeyBlock, s.lk - kb);
    for (int j = 0; j < nk; ++j) {
      const float pj = __shfl_sync(0xffffffffu, p, j);
      const float* vrow = s.v + static_cast<size_t>(kb + j) * s.e + head * dh;
#pragma unroll
      for (int c = 0; c < kMaxAcc; ++c) {
        const int d = lane + 32 * c;
        if (d < dh) acc[c] = fmaf(pj, vrow[d], acc[c]);
      }
    }
    run_max = new_max;
  }
  const float inv = 1.0f / run_sum;
  float* orow = s.out + static_cast<size_t>(qi) * s.e + head * dh;
#pragma unroll
  for (int c = 0; c < kMaxAcc; ++c) {
    const int d = lane + 32 * c;
    if (d < dh) orow[d] = acc[c] * inv;
  }
}

}  // namespace

cudaError_t launch_attention(const AttentionStep& s, cudaStream_t stream) {
  if (s.lq <= 0) return cudaSuccess;
  if (s.lk <= 0) return cudaErrorInvalidValue;  // softmax over no keys; the loader rules it out
  const LaunchDims d = attention_launch(s.lq, s.heads);
  attention_kernel<<<dim3(d.gx, d.gy), d.block, attention_smem_bytes(s.e / s.heads), stream>>>(s);
  return cudaGetLastError();
}

}  // namespace osmi::cuda
