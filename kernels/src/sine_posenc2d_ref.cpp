// SeqTR / mmdet SinePositionalEncoding(num_feats, normalize=True) over an all-valid h x w mask,
// spec §4.7(b). Every intermediate is rounded to float32 in the order PyTorch evaluates it
// (cumsum -> divide by (last + eps) -> times scale; dim_t = T^(2*floor(k/2)/num_feats);
// embed / dim_t; sin/cos), so the result matches the float32 PyTorch module to ~1 ulp.
#include <cmath>

#include "osmi/kernels/reference.h"

namespace osmi::kernels {
namespace {

// Normalised coordinate of grid index i (0-based) along an axis of length n.
float normalised_embed(int i, int n, float eps, float scale) {
  const float cum = static_cast<float>(i + 1);  // cumsum of the all-ones mask
  const float last = static_cast<float>(n) + eps;
  return (cum / last) * scale;
}

float dim_t(int k, int num_feats, float temperature) {
  const float exponent = static_cast<float>(2 * (k / 2)) / static_cast<float>(num_feats);
  return std::pow(temperature, exponent);  // float overload: torch's float32 pow
}

float sin_or_cos(float embed, int k, int num_feats, float temperature) {
  const float arg = embed / dim_t(k, num_feats, temperature);
  // Evaluate in double and round once: within half an ulp of the exact float32 sin/cos.
  return static_cast<float>(k % 2 == 0 ? std::sin(static_cast<double>(arg))
                                       : std::cos(static_cast<double>(arg)));
}

}  // namespace

void sine_posenc2d_ref(int h, int w, int num_feats, float temperature, float scale, float eps,
                       float* p) {
  const int width = 2 * num_feats;
  for (int r = 0; r < h; ++r) {
    const float y_embed = normalised_embed(r, h, eps, scale);
    for (int c = 0; c < w; ++c) {
      const float x_embed = normalised_embed(c, w, eps, scale);
      float* row = p + (static_cast<size_t>(r) * w + c) * width;
      for (int k = 0; k < num_feats; ++k) {
        row[k] = sin_or_cos(y_embed, k, num_feats, temperature);              // y half first
        row[num_feats + k] = sin_or_cos(x_embed, k, num_feats, temperature);  // then x half
      }
    }
  }
}

}  // namespace osmi::kernels
