// Log-domain Sinkhorn templates over the vexp_simd.h traits (private; instantiated per ISA in
// sinkhorn__<isa>.cpp and with the one-lane traits in sinkhorn.cpp).
//
// Single problem: M~ = -C/reg is stored twice, row-major [n1][p2] and transposed [n2][p1], so
// both the column update (LSE over i, vector across j) and the row update (LSE over j, vector
// across i) are vertical SIMD with no horizontal reductions. Every lane accumulates over k in the
// reference's order, so only exp/log rounding differs from sinkhorn_log_ref. Padding lanes hold
// M~ = 0 and weights 1, stay finite, and are never read as a broadcast operand.
// Batch: lane p = problem p of a group, layout [element][lane]; same per-lane arithmetic.
//
// Gibbs-kernel form of the updates (float64 only). With K = exp(M~) precomputed,
//   LSE_i(M~_ij + f_i) = s + log(sum_i K_ij exp(f_i - s)),  s = max_i f_i,
// so an update costs n exps, an n1 x n2 multiply-add and n logs instead of n1 x n2 exps. It is
// safe when every K_ij is a normal double: for min M~ >= -600 each sum has a term >= e^-600
// (the row attaining s), so nothing underflows and every term keeps its relative precision (it
// is in fact more accurate than exp(M~ + f - zmax), whose argument is rounded at magnitude
// |M~| ~ 141). With negative costs (M~ > 0) the bound is on the range: for max M~ - min M~
// <= 600 the sum's largest term is >= e^(min M~) while a term whose exp(h_k - s) flushes to 0
// (< e^-708) is < e^(max M~ - 708), i.e. < e^-108 of it; and every K_ij is finite.
// Otherwise (large |C|/reg) and in float32 (e^-141 is below FLT_MIN: the reason spec
// §11 forbids the plain kernel in float32) the per-element log-domain form runs.
//
// Scaling form (float64, single and batched, tried first when K is usable). With u = exp(f) and
// v = exp(g) the two updates read v_j = b_j / sum_i K_ij u_i and u_i = a_i / sum_j K_ij v_j:
// Sinkhorn-Knopp, which spec §11 notes is iterate-for-iterate the same algorithm (POT's default
// method). A half-iteration is one matrix-vector product and one division, with no max, exp or
// log on its dependency chain, and at 10x10 that chain is what bounds the time. It is exact up
// to rounding while every sum and every scaling lies in [2^-960, 2^960]: no term can then
// overflow (all are >= 0 and <= their sum), and an underflowing product's absolute error
// (<= 2^-1075) is below 2^-115 of its sum. A running min/max over the real lanes checks that
// bound at every update, off the dependency chain. If it ever fails (a sum or a potential
// beyond +-665 nats = 2^+-960, a zero weight, ...), the problem (in a batch: its group of
// lanes) is rerun from the start in the Gibbs or per-element log form.
#pragma once
#include <algorithm>
#include <cmath>
#include <limits>
#include <type_traits>

#include "osmi/kernels/reference.h"
#include "vexp_simd.h"

