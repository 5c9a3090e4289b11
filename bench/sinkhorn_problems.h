// The Sinkhorn benchmark problems, shared with bench/sinkhorn_bench.py so that POT times the
// same numbers: point sets from a 64-bit LCG (exact in Python's integers), uniform weights,
// Euclidean cost, reg 0.01 (spec §11's pml_reg), 1000 iterations, tol 1e-9.
#pragma once
#include <cmath>
#include <cstdint>
#include <vector>

namespace osmi::bench {

struct SinkhornProblem {
  int n1, n2;
  std::vector<double> a, b, cost;
};

inline double lcg_uniform(uint64_t* state) {
  *state = *state * 6364136223846793005ULL + 1442695040888963407ULL;
  return static_cast<double>(*state >> 11) * (1.0 / 9007199254740992.0);
}

// Problem `index` of the benchmark set: n1 sources then n2 targets, (u, v) pairs.
inline SinkhornProblem sinkhorn_problem(int n1, int n2, int index) {
  uint64_t s = 0x9E3779B97F4A7C15ULL * static_cast<uint64_t>(index + 1);
  std::vector<double> src(2 * n1), dst(2 * n2);
  for (auto& v : src) v = lcg_uniform(&s);
  for (auto& v : dst) v = lcg_uniform(&s);
  SinkhornProblem p{n1, n2, std::vector<double>(n1, 1.0 / n1), std::vector<double>(n2, 1.0 / n2),
                    std::vector<double>(static_cast<size_t>(n1) * n2)};
  for (int i = 0; i < n1; ++i)
    for (int j = 0; j < n2; ++j) {
      const double du = src[2 * i] - dst[2 * j], dv = src[2 * i + 1] - dst[2 * j + 1];
      p.cost[static_cast<size_t>(i) * n2 + j] = std::sqrt(du * du + dv * dv);
    }
  return p;
}

}  // namespace osmi::bench
