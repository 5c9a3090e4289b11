// Eigen GEMM peer, compiled in its own translation unit with -march=native: Eigen picks its
// SIMD width at compile time, so at the baseline ISA it would run SSE2 code and look 4x slower
// than it is.
#pragma once

namespace osmi::bench {
// y[m][n] = x[m][k] · w[n][k]^T, all row-major.
void eigen_gemm_nt(int m, int n, int k, const float* x, const float* w, float* y);
void eigen_set_threads(int threads);
const char* eigen_simd();  // Eigen::SimdInstructionSetsInUse()
}  // namespace osmi::bench
