// Scalar activations shared by the reference kernels (internal header, not part of the API).
#pragma once
#include <cmath>

#include "osmi/kernels/reference.h"

namespace osmi::kernels {

// PyTorch's definitions: LeakyReLU is x > 0 ? x : slope*x; sigmoid 1/(1+e^-x) evaluated in double
// and rounded once, so it is within one float ulp of torch.sigmoid.
inline float sigmoid_scalar(float x) {
  return static_cast<float>(1.0 / (1.0 + std::exp(-static_cast<double>(x))));
}

inline float apply_act(float v, Act act, float slope) {
  switch (act) {
    case Act::None: return v;
    case Act::ReLU: return v > 0.0f ? v : 0.0f;
    case Act::LeakyReLU: return v > 0.0f ? v : v * slope;
    case Act::Sigmoid: return sigmoid_scalar(v);
  }
  return v;
}

}  // namespace osmi::kernels
