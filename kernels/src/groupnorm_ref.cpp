// GroupNorm (spec §5): contiguous groups of c/groups channels, statistics over (group channels x
// positions) with biased variance, per-channel affine. Two layouts of the same math.
#include <cmath>

#include "osmi/kernels/reference.h"

namespace osmi::kernels {
namespace {

// Element (position p, channel ch) lives at x[p * pos_stride + ch * ch_stride].
void groupnorm_strided(int positions, int c, int groups, size_t pos_stride, size_t ch_stride,
                       const float* x, const float* gamma, const float* beta, float eps,
                       float* y) {
  const int cg = c / groups;
  const double count = static_cast<double>(cg) * positions;
  for (int g = 0; g < groups; ++g) {
    double sum = 0.0;
    for (int ch = g * cg; ch < (g + 1) * cg; ++ch)
      for (int p = 0; p < positions; ++p) sum += x[p * pos_stride + ch * ch_stride];
    const double mean = sum / count;
    double sq = 0.0;
    for (int ch = g * cg; ch < (g + 1) * cg; ++ch)
      for (int p = 0; p < positions; ++p) {
        const double d = x[p * pos_stride + ch * ch_stride] - mean;
        sq += d * d;
      }
    const double inv_std = 1.0 / std::sqrt(sq / count + static_cast<double>(eps));
    for (int ch = g * cg; ch < (g + 1) * cg; ++ch) {
      const double ga = gamma ? gamma[ch] : 1.0;
      const double be = beta ? beta[ch] : 0.0;
      for (int p = 0; p < positions; ++p) {
        const size_t idx = p * pos_stride + ch * ch_stride;
        y[idx] = static_cast<float>((x[idx] - mean) * inv_std * ga + be);
      }
    }
  }
}

}  // namespace

void groupnorm_tokens_ref(int l, int c, int groups, const float* x, const float* gamma,
                          const float* beta, float eps, float* y) {
  groupnorm_strided(l, c, groups, static_cast<size_t>(c), 1, x, gamma, beta, eps, y);
}

void groupnorm_nchw_ref(int c, int hw, int groups, const float* x, const float* gamma,
                        const float* beta, float eps, float* y) {
  groupnorm_strided(hw, c, groups, 1, static_cast<size_t>(hw), x, gamma, beta, eps, y);
}

}  // namespace osmi::kernels
