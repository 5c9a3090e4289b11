// y = act(x W^T + b) (+ residual): one double dot product per output, PyTorch's weight layout.
#include "activation.h"
#include "osmi/kernels/reference.h"

namespace osmi::kernels {

void linear_ref(int m, int k, int n, const float* x, const float* weight, const float* bias,
                const float* residual, Act act, float slope, float* y) {
  for (int i = 0; i < m; ++i) {
    const float* xi = x + static_cast<size_t>(i) * k;
    for (int o = 0; o < n; ++o) {
      const float* wo = weight + static_cast<size_t>(o) * k;
      double acc = bias ? static_cast<double>(bias[o]) : 0.0;
      for (int j = 0; j < k; ++j) acc += static_cast<double>(xi[j]) * wo[j];
      const size_t idx = static_cast<size_t>(i) * n + o;
      float v = apply_act(static_cast<float>(acc), act, slope);
      if (residual) v += residual[idx];
      y[idx] = v;
    }
  }
}

}  // namespace osmi::kernels
