// sinkhorn.h: scalar (one-lane) variants, ISA dispatch, scratch sizes and the point-set form.
#include "osmi/kernels/sinkhorn.h"

#include <cmath>
#include <limits>

#include "osmi/kernels/dispatch.h"
#include "sinkhorn_impl.h"
#include "sinkhorn_isa.h"

namespace osmi::kernels {
SinkhornResult sinkhorn_log_f64__scalar(int n1, int n2, const double* a, const double* b,
                                   const double* cost, double reg, int max_iter, double tol,
                                   double* scratch) {
  return sinkhorn_single<F64x1>(n1, n2, a, b, cost, reg, max_iter, tol, scratch);
}

SinkhornResult sinkhorn_log_f32__scalar(int n1, int n2, const float* a, const float* b,
                                   const float* cost, float reg, int max_iter, float tol,
                                   float* scratch) {
  return sinkhorn_single<F32x1>(n1, n2, a, b, cost, reg, max_iter, tol, scratch);
}

void sinkhorn_log_batch_f64__scalar(int count, int n1, int n2, const double* a, const double* b,
                               const double* cost, double reg, int max_iter, double tol,
                               SinkhornResult* results, double* scratch) {
  sinkhorn_batch<F64x1>(count, n1, n2, a, b, cost, reg, max_iter, tol, results, scratch);
}

#if defined(OSMI_KERNELS_X86)
#define OSMI_SINKHORN_DISPATCH(fn, ...)                         \
  switch (active_isa()) {                                       \
    case Isa::Avx512: return fn##__avx512(__VA_ARGS__);         \
    case Isa::Avx2: return fn##__avx2(__VA_ARGS__);             \
    default: return fn##__scalar(__VA_ARGS__);                  \
  }
#elif defined(OSMI_KERNELS_ARM) && defined(__aarch64__)
#define OSMI_SINKHORN_DISPATCH(fn, ...)                                \
  if (active_isa() == Isa::Neon) return fn##__neon(__VA_ARGS__);       \
  return fn##__scalar(__VA_ARGS__);
#else
#define OSMI_SINKHORN_DISPATCH(fn, ...) return fn##__scalar(__VA_ARGS__);
#endif

size_t sinkhorn_log_scratch_doubles(int n1, int n2) {
  return sinkhorn_single_scratch<double>(n1, n2);
}
size_t sinkhorn_log_f32_scratch_floats(int n1, int n2) {
  return sinkhorn_single_scratch<float>(n1, n2);
}
size_t sinkhorn_log_batch_scratch_doubles(int n1, int n2) {
  return sinkhorn_batch_scratch(n1, n2);
}

SinkhornResult sinkhorn_log(int n1, int n2, const double* a, const double* b, const double* cost,
                            double reg, int max_iter, double tol, double* scratch) {
  OSMI_SINKHORN_DISPATCH(sinkhorn_log_f64, n1, n2, a, b, cost, reg, max_iter, tol, scratch)
}

SinkhornResult sinkhorn_log_f32(int n1, int n2, const float* a, const float* b, const float* cost,
                                float reg, int max_iter, float tol, float* scratch) {
  OSMI_SINKHORN_DISPATCH(sinkhorn_log_f32, n1, n2, a, b, cost, reg, max_iter, tol, scratch)
}

void sinkhorn_log_batch(int count, int n1, int n2, const double* a, const double* b,
                        const double* cost, double reg, int max_iter, double tol,
                        SinkhornResult* results, double* scratch) {
  OSMI_SINKHORN_DISPATCH(sinkhorn_log_batch_f64, count, n1, n2, a, b, cost, reg, max_iter, tol,
                         results, scratch)
}

// cost [n1][n2] | a [n1] | b [n2] | sinkhorn_log scratch
size_t sinkhorn_points_scratch_doubles_simd(int n1, int n2) {
  return static_cast<size_t>(n1) * n2 + n1 + n2 + sinkhorn_log_scratch_doubles(n1, n2);
}

SinkhornResult sinkhorn_points(int n1, const double* src, int n2, const double* dst, double reg,
                               int max_iter, double tol, double* scratch) {
  constexpr double kNaN = std::numeric_limits<double>::quiet_NaN();
  if (n1 <= 0 || n2 <= 0) return {kNaN, 0, kNaN};
  double* cost = scratch;
  double* a = cost + static_cast<size_t>(n1) * n2;
  double* b = a + n1;
  for (int i = 0; i < n1; ++i) {
    a[i] = 1.0 / n1;
    for (int j = 0; j < n2; ++j) {
      const double du = src[2 * i] - dst[2 * j], dv = src[2 * i + 1] - dst[2 * j + 1];
      cost[static_cast<size_t>(i) * n2 + j] = std::sqrt(du * du + dv * dv);
    }
  }
  for (int j = 0; j < n2; ++j) b[j] = 1.0 / n2;
  return sinkhorn_log(n1, n2, a, b, cost, reg, max_iter, tol, b + n2);
}

int compact_valid_gt_vertices(int n, double* xy) {
  int kept = 0;
  for (int i = 0; i < n; ++i) {
    const double u = xy[2 * i], v = xy[2 * i + 1];
    if (!(u >= 0.0 && v >= 0.0)) continue;  // (-1, -1) padding; NaN is not valid either
    xy[2 * kept] = u;
    xy[2 * kept + 1] = v;
    ++kept;
  }
  return kept;
}

}  // namespace osmi::kernels
