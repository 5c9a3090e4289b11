// Elementwise activations and layout moves: sigmoid, LeakyReLU, max over an axis, concat,
// [C,HW] -> [HW,C] tokens.
#include <cmath>
#include <cstring>

#include "activation.h"
#include "osmi/kernels/reference.h"

namespace osmi::kernels {

void sigmoid_ref(size_t n, const float* x, float* y) {
  for (size_t i = 0; i < n; ++i) y[i] = sigmoid_scalar(x[i]);
}

void leaky_relu_ref(size_t n, const float* x, float slope, float* y) {
  for (size_t i = 0; i < n; ++i) y[i] = apply_act(x[i], Act::LeakyReLU, slope);
}

void max_over_axis_ref(int rows, int cols, int axis, const float* x, float* y) {
  if (rows <= 0 || cols <= 0) return;  // torch.max over an empty axis is an error; nothing to write
  if (axis == 0) {
    for (int j = 0; j < cols; ++j) y[j] = x[j];
    for (int i = 1; i < rows; ++i)
      for (int j = 0; j < cols; ++j) {
        const float v = x[static_cast<size_t>(i) * cols + j];
        if (v > y[j] || std::isnan(v)) y[j] = v;  // NaN propagates, as in torch.max
      }
  } else {
    for (int i = 0; i < rows; ++i) {
      const float* xi = x + static_cast<size_t>(i) * cols;
      float m = xi[0];
      for (int j = 1; j < cols; ++j)
        if (xi[j] > m || std::isnan(xi[j])) m = xi[j];
      y[i] = m;
    }
  }
}

void concat_ref(int count, const float* const* xs, const size_t* inner, size_t outer, float* y) {
  size_t row = 0;
  for (int b = 0; b < count; ++b) row += inner[b];
  for (size_t o = 0; o < outer; ++o) {
    float* dst = y + o * row;
    for (int b = 0; b < count; ++b) {
      if (inner[b] == 0) continue;
      std::memcpy(dst, xs[b] + o * inner[b], inner[b] * sizeof(float));
      dst += inner[b];
    }
  }
}

void nchw_to_tokens_ref(int c, int hw, const float* x, float* y) {
  for (int ch = 0; ch < c; ++ch)
    for (int p = 0; p < hw; ++p)
      y[static_cast<size_t>(p) * c + ch] = x[static_cast<size_t>(ch) * hw + p];
}

}  // namespace osmi::kernels
