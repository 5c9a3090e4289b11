// The small ops, each with the arithmetic of its reference kernel (kernels/src/*_ref.cpp): 2x2
// average pooling, [C][HW] -> [HW][C], SeqTR's sine positional encoding, sigmoid, max over an
// axis (NaN propagates, as torch.max), fill. One thread per output element.
#include <cmath>

#include "cuda/device_common.cuh"
#include "cuda/device_kernels.h"
#include "cuda/launch_config.h"

namespace osmi::cuda {
namespace {

__device__ __forceinline__ size_t global_index() {
  return static_cast<size_t>(blockIdx.x) * blockDim.x + threadIdx.x;
}

__global__ void avgpool_kernel(const AvgPoolStep s) {
  const int oh = s.h / 2, ow = s.w / 2;
  const size_t i = global_index();
  if (i >= static_cast<size_t>(s.c) * oh * ow) return;
  const int ox = static_cast<int>(i % ow), oy = static_cast<int>(i / ow % oh);
  const size_t ch = i / (static_cast<size_t>(oh) * ow);
  const float* r0 = s.x + (ch * s.h + 2 * oy) * s.w + 2 * ox;
  const float* r1 = r0 + s.w;
  const double sum = static_cast<double>(r0[0]) + r0[1] + r1[0] + r1[1];
  s.y[i] = static_cast<float>(sum * 0.25);
}

__global__ void to_tokens_kernel(const ToTokensStep s) {  // y[p][c] = x[c][p]
  const size_t i = global_index();
  if (i >= static_cast<size_t>(s.c) * s.hw) return;
  const size_t p = i / s.c, ch = i % s.c;
  s.y[i] = s.x[ch * s.hw + p];
}

__global__ void posenc_kernel(const PosEncStep s) {
  const int width = 2 * s.feats;
  const size_t i = global_index();
  if (i >= static_cast<size_t>(s.h) * s.w * width) return;
  const int col = static_cast<int>(i % width);
  const size_t pos = i / width;
  const int r = static_cast<int>(pos / s.w), c = static_cast<int>(pos % s.w);
  const bool y_half = col < s.feats;
  const int k = y_half ? col : col - s.feats;
  const int idx = y_half ? r : c, n = y_half ? s.h : s.w;
  // sine_posenc2d_ref.cpp, operation for operation in float32; sin/cos in double, rounded once.
  const float embed = (static_cast<float>(idx + 1) / (static_cast<float>(n) + s.eps)) * s.scale;
  const float dim_t = powf(s.temperature, static_cast<float>(2 * (k / 2)) / static_cast<float>(s.feats));
  const float arg = embed / dim_t;
  s.p[i] = static_cast<float>(k % 2 == 0 ? sin(static_cast<double>(arg)) : cos(static_cast<double>(arg)));
}

__global__ void sigmoid_kernel(const SigmoidStep s) {
  const size_t i = global_index();
  if (i < s.n) s.y[i] = 1.0f / (1.0f + expf(-s.x[i]));
}

__global__ void max_kernel(const MaxStep s) {
  const size_t i = global_index();
  if (s.axis == 0) {  // y[j] = max_i x[i][j]
    if (i >= static_cast<size_t>(s.cols)) return;
    float m = s.x[i];
    for (int r = 1; r < s.rows; ++r) {
      const float v = s.x[static_cast<size_t>(r) * s.cols + i];
      if (v > m || isnan(v)) m = v;
    }
    s.y[i] = m;
  } else {  // y[i] = max_j x[i][j]
    if (i >= static_cast<size_t>(s.rows)) return;
    const float* xi = s.x + i * s.cols;
    float m = xi[0];
    for (int j = 1; j < s.cols; ++j)
      if (xi[j] > m || isnan(xi[j])) m = xi[j];
    s.y[i] = m;
  }
}

__global__ void fill_kernel(const FillStep s) {
  const size_t i = global_index();
  if (i < s.n) s.y[i] = s.value;
}

template <typename Args>
cudaError_t launch_1d(void (*kernel)(Args), const Args& s, size_t n, cudaStream_t stream) {
  if (n == 0) return cudaSuccess;
  const LaunchDims d = elementwise_launch(n);
  kernel<<<d.gx, d.block, 0, stream>>>(s);
  return cudaGetLastError();
}

}  // namespace

cudaError_t launch_avgpool(const AvgPoolStep& s, cudaStream_t stream) {
  return launch_1d(avgpool_kernel, s, static_cast<size_t>(s.c) * (s.h / 2) * (s.w / 2), stream);
}
cudaError_t launch_to_tokens(const ToTokensStep& s, cudaStream_t stream) {
  return launch_1d(to_tokens_kernel, s, static_cast<size_t>(s.c) * s.hw, stream);
}
cudaError_t launch_posenc(const PosEncStep& s, cudaStream_t stream) {
  return launch_1d(posenc_kernel, s, static_cast<size_t>(s.h) * s.w * 2 * s.feats, stream);
}
cudaError_t launch_sigmoid(const SigmoidStep& s, cudaStream_t stream) {
  return launch_1d(sigmoid_kernel, s, s.n, stream);
}
cudaError_t launch_max(const MaxStep& s, cudaStream_t stream) {
  if (s.rows <= 0 || s.cols <= 0) return cudaSuccess;  // as the reference: nothing to write
  return launch_1d(max_kernel, s, static_cast<size_t>(s.axis == 0 ? s.cols : s.rows), stream);
}
cudaError_t launch_fill(const FillStep& s, cudaStream_t stream) {
  return launch_1d(fill_kernel, s, s.n, stream);
}

}  // namespace osmi::cuda
