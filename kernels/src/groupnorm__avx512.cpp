#include "layernorm_impl.h"
#include "layernorm_isa.h"

namespace osmi::kernels {

void groupnorm_tokens__avx512(int l, int c, int groups, const float* x, const float* gamma,
                          const float* beta, float eps, float* y, float* scratch) {
  groupnorm_tokens_t<F32x16>(l, c, groups, x, gamma, beta, eps, y, scratch);
}

void groupnorm_nchw__avx512(int c, int hw, int groups, const float* x, const float* gamma,
                        const float* beta, float eps, float* y) {
  groupnorm_nchw_t<F32x16>(c, hw, groups, x, gamma, beta, eps, y);
}

}  // namespace osmi::kernels
