#include "layernorm_impl.h"
#include "layernorm_isa.h"

namespace osmi::kernels {

void layernorm_rows__neon(int r0, int r1, int n, const float* x, const float* residual,
                        const float* gamma, const float* beta, float eps, float* y) {
  layernorm_rows<F32x4>(r0, r1, n, x, residual, gamma, beta, eps, y);
}

}  // namespace osmi::kernels
