// vmath.h entry points: the scalar variants (same polynomial, one lane) and the dispatch.
#include "osmi/kernels/dispatch.h"
#include "osmi/kernels/vmath.h"
#include "vexp_isa.h"
#include "vexp_simd.h"

namespace osmi::kernels {

void vexp_f32__scalar(size_t n, const float* x, float* y) { vexp_array<F32x1, F32x1>(n, x, y); }
void vexp_f64__scalar(size_t n, const double* x, double* y) { vexp_array<F64x1, F64x1>(n, x, y); }
void vlog_f32__scalar(size_t n, const float* x, float* y) { vlog_array<F32x1, F32x1>(n, x, y); }
void vlog_f64__scalar(size_t n, const double* x, double* y) { vlog_array<F64x1, F64x1>(n, x, y); }

// One switch per call: the ISA can change between calls (set_isa in tests).
#if defined(OSMI_KERNELS_X86)
#define OSMI_VMATH_DISPATCH(fn, ...)                                  \
  switch (active_isa()) {                                             \
    case Isa::Avx512: return fn##__avx512(__VA_ARGS__);               \
    case Isa::Avx2: return fn##__avx2(__VA_ARGS__);                   \
    default: return fn##__scalar(__VA_ARGS__);                        \
  }
#elif defined(OSMI_KERNELS_ARM) && defined(__aarch64__)
#define OSMI_VMATH_DISPATCH(fn, ...)                                  \
  if (active_isa() == Isa::Neon) return fn##__neon(__VA_ARGS__);      \
  return fn##__scalar(__VA_ARGS__);
#else
#define OSMI_VMATH_DISPATCH(fn, ...) return fn##__scalar(__VA_ARGS__);
#endif

void vexp_f32(size_t n, const float* x, float* y) { OSMI_VMATH_DISPATCH(vexp_f32, n, x, y) }
void vexp_f64(size_t n, const double* x, double* y) { OSMI_VMATH_DISPATCH(vexp_f64, n, x, y) }
void vlog_f32(size_t n, const float* x, float* y) { OSMI_VMATH_DISPATCH(vlog_f32, n, x, y) }
void vlog_f64(size_t n, const double* x, double* y) { OSMI_VMATH_DISPATCH(vlog_f64, n, x, y) }

}  // namespace osmi::kernels
