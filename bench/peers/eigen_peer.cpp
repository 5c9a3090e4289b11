#include "eigen_peer.h"

#include <Eigen/Core>

namespace osmi::bench {

void eigen_gemm_nt(int m, int n, int k, const float* x, const float* w, float* y) {
  using RowMat = Eigen::Matrix<float, Eigen::Dynamic, Eigen::Dynamic, Eigen::RowMajor>;
  Eigen::Map<const RowMat> X(x, m, k), W(w, n, k);
  Eigen::Map<RowMat> Y(y, m, n);
  Y.noalias() = X * W.transpose();
}

void eigen_set_threads(int threads) { Eigen::setNbThreads(threads); }

const char* eigen_simd() { return Eigen::SimdInstructionSetsInUse(); }

}  // namespace osmi::bench
