// Per-ISA variants behind norm.h (private): layernorm_rows__avx512 is in layernorm__avx512.cpp,
// groupnorm_*__avx512 in groupnorm__avx512.cpp.
#pragma once

namespace osmi::kernels {

#define OSMI_NORM_DECL(isa)                                                                      \
  void layernorm_rows__##isa(int r0, int r1, int n, const float* x, const float* residual,      \
                             const float* gamma, const float* beta, float eps, float* y);       \
  void groupnorm_tokens__##isa(int l, int c, int groups, const float* x, const float* gamma,    \
                               const float* beta, float eps, float* y, float* scratch);         \
  void groupnorm_nchw__##isa(int c, int hw, int groups, const float* x, const float* gamma,     \
                             const float* beta, float eps, float* y);
OSMI_NORM_DECL(scalar)
OSMI_NORM_DECL(avx2)
OSMI_NORM_DECL(avx512)
OSMI_NORM_DECL(neon)
#undef OSMI_NORM_DECL

}  // namespace osmi::kernels
