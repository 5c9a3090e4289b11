// The one random-input generator of the C++ tests: n floats uniform in [-1, 1) from mt19937(seed).
// Every kernel, converter and CUDA-plan test draws its inputs here, so a given seed means the same
// data in all of them.
#pragma once
#include <cstddef>
#include <cstdint>
#include <random>
#include <vector>

namespace osmi::test {

inline std::vector<float> random_floats(size_t n, uint32_t seed) {
  std::mt19937 rng(seed);
  std::uniform_real_distribution<float> d(-1.0f, 1.0f);
  std::vector<float> v(n);
  for (float& x : v) x = d(rng);
  return v;
}

}  // namespace osmi::test