namespace osmi::kernels {
namespace {

constexpr int kSinkPad = 16;    // single problem: rows padded for the widest vector (16 floats)
constexpr int kSinkLanes = 8;   // batch: problems per group, the widest double vector
inline int sink_pad(int n) { return (n + kSinkPad - 1) / kSinkPad * kSinkPad; }
inline int round_up(int n, int m) { return (n + m - 1) / m * m; }

template <typename S>
size_t sinkhorn_single_scratch(int n1, int n2) {
  const size_t p1 = sink_pad(n1), p2 = sink_pad(n2);
  // M, K [n1][p2] | MT, KT [n2][p1] | f, loga, u [p1] | g, logb, col, v [p2]
  return 2 * (static_cast<size_t>(n1) * p2 + static_cast<size_t>(n2) * p1) + 3 * p1 + 4 * p2;
}

inline size_t sinkhorn_batch_scratch(int n1, int n2) {
  // M, K [n1*n2] | f, loga, f_final, u [n1] | g, logb, b, g_final, v [n2], each x kSinkLanes
  return (2 * static_cast<size_t>(n1) * n2 + 4 * static_cast<size_t>(n1) + 5 * static_cast<size_t>(n2)) *
         kSinkLanes;
}

// scipy's logsumexp shift: a non-finite max is replaced by 0 (z - z is 0 only when z is finite).
template <typename T>
inline typename T::V finite_or_zero(typename T::V z) {
  return T::select(T::eq(T::sub(z, z), T::zero()), z, T::zero());
}

// out[c] = logw[c] - LSE_k(src[k][c] + h[k]), k < count, for lanes c < lanes (multiple of N).
template <typename T>
inline void lse_update(int count, int lanes, const typename T::S* src, int ld,
                       const typename T::S* h, const typename T::S* logw, typename T::S* out) {
  using S = typename T::S;
  using V = typename T::V;
  for (int c = 0; c < lanes; c += T::N) {
    V zmax = T::set1(-std::numeric_limits<S>::infinity());
    for (int k = 0; k < count; ++k)
      zmax = T::max(zmax, T::add(T::load(src + static_cast<size_t>(k) * ld + c), T::set1(h[k])));
    zmax = finite_or_zero<T>(zmax);
    V sum = T::zero();
    for (int k = 0; k < count; ++k) {
      const V z = T::add(T::load(src + static_cast<size_t>(k) * ld + c), T::set1(h[k]));
      sum = T::add(sum, vexp<T>(T::sub(z, zmax)));
    }
    T::store(out + c, T::sub(T::load(logw + c), T::add(vlog<T>(sum), zmax)));
  }
}

// Gibbs-kernel form: out[c] = logw[c] - (log(sum_k kmat[k][c] exp(h[k] - s)) + s), s = max h
// (over the count real entries; a non-finite max becomes 0 as in finite_or_zero). u: scratch
// of round_up(count, N).
template <typename T>
inline void kernel_update(int count, int lanes, const typename T::S* kmat, int ld,
                          const typename T::S* h, const typename T::S* logw, typename T::S* u,
                          typename T::S* out) {
  using S = typename T::S;
  using V = typename T::V;
  S smax = -std::numeric_limits<S>::infinity();
  for (int k = 0; k < count; ++k) smax = std::max(smax, h[k]);
  if (!std::isfinite(smax)) smax = 0;
  const V sv = T::set1(smax);
  int k = 0;
  for (; k + T::N <= count; k += T::N) T::store(u + k, vexp<T>(T::sub(T::load(h + k), sv)));
  using T1 = std::conditional_t<sizeof(S) == 4, F32x1, F64x1>;
  for (; k < count; ++k) u[k] = vexp<T1>(h[k] - smax);
  for (int c = 0; c < lanes; c += T::N) {
    V a0 = T::zero(), a1 = T::zero();  // two chains: the FMA latency, not the port, binds here
    int j = 0;
    for (; j + 1 < count; j += 2) {
      a0 = T::fma(T::load(kmat + static_cast<size_t>(j) * ld + c), T::set1(u[j]), a0);
      a1 = T::fma(T::load(kmat + static_cast<size_t>(j + 1) * ld + c), T::set1(u[j + 1]), a1);
    }
    if (j < count) a0 = T::fma(T::load(kmat + static_cast<size_t>(j) * ld + c), T::set1(u[j]), a0);
    T::store(out + c, T::sub(T::load(logw + c), T::add(vlog<T>(T::add(a0, a1)), sv)));
  }
}

// The scaling form's range bound (header comment): running per-lane min/max of its sums and
// scalings. A NaN is never taken into them, but the 0 or inf that precedes any NaN here is.
template <typename T>
struct ScaleRange {
  using S = typename T::S;
  using V = typename T::V;
  V lo = T::set1(S(1)), hi = T::set1(S(1));
  void track(V sum, V q) {
    lo = T::min(T::min(sum, q), lo);  // min(x, lo) keeps lo when x is NaN
    hi = T::max(T::max(sum, q), hi);
  }
  bool ok() const {  // every lane within [2^-960, 2^960]
    alignas(64) S l[16], h[16];
    T::store(l, lo);
    T::store(h, hi);
    const S kLo = std::ldexp(S(1), -960), kHi = std::ldexp(S(1), 960);
    bool in = true;
    for (int q = 0; q < T::N; ++q) in = in && l[q] >= kLo && h[q] <= kHi;
    return in;
  }
};

// out[c] = w[c] / sum_k kmat[k][c] h[k], for lanes c < lanes (multiple of N); the sums and
// quotients of the real lanes c < n go into `range`.
template <typename T>
inline void scale_update(int count, int lanes, int n, const typename T::S* kmat, int ld,
                         const typename T::S* h, const typename T::S* w, typename T::S* out,
                         ScaleRange<T>& range) {
  using S = typename T::S;
  using V = typename T::V;
  alignas(64) static constexpr S kIota[16] = {0, 1, 2, 3, 4, 5, 6, 7, 8, 9, 10, 11, 12, 13, 14, 15};
  static_assert(T::N <= 16);
  const V one = T::set1(S(1));
  for (int c = 0; c < lanes; c += T::N) {
    V a0 = T::zero(), a1 = T::zero();  // two chains, as in kernel_update
    int k = 0;
    for (; k + 1 < count; k += 2) {
      a0 = T::fma(T::load(kmat + static_cast<size_t>(k) * ld + c), T::set1(h[k]), a0);
      a1 = T::fma(T::load(kmat + static_cast<size_t>(k + 1) * ld + c), T::set1(h[k + 1]), a1);
    }
    if (k < count) a0 = T::fma(T::load(kmat + static_cast<size_t>(k) * ld + c), T::set1(h[k]), a0);
    const V sum = T::add(a0, a1);
    const V q = T::div(T::load(w + c), sum);
    T::store(out + c, q);
    const auto real = T::lt(T::add(T::load(kIota), T::set1(S(c))), T::set1(S(n)));
    range.track(T::select(real, sum, one), T::select(real, q, one));
  }
}

// ||col - b||_2 over the n2 real lanes, with col[c .. c+N) = column(c) for c < lanes.
template <typename T, typename Column>
inline double marginal_norm(int n2, int lanes, const typename T::S* b, typename T::S* col,
                            Column column) {
  using S = typename T::S;
  for (int c = 0; c < lanes; c += T::N) T::store(col + c, column(c));
  S sq = 0;
  for (int j = 0; j < n2; ++j) sq += (col[j] - b[j]) * (col[j] - b[j]);
  return std::sqrt(static_cast<double>(sq));
}

// The scaling form's plan marginal: col_j = v_j sum_i K_ij u_i.
template <typename T>
inline double scaled_marginal(int n1, int n2, int lanes, const typename T::S* km, int ld,
                              const typename T::S* u, const typename T::S* v,
                              const typename T::S* b, typename T::S* col) {
  return marginal_norm<T>(n2, lanes, b, col, [&](int c) {
    typename T::V acc = T::zero();
    for (int i = 0; i < n1; ++i)
      acc = T::fma(T::load(km + static_cast<size_t>(i) * ld + c), T::set1(u[i]), acc);
    return T::mul(acc, T::load(v + c));
  });
}

// The scaling form's loop (see the header comment), on K [n1][p2] and K^T [n2][p1]. u [p1] and
// v [p2] return the scalings; apad [p1], bpad [p2] are a, b with padding lanes 1. Returns false,
// with *result unspecified, when the range bound failed.
template <typename T>
bool knopp_single(int n1, int n2, const typename T::S* km, int p2, const typename T::S* kt, int p1,
                  const typename T::S* apad, const typename T::S* bpad, int max_iter,
                  typename T::S tol, typename T::S* u, typename T::S* v, typename T::S* col,
                  SinkhornResult* result) {
  using S = typename T::S;
  const int l1 = round_up(n1, T::N), l2 = round_up(n2, T::N);
  std::fill(u, u + p1, S(1));  // f = 0
  std::fill(v, v + p2, S(1));  // g = 0 (read only by the max_iter = 0 marginal)
  ScaleRange<T> range;
  bool checked = false;
  for (int it = 0; it < max_iter; ++it) {
    scale_update<T>(n1, l2, n2, km, p2, u, bpad, v, range);  // v_j = b_j / sum_i K_ij u_i
    scale_update<T>(n2, l1, n1, kt, p1, v, apad, u, range);  // u_i = a_i / sum_j K_ij v_j
    if (it % 10 == 0) {
      if (!range.ok()) return false;
      result->marginal_error = scaled_marginal<T>(n1, n2, l2, km, p2, u, v, bpad, col);
      checked = true;
      if (result->marginal_error < tol) {
        result->iterations = it + 1;
        break;
      }
    }
  }
  if (!range.ok()) return false;
  if (!checked) result->marginal_error = scaled_marginal<T>(n1, n2, l2, km, p2, u, v, bpad, col);
  return true;
}

// The log form's plan marginal: col_j = sum_i exp(M~_ij + f_i + g_j), in the reference's order.
template <typename T>
inline double single_marginal(int n1, int n2, int lanes, const typename T::S* m, int ld,
                              const typename T::S* f, const typename T::S* g,
                              const typename T::S* b, typename T::S* col) {
  return marginal_norm<T>(n2, lanes, b, col, [&](int c) {
    typename T::V acc = T::zero();
    for (int i = 0; i < n1; ++i)
      acc = T::add(acc, vexp<T>(T::add(T::add(T::load(m + static_cast<size_t>(i) * ld + c),
                                                T::set1(f[i])),
                                         T::load(g + c))));
    return acc;
  });
}

template <typename T>
SinkhornResult sinkhorn_single(int n1, int n2, const typename T::S* a, const typename T::S* b,
                               const typename T::S* cost, typename T::S reg, int max_iter,
                               typename T::S tol, typename T::S* scratch) {
  using S = typename T::S;
  constexpr double kNaN = std::numeric_limits<double>::quiet_NaN();
  if (n1 <= 0 || n2 <= 0 || !(reg > 0) || max_iter < 0) return {kNaN, 0, kNaN};
  const int p1 = sink_pad(n1), p2 = sink_pad(n2);
  const int l1 = round_up(n1, T::N), l2 = round_up(n2, T::N);
  S* m = scratch;
  S* km = m + static_cast<size_t>(n1) * p2;
  S* mt = km + static_cast<size_t>(n1) * p2;
  S* kt = mt + static_cast<size_t>(n2) * p1;
  S* f = kt + static_cast<size_t>(n2) * p1;
  S* loga = f + p1;
  S* u = loga + p1;
  S* g = u + p1;
  S* logb = g + p2;
  S* col = logb + p2;
  S* vv = col + p2;
  std::fill(m, vv + p2, S(0));
  for (int i = 0; i < n1; ++i)
    for (int j = 0; j < n2; ++j) {
      const S v = -cost[static_cast<size_t>(i) * n2 + j] / reg;  // POT's Mr = -M / reg
      m[static_cast<size_t>(i) * p2 + j] = v;
      mt[static_cast<size_t>(j) * p1 + i] = v;
    }
  S mmin = 0, mmax = 0;
  for (int i = 0; i < n1; ++i)
    for (int j = 0; j < n2; ++j) {
      mmin = std::min(mmin, m[static_cast<size_t>(i) * p2 + j]);
      mmax = std::max(mmax, m[static_cast<size_t>(i) * p2 + j]);
    }
  // The kernel's range bound (header comment; mmin <= 0 <= mmax). A NaN cost is skipped by
  // min/max here; it turns every scaling and the returned cost into NaN (tested).
  const bool gibbs = sizeof(S) == 8 && mmax - mmin <= S(600);
  if (gibbs) {
    for (int i = 0; i < n1; ++i)
      for (int c = 0; c < l2; c += T::N)
        T::store(km + static_cast<size_t>(i) * p2 + c, vexp<T>(T::load(m + static_cast<size_t>(i) * p2 + c)));
    for (int i = 0; i < n1; ++i)
      for (int j = 0; j < n2; ++j) kt[static_cast<size_t>(j) * p1 + i] = km[static_cast<size_t>(i) * p2 + j];
    // Scaling form first: u, v in f, g; a, b (padding 1) in loga, logb.
    SinkhornResult knopp{0.0, max_iter, kNaN};
    std::fill(loga, loga + p1, S(1));
    std::fill(logb, logb + p2, S(1));
    std::copy(a, a + n1, loga);
    std::copy(b, b + n2, logb);
    if (knopp_single<T>(n1, n2, km, p2, kt, p1, loga, logb, max_iter, tol, f, g, col, &knopp)) {
      S total = 0;
      for (int i = 0; i < n1; ++i)
        for (int j = 0; j < n2; ++j)
          total += cost[static_cast<size_t>(i) * n2 + j] *
                   (f[i] * km[static_cast<size_t>(i) * p2 + j] * g[j]);
      knopp.cost = total;
      return knopp;
    }
    std::fill(f, vv + p2, S(0));  // out of range: the log-domain form from the start
  }
  for (int i = 0; i < n1; ++i) loga[i] = std::log(a[i]);
  for (int j = 0; j < n2; ++j) logb[j] = std::log(b[j]);

  SinkhornResult result{0.0, max_iter, kNaN};
  bool checked = false;
  for (int it = 0; it < max_iter; ++it) {
    if (gibbs) {
      kernel_update<T>(n1, l2, km, p2, f, logb, u, g);
      kernel_update<T>(n2, l1, kt, p1, g, loga, vv, f);
    } else {
      lse_update<T>(n1, l2, m, p2, f, logb, g);   // g_j = log b_j - LSE_i(M~_ij + f_i)
      lse_update<T>(n2, l1, mt, p1, g, loga, f);  // f_i = log a_i - LSE_j(M~_ij + g_j)
    }
    if (it % 10 == 0) {
      result.marginal_error = single_marginal<T>(n1, n2, l2, m, p2, f, g, b, col);
      checked = true;
      if (result.marginal_error < tol) {
        result.iterations = it + 1;
        break;
      }
    }
  }
  if (!checked) result.marginal_error = single_marginal<T>(n1, n2, l2, m, p2, f, g, b, col);
  S total = 0;
  for (int i = 0; i < n1; ++i) {
    for (int c = 0; c < l2; c += T::N)
      T::store(col + c, vexp<T>(T::add(T::add(T::load(m + static_cast<size_t>(i) * p2 + c),
                                              T::set1(f[i])),
                                       T::load(g + c))));
    for (int j = 0; j < n2; ++j) total += cost[static_cast<size_t>(i) * n2 + j] * col[j];
  }
  result.cost = total;
  return result;
}

// Per-lane stopping of a batch group: lane l stops at the first check where its marginal error
// is below tol, and its iterate (f, g) is frozen into (ff, gf) there; the other lanes go on.
struct LaneStops {
  int w, lanes, n1, n2;
  const double *f, *g;
  double *ff, *gf;
  bool done[kSinkLanes] = {};
  int iters[kSinkLanes];
  double err[kSinkLanes];
  int remaining;
  LaneStops(int w_, int lanes_, int n1_, int n2_, int max_iter, const double* f_, const double* g_,
            double* ff_, double* gf_)
      : w(w_), lanes(lanes_), n1(n1_), n2(n2_), f(f_), g(g_), ff(ff_), gf(gf_), remaining(lanes_) {
    for (int l = 0; l < kSinkLanes; ++l) iters[l] = max_iter, err[l] = std::numeric_limits<double>::quiet_NaN();
  }
  void freeze(int l) {
    for (int i = 0; i < n1; ++i) ff[i * w + l] = f[i * w + l];
    for (int j = 0; j < n2; ++j) gf[j * w + l] = g[j * w + l];
  }
  // A check at iteration `it`; sq[l] = squared marginal error of lane l.
  void check(int it, const double* sq, double tol) {
    for (int l = 0; l < lanes; ++l) {
      if (done[l]) continue;
      err[l] = std::sqrt(sq[l]);
      if (err[l] < tol) {
        done[l] = true;
        iters[l] = it + 1;
        --remaining;
        freeze(l);
      }
    }
  }
  // max_iter = 0: no check ran; report the violation of the returned (initial) plan.
  void initial_errors(const double* sq) {
    for (int l = 0; l < lanes; ++l) err[l] = std::sqrt(sq[l]);
  }
  // Freezes the lanes still running, then results[p0 + l] = sum_ij C_ij plan(i, j, l).
  template <typename Plan>
  void finish(int p0, const double* cost, SinkhornResult* results, Plan plan) {
    const size_t nn = static_cast<size_t>(n1) * n2;
    for (int l = 0; l < lanes; ++l) {
      if (!done[l]) freeze(l);
      const size_t p = static_cast<size_t>(p0 + l);
      double total = 0.0;
      for (int i = 0; i < n1; ++i)
        for (int j = 0; j < n2; ++j) total += cost[p * nn + static_cast<size_t>(i) * n2 + j] * plan(i, j, l);
      results[p] = {total, iters[l], err[l]};
    }
  }
};

template <typename T>
void sinkhorn_batch(int count, int n1, int n2, const double* a, const double* b,
                    const double* cost, double reg, int max_iter, double tol,
                    SinkhornResult* results, double* scratch) {
  using V = typename T::V;
  constexpr int W = T::N;
  static_assert(W <= kSinkLanes);
  constexpr double kNaN = std::numeric_limits<double>::quiet_NaN();
  if (count <= 0) return;
  if (n1 <= 0 || n2 <= 0 || !(reg > 0.0) || max_iter < 0) {
    for (int p = 0; p < count; ++p) results[p] = {kNaN, 0, kNaN};
    return;
  }
  const size_t nn = static_cast<size_t>(n1) * n2;
  double* m = scratch;
  double* km = m + nn * W;
  double* f = km + nn * W;
  double* loga = f + n1 * W;
  double* ff = loga + n1 * W;
  double* u = ff + n1 * W;
  double* g = u + n1 * W;
  double* logb = g + n2 * W;
  double* bl = logb + n2 * W;
  double* gf = bl + n2 * W;
  double* vv = gf + n2 * W;
  auto mat = [&](int i, int j) { return T::load(m + (static_cast<size_t>(i) * n2 + j) * W); };

  for (int p0 = 0; p0 < count; p0 += W) {
    const int lanes = std::min(W, count - p0);
    // Lanes past the batch end replicate the last problem (valid numbers, results ignored).
    for (int l = 0; l < W; ++l) {
      const size_t p = static_cast<size_t>(p0 + std::min(l, lanes - 1));
      for (size_t e = 0; e < nn; ++e) m[e * W + l] = -cost[p * nn + e] / reg;
      for (int i = 0; i < n1; ++i) loga[i * W + l] = std::log(a[p * n1 + i]);
      for (int j = 0; j < n2; ++j) {
        bl[j * W + l] = b[p * n2 + j];
        logb[j * W + l] = std::log(b[p * n2 + j]);
      }
    }
    double mmin = 0.0, mmax = 0.0;
    for (size_t e = 0; e < nn * W; ++e) mmin = std::min(mmin, m[e]), mmax = std::max(mmax, m[e]);
    // Every lane's kernel meets the range bound (header comment); a NaN cost, skipped by the
    // min/max, makes its lane's scalings and result NaN (tested).
    const bool gibbs = mmax - mmin <= 600.0;
    if (gibbs)
      for (size_t e = 0; e < nn; ++e) T::store(km + e * W, vexp<T>(T::load(m + e * W)));
    auto kmat = [&](int i, int j) { return T::load(km + (static_cast<size_t>(i) * n2 + j) * W); };

    // Scaling form first (header comment), per lane: u in f, v in g, a in u, b in bl; the
    // frozen scalings in ff, gf. False when any lane's range bound fails: the group then reruns
    // in the log form below, from f = g = 0.
    auto knopp_group = [&]() -> bool {
      for (int l = 0; l < W; ++l) {
        const size_t p = static_cast<size_t>(p0 + std::min(l, lanes - 1));
        for (int i = 0; i < n1; ++i) u[i * W + l] = a[p * n1 + i];
      }
      std::fill(f, f + n1 * W, 1.0);
      std::fill(g, g + n2 * W, 1.0);
      ScaleRange<T> range;  // every lane is a real problem (padding lanes copy the last one)
      LaneStops st(W, lanes, n1, n2, max_iter, f, g, ff, gf);
      auto marginal_sq = [&](double* out) {  // col_j = v_j sum_i K_ij u_i
        V sq = T::zero();
        for (int j = 0; j < n2; ++j) {
          V acc = T::zero();
          for (int i = 0; i < n1; ++i) acc = T::fma(kmat(i, j), T::load(f + i * W), acc);
          const V d = T::sub(T::mul(acc, T::load(g + j * W)), T::load(bl + j * W));
          sq = T::fma(d, d, sq);
        }
        T::store(out, sq);
      };
      for (int it = 0; it < max_iter && st.remaining > 0; ++it) {
        for (int j = 0; j < n2; ++j) {
          V acc = T::zero();
          for (int i = 0; i < n1; ++i) acc = T::fma(kmat(i, j), T::load(f + i * W), acc);
          const V q = T::div(T::load(bl + j * W), acc);
          T::store(g + j * W, q);
          range.track(acc, q);
        }
        for (int i = 0; i < n1; ++i) {
          V acc = T::zero();
          for (int j = 0; j < n2; ++j) acc = T::fma(kmat(i, j), T::load(g + j * W), acc);
          const V q = T::div(T::load(u + i * W), acc);
          T::store(f + i * W, q);
          range.track(acc, q);
        }
        if (it % 10 == 0) {
          if (!range.ok()) return false;
          double sq[kSinkLanes];
          marginal_sq(sq);
          st.check(it, sq, tol);
        }
      }
      if (!range.ok()) return false;
      if (max_iter == 0) {
        double sq[kSinkLanes];
        marginal_sq(sq);
        st.initial_errors(sq);
      }
      st.finish(p0, cost, results, [&](int i, int j, int l) {
        return ff[i * W + l] * km[(static_cast<size_t>(i) * n2 + j) * W + l] * gf[j * W + l];
      });
      return true;
    };
    if (gibbs && knopp_group()) continue;
    std::fill(f, f + n1 * W, 0.0);
    std::fill(g, g + n2 * W, 0.0);
    // Per-lane shift (max over the potentials, non-finite -> 0) and w_k = exp(h_k - shift).
    auto shifted_exp = [&](int count, const double* h, double* w) {
      V sh = T::set1(-INFINITY);
      for (int q = 0; q < count; ++q) sh = T::max(sh, T::load(h + q * W));
      sh = finite_or_zero<T>(sh);
      for (int q = 0; q < count; ++q) T::store(w + q * W, vexp<T>(T::sub(T::load(h + q * W), sh)));
      return sh;
    };
    LaneStops st(W, lanes, n1, n2, max_iter, f, g, ff, gf);

    auto marginal_sq = [&](double* out) {
      V sq = T::zero();
      for (int j = 0; j < n2; ++j) {
        V acc = T::zero();
        for (int i = 0; i < n1; ++i)
          acc = T::add(acc, vexp<T>(T::add(T::add(mat(i, j), T::load(f + i * W)),
                                           T::load(g + j * W))));
        const V d = T::sub(acc, T::load(bl + j * W));
        sq = T::add(sq, T::mul(d, d));
      }
      T::store(out, sq);
    };

    for (int it = 0; it < max_iter && st.remaining > 0; ++it) {
      if (gibbs) {
        const V sf = shifted_exp(n1, f, u);
        for (int j = 0; j < n2; ++j) {
          V acc = T::zero();
          for (int i = 0; i < n1; ++i) acc = T::fma(kmat(i, j), T::load(u + i * W), acc);
          T::store(g + j * W, T::sub(T::load(logb + j * W), T::add(vlog<T>(acc), sf)));
        }
        const V sg = shifted_exp(n2, g, vv);
        for (int i = 0; i < n1; ++i) {
          V acc = T::zero();
          for (int j = 0; j < n2; ++j) acc = T::fma(kmat(i, j), T::load(vv + j * W), acc);
          T::store(f + i * W, T::sub(T::load(loga + i * W), T::add(vlog<T>(acc), sg)));
        }
      } else {
      for (int j = 0; j < n2; ++j) {
        V zmax = T::set1(-INFINITY);
        for (int i = 0; i < n1; ++i) zmax = T::max(zmax, T::add(mat(i, j), T::load(f + i * W)));
        zmax = finite_or_zero<T>(zmax);
        V sum = T::zero();
        for (int i = 0; i < n1; ++i)
          sum = T::add(sum, vexp<T>(T::sub(T::add(mat(i, j), T::load(f + i * W)), zmax)));
        T::store(g + j * W, T::sub(T::load(logb + j * W), T::add(vlog<T>(sum), zmax)));
      }
      for (int i = 0; i < n1; ++i) {
        V zmax = T::set1(-INFINITY);
        for (int j = 0; j < n2; ++j) zmax = T::max(zmax, T::add(mat(i, j), T::load(g + j * W)));
        zmax = finite_or_zero<T>(zmax);
        V sum = T::zero();
        for (int j = 0; j < n2; ++j)
          sum = T::add(sum, vexp<T>(T::sub(T::add(mat(i, j), T::load(g + j * W)), zmax)));
        T::store(f + i * W, T::sub(T::load(loga + i * W), T::add(vlog<T>(sum), zmax)));
      }
      }  // per-element form
      if (it % 10 == 0) {
        double sq[kSinkLanes];
        marginal_sq(sq);
        st.check(it, sq, tol);
      }
    }
    if (max_iter == 0) {
      double sq[kSinkLanes];
      marginal_sq(sq);
      st.initial_errors(sq);
    }
    st.finish(p0, cost, results, [&](int i, int j, int l) {
      return vexp<F64x1>((m[(static_cast<size_t>(i) * n2 + j) * W + l] + ff[i * W + l]) + gf[j * W + l]);
    });
  }
}

}  // namespace
}  // namespace osmi::kernels
