#include "vexp_isa.h"
#include "vexp_simd.h"

// The vector traits are AArch64 NEON (vdivq, vfmaq, vaddvq); on 32-bit ARM the dispatchers
// never select these variants, so the TU is empty there.
#if defined(__aarch64__)
namespace osmi::kernels {

void vexp_f32__neon(size_t n, const float* x, float* y) { vexp_array<F32x4, F32x1>(n, x, y); }
void vexp_f64__neon(size_t n, const double* x, double* y) { vexp_array<F64x2, F64x1>(n, x, y); }

}  // namespace osmi::kernels
#endif  // __aarch64__
