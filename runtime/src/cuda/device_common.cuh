// Small device helpers shared by the .cu files: activation epilogue, warp and block reductions.
#pragma once
#include <cuda_runtime.h>

#include "cuda/cuda_plan.h"

namespace osmi::cuda {

__device__ __forceinline__ float apply_act(float v, Act act, float slope) {
  switch (act) {
    case Act::ReLU: return v > 0.0f ? v : 0.0f;
    case Act::LeakyReLU: return v > 0.0f ? v : v * slope;
    case Act::Sigmoid: return 1.0f / (1.0f + expf(-v));
    case Act::None: break;
  }
  return v;
}

template <typename T>
__device__ __forceinline__ T warp_sum(T v) {
  for (int o = 16; o > 0; o >>= 1) v += __shfl_xor_sync(0xffffffffu, v, o);
  return v;
}
__device__ __forceinline__ float warp_max(float v) {
  for (int o = 16; o > 0; o >>= 1) v = fmaxf(v, __shfl_xor_sync(0xffffffffu, v, o));
  return v;
}

// Sum over the block (blockDim.x a multiple of 32, at most 1024); every thread gets the result.
// `shared` holds 33 values; the call ends with the block synchronised.
template <typename T>
__device__ T block_sum(T v, T* shared) {
  const int lane = threadIdx.x & 31, warp = threadIdx.x >> 5, warps = blockDim.x >> 5;
  v = warp_sum(v);
  if (lane == 0) shared[warp] = v;
  __syncthreads();
  if (warp == 0) {
    T t = lane < warps ? shared[lane] : T(0);
    t = warp_sum(t);
    if (lane == 0) shared[32] = t;
  }
  __syncthreads();
  const T r = shared[32];
  __syncthreads();  // shared may be reused by the next call
  return r;
}

}  // namespace osmi::cuda
