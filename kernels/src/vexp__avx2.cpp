#include "vexp_isa.h"
#include "vexp_simd.h"

namespace osmi::kernels {

void vexp_f32__avx2(size_t n, const float* x, float* y) { vexp_array<F32x8, F32x1>(n, x, y); }
void vexp_f64__avx2(size_t n, const double* x, double* y) { vexp_array<F64x4, F64x1>(n, x, y); }

}  // namespace osmi::kernels
