// Implicit-GEMM convolution and Linear (cuda_plan.h GemmStep): one 64 x 64 output tile per block,
// K in slices of 16 staged in shared memory. A (the weight) is read in the file's stored layout
// through packed_index (row-major, GemmPanel16 or ConvRowTile12: no repacking at load); B is the
// token matrix transposed (+ the position term) or the im2col view of the feature map, formed
// on the fly. TF32 mode multiplies on tensor cores (WMMA m16n16k8, FP32 accumulate); FP32 mode
// on CUDA cores (4 x 4 outputs per thread). Both finish through the same epilogue: bias,
// activation, residual (after the activation), strided store.
#include <mma.h>

#include "cuda/device_common.cuh"
#include "cuda/device_kernels.h"
#include "cuda/launch_config.h"
#include "cuda/packed_index.h"

namespace osmi::cuda {
namespace {

constexpr int kLdA = kGemmBk + 4;  // shared strides: multiples of 4 floats (WMMA), off the
constexpr int kLdB = kGemmBn + 4;  // 32-bank period
constexpr int kLdC = kGemmBn + 4;
static_assert(kGemmThreads == 256 && kGemmBm == 64 && kGemmBn == 64 && kGemmBk == 16,
              "the thread mappings below assume these tiles");

template <BSource kSrc>
__device__ __forceinline__ float load_b(const GemmStep& g, int gk, int gn) {
  if (gk >= g.k || gn >= g.n) return 0.0f;
  if constexpr (kSrc == BSource::kTokens) {
    const size_t i = static_cast<size_t>(gn) * g.k + gk;
    return g.x_add ? g.x[i] + g.x_add[i] : g.x[i];
  } else {
    const int kk2 = g.k_size * g.k_size;
    const int ci = gk / kk2, rem = gk - ci * kk2;
    const int ky = rem / g.k_size, kx = rem - ky * g.k_size;
    const int oy = gn / g.out_w, ox = gn - oy * g.out_w;
    const int pad = g.k_size / 2;
    const int iy = oy * g.stride - pad + ky, ix = ox * g.stride - pad + kx;
    if (iy < 0 || iy >= g.h || ix < 0 || ix >= g.w) return 0.0f;
    return g.x[(static_cast<size_t>(ci) * g.h + iy) * g.w + ix];
  }
}

template <bool kTf32, BSource kSrc>
__global__ void __launch_bounds__(kGemmThreads) gemm_kernel(const GemmStep g) {
  __shared__ __align__(32) float as[kGemmBm * kLdA];  // [m][k]
  __shared__ __align__(32) float bs[kGemmBk * kLdB];  // [k][n]
  __shared__ __align__(32) float cs[kGemmBm * kLdC];  // [m][n] accumulators for the epilogue
  const int tid = threadIdx.x;
  const int m0 = blockIdx.y * kGemmBm, n0 = blockIdx.x * kGemmBn;

  using namespace nvcuda;
  [[maybe_unused]] wmma::fragment<wmma::accumulator, 16, 16, 8, float> acc_tc[2];
  [[maybe_unused]] float acc[4][4] = {};
  const int warp = tid >> 5;
  if constexpr (kTf32) {
    wmma::fill_fragment(acc_tc[0], 0.0f);
    wmma::fill_fragment(acc_tc[1], 0.0f);
  }
  for (int k0 = 0; k0 < g.k; k0 += kGemmBk) {
#pragma unroll
    for (int i = 0; i < 4; ++i) {  // A: k fastest (row-major weights read contiguously)
      const int t = tid + i * kGemmThreads;
      const int ml = t / kGemmBk, kl = t % kGemmBk;
      const int gm = m0 + ml, gk = k0 + kl;
      as[ml * kLdA + kl] = (gm < g.m && gk < g.k)
          ? g.a[packed_index(g.a_packing, static_cast<size_t>(g.a_row0 + gm), gk, g.k)]
          : 0.0f;
    }
#pragma unroll
    for (int i = 0; i < 4; ++i) {  // B: the operand's contiguous axis fastest
      const int t = tid + i * kGemmThreads;
      const int kl = kSrc == BSource::kTokens ? t % kGemmBk : t / kGemmBn;
      const int nl = kSrc == BSource::kTokens ? t / kGemmBk : t % kGemmBn;
      bs[kl * kLdB + nl] = load_b<kSrc>(g, k0 + kl, n0 + nl);
    }
    __syncthreads();
    if constexpr (kTf32) {
      const int wm = warp >> 1, wn = warp & 1;  // 4 x 2 warps, each 16 rows x 32 columns
#pragma unroll
      for (int ks = 0; ks < kGemmBk; ks += 8) {
        wmma::fragment<wmma::matrix_a, 16, 16, 8, wmma::precision::tf32, wmma::row_major> af;
        wmma::load_matrix_sync(af, as + wm * 16 * kLdA + ks, kLdA);
#pragma unroll
        for (int e = 0; e < af.num_elements; ++e) af.x[e] = wmma::__float_to_tf32(af.x[e]);
#pragma unroll
        for (int j = 0; j < 2; ++j) {
          wmma::fragment<wmma::matrix_b, 16, 16, 8, wmma::precision::tf32, wmma::row_major> bf;
          wmma::load_matrix_sync(bf, bs + ks * kLdB + wn * 32 + j * 16, kLdB);
#pragma unroll
          for (int e = 0; e < bf.num_elements; ++e) bf.x[e] = wmma::__float_to_tf32(bf.x[e]);
          wmma::mma_sync(acc_tc[j], af, bf, acc_tc[j]);
        }
      }
    } else {
      const int ty = tid / 16, tx = tid % 16;  // rows ty*4+i, columns tx+16*j
#pragma unroll
      for (int kk = 0; kk < kGemmBk; ++kk) {
        float a[4], b[4];
#pragma unroll
        for (int i = 0; i < 4; ++i) a[i] = as[(ty * 4 + i) * kLdA + kk];
#pragma unroll
        for (int j = 0; j < 4; ++j) b[j] = bs[kk * kLdB + tx + 16 * j];
#pragma unroll
        for (int i = 0; i < 4; ++i)
#pragma unroll
          for (int j = 0; j < 4; ++j) acc[i][j] = fmaf(a[i], b[j], acc[i][j]);
      }
    }
    __syncthreads();
  }
  if constexpr (kTf32) {
    const int wm = warp >> 1, wn = warp & 1;
#pragma unroll
    for (int j = 0; j < 2; ++j)
      wmma::store_matrix_sync(cs + wm * 16 * kLdC + wn * 32 + j * 16, acc_tc[j], kLdC,
                              wmma::mem_row_major);
  } else {
    const int ty = tid / 16, tx = tid % 16;
#pragma unroll
    for (int i = 0; i < 4; ++i)
#pragma unroll
      for (int j = 0; j < 4; ++j) cs[(ty * 4 + i) * kLdC + tx + 16 * j] = acc[i][j];
  }
  __syncthreads();
  // Epilogue: consecutive threads along the output's contiguous axis.
  const bool m_fast = g.ys_m == 1;
  for (int e = tid; e < kGemmBm * kGemmBn; e += kGemmThreads) {
    const int ml = m_fast ? e % kGemmBm : e / kGemmBn;
    const int nl = m_fast ? e / kGemmBm : e % kGemmBn;
    const int gm = m0 + ml, gn = n0 + nl;
    if (gm >= g.m || gn >= g.n) continue;
    float v = cs[ml * kLdC + nl];
    if (g.bias) v += g.bias[gm];
    v = apply_act(v, g.act, g.slope);
    const size_t idx = static_cast<size_t>(gm) * g.ys_m + static_cast<size_t>(gn) * g.ys_n;
    if (g.residual) v += g.residual[idx];
    g.y[idx] = v;
  }
}

}  // namespace

cudaError_t launch_gemm(const GemmStep& s, bool tf32, cudaStream_t stream) {
  if (s.m <= 0 || s.n <= 0) return cudaSuccess;  // an empty grid is a launch error
  const LaunchDims d = gemm_launch(s.m, s.n);
  const dim3 grid(d.gx, d.gy), block(d.block);
  if (s.b_src == BSource::kIm2col) {
    if (tf32) gemm_kernel<true, BSource::kIm2col><<<grid, block, 0, stream>>>(s);
    else gemm_kernel<false, BSource::kIm2col><<<grid, block, 0, stream>>>(s);
  } else {
    if (tf32) gemm_kernel<true, BSource::kTokens><<<grid, block, 0, stream>>>(s);
    else gemm_kernel<false, BSource::kTokens><<<grid, block, 0, stream>>>(s);
  }
  return cudaGetLastError();
}

}  // namespace osmi::cuda
