#include "sinkhorn_impl.h"
#include "sinkhorn_isa.h"

// The vector traits are AArch64 NEON (vdivq, vfmaq, vaddvq); on 32-bit ARM the dispatchers
// never select these variants, so the TU is empty there.
#if defined(__aarch64__)
namespace osmi::kernels {

SinkhornResult sinkhorn_log_f64__neon(int n1, int n2, const double* a, const double* b,
                                   const double* cost, double reg, int max_iter, double tol,
                                   double* scratch) {
  return sinkhorn_single<F64x2>(n1, n2, a, b, cost, reg, max_iter, tol, scratch);
}

SinkhornResult sinkhorn_log_f32__neon(int n1, int n2, const float* a, const float* b,
                                   const float* cost, float reg, int max_iter, float tol,
                                   float* scratch) {
  return sinkhorn_single<F32x4>(n1, n2, a, b, cost, reg, max_iter, tol, scratch);
}

void sinkhorn_log_batch_f64__neon(int count, int n1, int n2, const double* a, const double* b,
                               const double* cost, double reg, int max_iter, double tol,
                               SinkhornResult* results, double* scratch) {
  sinkhorn_batch<F64x2>(count, n1, n2, a, b, cost, reg, max_iter, tol, results, scratch);
}

}  // namespace osmi::kernels
#endif  // __aarch64__
