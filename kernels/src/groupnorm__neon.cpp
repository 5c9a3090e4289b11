#include "layernorm_impl.h"
#include "layernorm_isa.h"

// The vector traits are AArch64 NEON (vdivq, vfmaq, vaddvq); on 32-bit ARM the dispatchers
// never select these variants, so the TU is empty there.
#if defined(__aarch64__)
namespace osmi::kernels {

void groupnorm_tokens__neon(int l, int c, int groups, const float* x, const float* gamma,
                          const float* beta, float eps, float* y, float* scratch) {
  groupnorm_tokens_t<F32x4>(l, c, groups, x, gamma, beta, eps, y, scratch);
}

void groupnorm_nchw__neon(int c, int hw, int groups, const float* x, const float* gamma,
                        const float* beta, float eps, float* y) {
  groupnorm_nchw_t<F32x4>(c, hw, groups, x, gamma, beta, eps, y);
}

}  // namespace osmi::kernels
#endif  // __aarch64__
