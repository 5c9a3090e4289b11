// Spec §11 log-domain Sinkhorn in float64 (sinkhorn_log_ref.cpp, POT sinkhorn_log schedule) on
// one block: cost matrix, then per iteration the column update (a thread per j) and the row
// update (a thread per i), each a sequential logsumexp in the reference's order; marginal check
// every 10th iteration from it = 0; result <C, P~>. Only the two reductions over the block
// (the marginal error's sum of squares and the final cost) add in a different order than the
// reference's sequential loops.
#include <cmath>

#include "cuda/device_common.cuh"
#include "cuda/device_kernels.h"
#include "cuda/launch_config.h"

namespace osmi::cuda {
namespace {

__global__ void __launch_bounds__(kSinkhornThreads) sinkhorn_kernel(const SinkhornStep s) {
  __shared__ double red[33];
  const int n1 = s.n1, n2 = s.n2, tid = threadIdx.x, nt = blockDim.x;
  double* cost = s.scratch;
  double* f = cost + static_cast<size_t>(n1) * n2;
  double* g = f + n1;
  double* col = g + n2;
  for (size_t idx = tid; idx < static_cast<size_t>(n1) * n2; idx += nt) {
    const int i = static_cast<int>(idx / n2), j = static_cast<int>(idx % n2);
    const double du = static_cast<double>(s.src[2 * i]) - s.dst[2 * j];
    const double dv = static_cast<double>(s.src[2 * i + 1]) - s.dst[2 * j + 1];
    cost[idx] = sqrt(du * du + dv * dv);
  }
  for (int i = tid; i < n1; i += nt) f[i] = 0.0;
  for (int j = tid; j < n2; j += nt) g[j] = 0.0;
  const double log_a = log(1.0 / n1), log_b = log(1.0 / n2), b = 1.0 / n2;
  __syncthreads();
  auto mr = [&](int i, int j) { return -cost[static_cast<size_t>(i) * n2 + j] / s.reg; };
  for (int it = 0; it < s.max_iter; ++it) {
    for (int j = tid; j < n2; j += nt) {
      double zmax = -INFINITY;
      for (int i = 0; i < n1; ++i) zmax = fmax(zmax, mr(i, j) + f[i]);
      if (!isfinite(zmax)) zmax = 0.0;
      double sum = 0.0;
      for (int i = 0; i < n1; ++i) sum += exp(mr(i, j) + f[i] - zmax);
      g[j] = log_b - (log(sum) + zmax);
    }
    __syncthreads();
    for (int i = tid; i < n1; i += nt) {
      double zmax = -INFINITY;
      for (int j = 0; j < n2; ++j) zmax = fmax(zmax, mr(i, j) + g[j]);
      if (!isfinite(zmax)) zmax = 0.0;
      double sum = 0.0;
      for (int j = 0; j < n2; ++j) sum += exp(mr(i, j) + g[j] - zmax);
      f[i] = log_a - (log(sum) + zmax);
    }
    __syncthreads();
    if (it % 10 == 0) {
      double sq = 0.0;
      for (int j = tid; j < n2; j += nt) {
        double c = 0.0;
        for (int i = 0; i < n1; ++i) c += exp(mr(i, j) + f[i] + g[j]);
        col[j] = c;
        sq += (c - b) * (c - b);
      }
      const double err = sqrt(block_sum(sq, red));  // the same value in every thread
      if (err < s.tol) break;
    }
  }
  double total = 0.0;
  for (size_t idx = tid; idx < static_cast<size_t>(n1) * n2; idx += nt) {
    const int i = static_cast<int>(idx / n2), j = static_cast<int>(idx % n2);
    total += cost[idx] * exp(mr(i, j) + f[i] + g[j]);
  }
  total = block_sum(total, red);
  if (tid == 0) s.cost[0] = static_cast<float>(total);
}

}  // namespace

cudaError_t launch_sinkhorn(const SinkhornStep& s, cudaStream_t stream) {
  if (s.n1 <= 0 || s.n2 <= 0 || !(s.reg > 0.0) || s.max_iter < 0) {
    return cudaErrorInvalidValue;  // the loader's op checks rule these out
  }
  sinkhorn_kernel<<<1, kSinkhornThreads, 0, stream>>>(s);
  return cudaGetLastError();
}

}  // namespace osmi::cuda
