// norm.h entry points: ISA dispatch and the row split over the thread pool.
#include <algorithm>

#include "layernorm_isa.h"
#include "osmi/kernels/dispatch.h"
#include "osmi/kernels/norm.h"
#include "osmi/kernels/thread_pool.h"

namespace osmi::kernels {
namespace {

using LnRows = void (*)(int, int, int, const float*, const float*, const float*, const float*,
                        float, float*);

LnRows ln_rows() {
  switch (active_isa()) {
#if defined(OSMI_KERNELS_X86)
    case Isa::Avx512: return layernorm_rows__avx512;
    case Isa::Avx2: return layernorm_rows__avx2;
#elif defined(OSMI_KERNELS_ARM) && defined(__aarch64__)
    case Isa::Neon: return layernorm_rows__neon;
#endif
    default: return layernorm_rows__scalar;
  }
}

}  // namespace

void layernorm(int m, int n, const float* x, const float* residual, const float* gamma,
               const float* beta, float eps, float* y, ThreadPool* pool) {
  const LnRows fn = ln_rows();
  // Chunks of >= 16 rows (about 32K floats at n = 2048): enough work to amortise a pool wake-up.
  const int chunks = pool ? std::min(pool->threads() * 4, (m + 15) / 16) : 1;
  if (chunks <= 1) return fn(0, m, n, x, residual, gamma, beta, eps, y);
  pool->parallel_for(chunks, [&](int ch) {
    const int r0 = static_cast<int>(static_cast<int64_t>(m) * ch / chunks);
    const int r1 = static_cast<int>(static_cast<int64_t>(m) * (ch + 1) / chunks);
    fn(r0, r1, n, x, residual, gamma, beta, eps, y);
  });
}

size_t groupnorm_tokens_scratch_floats(int c) { return 3 * static_cast<size_t>(c); }

void groupnorm_tokens(int l, int c, int groups, const float* x, const float* gamma,
                      const float* beta, float eps, float* y, float* scratch) {
  switch (active_isa()) {
#if defined(OSMI_KERNELS_X86)
    case Isa::Avx512: return groupnorm_tokens__avx512(l, c, groups, x, gamma, beta, eps, y, scratch);
    case Isa::Avx2: return groupnorm_tokens__avx2(l, c, groups, x, gamma, beta, eps, y, scratch);
#elif defined(OSMI_KERNELS_ARM) && defined(__aarch64__)
    case Isa::Neon: return groupnorm_tokens__neon(l, c, groups, x, gamma, beta, eps, y, scratch);
#endif
    default: return groupnorm_tokens__scalar(l, c, groups, x, gamma, beta, eps, y, scratch);
  }
}

void groupnorm_nchw(int c, int hw, int groups, const float* x, const float* gamma,
                    const float* beta, float eps, float* y) {
  switch (active_isa()) {
#if defined(OSMI_KERNELS_X86)
    case Isa::Avx512: return groupnorm_nchw__avx512(c, hw, groups, x, gamma, beta, eps, y);
    case Isa::Avx2: return groupnorm_nchw__avx2(c, hw, groups, x, gamma, beta, eps, y);
#elif defined(OSMI_KERNELS_ARM) && defined(__aarch64__)
    case Isa::Neon: return groupnorm_nchw__neon(c, hw, groups, x, gamma, beta, eps, y);
#endif
    default: return groupnorm_nchw__scalar(c, hw, groups, x, gamma, beta, eps, y);
  }
}

}  // namespace osmi::kernels
