// Log-domain Sinkhorn, spec §11: POT 0.8's ot.bregman.sinkhorn_log operation for operation
// (M~ = -C/reg; column update, then row update; marginal check on every 10th iteration starting at
// it = 0; result <C, P~> without the entropy term), in float64.
#include <algorithm>
#include <cmath>
#include <limits>

#include "osmi/kernels/reference.h"

namespace osmi::kernels {
namespace {

constexpr double kNaN = std::numeric_limits<double>::quiet_NaN();

// scipy.special.logsumexp over k of z(k): shift by the max (0 when the max is not finite).
template <typename Z>
double logsumexp(int count, Z z) {
  double zmax = -INFINITY;
  for (int k = 0; k < count; ++k) zmax = std::max(zmax, z(k));
  if (!std::isfinite(zmax)) zmax = 0.0;
  double sum = 0.0;
  for (int k = 0; k < count; ++k) sum += std::exp(z(k) - zmax);
  return std::log(sum) + zmax;
}

// ||col - b||_2 with col_j = sum_i exp(M~_ij + f_i + g_j), the right-marginal violation.
double marginal_error(int n1, int n2, const double* b, const double* cost, double reg,
                      const double* f, const double* g, double* col) {
  for (int j = 0; j < n2; ++j) col[j] = 0.0;
  for (int i = 0; i < n1; ++i)
    for (int j = 0; j < n2; ++j)
      col[j] += std::exp(-cost[static_cast<size_t>(i) * n2 + j] / reg + f[i] + g[j]);
  double sq = 0.0;
  for (int j = 0; j < n2; ++j) sq += (col[j] - b[j]) * (col[j] - b[j]);
  return std::sqrt(sq);
}

}  // namespace

// f [n1] | g [n2] | col [n2]
size_t sinkhorn_scratch_doubles(int n1, int n2) {
  return static_cast<size_t>(n1) + 2 * static_cast<size_t>(n2);
}

SinkhornResult sinkhorn_log_ref(int n1, int n2, const double* a, const double* b,
                                const double* cost, double reg, int max_iter, double tol,
                                double* scratch) {
  // Malformed problems give NaN rather than undefined behaviour; callers validate first.
  if (n1 <= 0 || n2 <= 0 || !(reg > 0.0) || max_iter < 0) return {kNaN, 0, kNaN};
  double* f = scratch;
  double* g = f + n1;
  double* col = g + n2;
  for (int i = 0; i < n1; ++i) f[i] = 0.0;
  for (int j = 0; j < n2; ++j) g[j] = 0.0;
  // M~_ij = -C_ij / reg, recomputed on use: the same double operation as POT's Mr = -M / reg.
  auto mr = [&](int i, int j) { return -cost[static_cast<size_t>(i) * n2 + j] / reg; };

  SinkhornResult result{0.0, max_iter, kNaN};
  bool checked = false;
  for (int it = 0; it < max_iter; ++it) {
    for (int j = 0; j < n2; ++j)
      g[j] = std::log(b[j]) - logsumexp(n1, [&](int i) { return mr(i, j) + f[i]; });
    for (int i = 0; i < n1; ++i)
      f[i] = std::log(a[i]) - logsumexp(n2, [&](int j) { return mr(i, j) + g[j]; });
    if (it % 10 == 0) {
      result.marginal_error = marginal_error(n1, n2, b, cost, reg, f, g, col);
      checked = true;
      if (result.marginal_error < tol) {
        result.iterations = it + 1;
        break;
      }
    }
  }
  // max_iter == 0 runs no check; report the violation of the plan actually returned.
  if (!checked) result.marginal_error = marginal_error(n1, n2, b, cost, reg, f, g, col);

  double total = 0.0;
  for (int i = 0; i < n1; ++i)
    for (int j = 0; j < n2; ++j) {
      const double c = cost[static_cast<size_t>(i) * n2 + j];
      total += c * std::exp(mr(i, j) + f[i] + g[j]);
    }
  result.cost = total;
  return result;
}

// cost [n1][n2] | a [n1] | b [n2] | sinkhorn scratch
size_t sinkhorn_points_scratch_doubles(int n1, int n2) {
  return static_cast<size_t>(n1) * n2 + n1 + n2 + sinkhorn_scratch_doubles(n1, n2);
}

SinkhornResult sinkhorn_points_ref(int n1, const double* src, int n2, const double* dst,
                                   double reg, int max_iter, double tol, double* scratch) {
  if (n1 <= 0 || n2 <= 0) return {kNaN, 0, kNaN};
  double* cost = scratch;
  double* a = cost + static_cast<size_t>(n1) * n2;
  double* b = a + n1;
  double* rest = b + n2;
  for (int i = 0; i < n1; ++i) {
    a[i] = 1.0 / n1;
    for (int j = 0; j < n2; ++j) {
      // Direct Euclidean distance (spec §11 C_ij), exactly 0 for coincident points.
      const double du = src[2 * i] - dst[2 * j], dv = src[2 * i + 1] - dst[2 * j + 1];
      cost[static_cast<size_t>(i) * n2 + j] = std::sqrt(du * du + dv * dv);
    }
  }
  for (int j = 0; j < n2; ++j) b[j] = 1.0 / n2;
  return sinkhorn_log_ref(n1, n2, a, b, cost, reg, max_iter, tol, rest);
}

}  // namespace osmi::kernels
