#include "layernorm_impl.h"
#include "layernorm_isa.h"

// The vector traits are AArch64 NEON (vdivq, vfmaq, vaddvq); on 32-bit ARM the dispatchers
// never select these variants, so the TU is empty there.
#if defined(__aarch64__)
namespace osmi::kernels {

void layernorm_rows__neon(int r0, int r1, int n, const float* x, const float* residual,
                        const float* gamma, const float* beta, float eps, float* y) {
  layernorm_rows<F32x4>(r0, r1, n, x, residual, gamma, beta, eps, y);
}

}  // namespace osmi::kernels
#endif  // __aarch64__
