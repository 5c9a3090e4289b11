// LayerNorm over the last axis with biased variance (spec §5). The residual is added in float32
// first, as PyTorch's post-norm layers do (norm(x + sublayer(x))), then normalised in double.
#include <cmath>

#include "osmi/kernels/reference.h"

namespace osmi::kernels {

void layernorm_ref(int m, int n, const float* x, const float* residual, const float* gamma,
                   const float* beta, float eps, float* y) {
  for (int i = 0; i < m; ++i) {
    const size_t row = static_cast<size_t>(i) * n;
    auto value = [&](int j) -> double {
      return residual ? static_cast<double>(x[row + j] + residual[row + j])
                      : static_cast<double>(x[row + j]);
    };
    double sum = 0.0;
    for (int j = 0; j < n; ++j) sum += value(j);
    const double mean = sum / n;
    double sq = 0.0;
    for (int j = 0; j < n; ++j) {
      const double d = value(j) - mean;
      sq += d * d;
    }
    const double inv_std = 1.0 / std::sqrt(sq / n + static_cast<double>(eps));
    // Each element is read before it is written, so y may alias x (or residual).
    for (int j = 0; j < n; ++j) {
      const double g = gamma ? gamma[j] : 1.0;
      const double b = beta ? beta[j] : 0.0;
      y[row + j] = static_cast<float>((value(j) - mean) * inv_std * g + b);
    }
  }
}

}  // namespace osmi::kernels
