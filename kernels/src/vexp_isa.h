// Per-ISA variants of the vmath.h entry points (private). Names follow the file-name = function
// name rule: vexp_f32__avx512 lives in vexp__avx512.cpp.
#pragma once
#include <cstddef>

namespace osmi::kernels {

#define OSMI_VMATH_DECL(isa)                                      \
  void vexp_f32__##isa(size_t n, const float* x, float* y);     \
  void vexp_f64__##isa(size_t n, const double* x, double* y);   \
  void vlog_f32__##isa(size_t n, const float* x, float* y);     \
  void vlog_f64__##isa(size_t n, const double* x, double* y);
OSMI_VMATH_DECL(scalar)
OSMI_VMATH_DECL(avx2)
OSMI_VMATH_DECL(avx512)
OSMI_VMATH_DECL(neon)
#undef OSMI_VMATH_DECL

}  // namespace osmi::kernels
