// Vector exp / log over arrays, float32 and float64, on the active ISA (dispatch.h). One
// algorithm for every ISA (kernels/src/vexp_simd.h): Cody-Waite range reduction + polynomial.
//
// Accuracy, measured by tests/kernels/vmath_test.cpp against long-double std::exp/std::log on a
// dense sweep of ~1e6 points per range; the test enforces the bound on every ISA, the measured
// maximum (AVX-512 / AVX2 / scalar alike, to 0.05 ulp) is in parentheses:
//   vexp_f32: x in [-87.3, 0] (softmax inputs), [0, 88]:       <= 1.5 ulp (1.01)
//   vexp_f64: x in [-708, 0] (log-sum-exp terms), [0, 709]:    <= 1.5 ulp (0.97)
//   vlog_f32: x in [2^-20, 2^20], [1, 1e4] (log-sum-exp sums): <= 2.5 ulp (1.91)
//   vlog_f64: same ranges:                                     <= 2.5 ulp (1.93)
// Edges: exp(x) = +0 for x below ln(FLT_MIN) = -87.34 (ln(DBL_MIN) = -708.40), i.e. subnormal
// results are flushed; +inf above 88.376 (709.43); exp(-inf) = 0; NaN stays NaN.
// log(0) = -inf, log(x < 0) = NaN, log(inf) = inf, subnormal inputs are exact-scaled.
#pragma once
#include <cstddef>

namespace osmi::kernels {

void vexp_f32(size_t n, const float* x, float* y);   // y may equal x
void vexp_f64(size_t n, const double* x, double* y);
void vlog_f32(size_t n, const float* x, float* y);
void vlog_f64(size_t n, const double* x, double* y);

}  // namespace osmi::kernels
