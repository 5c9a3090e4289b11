// LayerNorm / GroupNorm templates over the vexp_simd.h traits (private).
#pragma once
#include <cmath>

#include "vexp_simd.h"

namespace osmi::kernels {
namespace {

// Sum of p[0..n) in 4 x N lanes (4 independent chains hide the add latency), scalar tail.
template <typename T>
inline float lane_sum(int n, const float* p) {
  using V = typename T::V;
  V a0 = T::zero(), a1 = T::zero(), a2 = T::zero(), a3 = T::zero();
  int j = 0;
  for (; j + 4 * T::N <= n; j += 4 * T::N) {
    a0 = T::add(a0, T::load(p + j));
    a1 = T::add(a1, T::load(p + j + T::N));
    a2 = T::add(a2, T::load(p + j + 2 * T::N));
    a3 = T::add(a3, T::load(p + j + 3 * T::N));
  }
  for (; j + T::N <= n; j += T::N) a0 = T::add(a0, T::load(p + j));
  float s = T::hsum(T::add(T::add(a0, a1), T::add(a2, a3)));
  for (; j < n; ++j) s += p[j];
  return s;
}

// Sum of (p[j] - mean)^2.
template <typename T>
inline float lane_sq_dev(int n, const float* p, float mean) {
  using V = typename T::V;
  const V mv = T::set1(mean);
  V a0 = T::zero(), a1 = T::zero();
  int j = 0;
  for (; j + 2 * T::N <= n; j += 2 * T::N) {
    const V d0 = T::sub(T::load(p + j), mv), d1 = T::sub(T::load(p + j + T::N), mv);
    a0 = T::fma(d0, d0, a0);
    a1 = T::fma(d1, d1, a1);
  }
  for (; j + T::N <= n; j += T::N) {
    const V d = T::sub(T::load(p + j), mv);
    a0 = T::fma(d, d, a0);
  }
  float s = T::hsum(T::add(a0, a1));
  for (; j < n; ++j) s += (p[j] - mean) * (p[j] - mean);
  return s;
}

// y = (p - mean) * inv * gamma + beta over n elements (p may be y).
template <typename T>
inline void normalize(int n, const float* p, float mean, float inv, const float* gamma,
                      const float* beta, float* y) {
  const auto mv = T::set1(mean), iv = T::set1(inv);
  int j = 0;
  for (; j + T::N <= n; j += T::N) {
    auto v = T::mul(T::sub(T::load(p + j), mv), iv);
    if (gamma) v = T::mul(v, T::load(gamma + j));
    if (beta) v = T::add(v, T::load(beta + j));
    T::store(y + j, v);
  }
  for (; j < n; ++j) {
    float v = (p[j] - mean) * inv;
    if (gamma) v *= gamma[j];
    if (beta) v += beta[j];
    y[j] = v;
  }
}

template <typename T>
void layernorm_rows(int r0, int r1, int n, const float* x, const float* residual,
                    const float* gamma, const float* beta, float eps, float* y) {
  for (int i = r0; i < r1; ++i) {
    const size_t off = static_cast<size_t>(i) * n;
    const float* src = x + off;
    float* dst = y + off;
    if (residual) {  // s = x + residual, rounded to float and kept in y (each element read first)
      const float* r = residual + off;
      int j = 0;
      for (; j + T::N <= n; j += T::N) T::store(dst + j, T::add(T::load(src + j), T::load(r + j)));
      for (; j < n; ++j) dst[j] = src[j] + r[j];
      src = dst;
    }
    const float mean = lane_sum<T>(n, src) / static_cast<float>(n);
    const float var = lane_sq_dev<T>(n, src, mean) / static_cast<float>(n);
    normalize<T>(n, src, mean, 1.0f / std::sqrt(var + eps), gamma, beta, dst);
  }
}

// Tokens [l][c]: channel column sums (vector across channels), then per-group statistics in
// double from the cg channel sums. scratch: chan_mean [c] | chan_scale [c] | col [c].
template <typename T>
void groupnorm_tokens_t(int l, int c, int groups, const float* x, const float* gamma,
                        const float* beta, float eps, float* y, float* scratch) {
  const int cg = c / groups;
  float* cm = scratch;
  float* cs = cm + c;
  float* col = cs + c;
  auto column_pass = [&](bool centred) {
    for (int ch = 0; ch < c; ++ch) col[ch] = 0.0f;
    for (int i = 0; i < l; ++i) {
      const float* row = x + static_cast<size_t>(i) * c;
      int ch = 0;
      for (; ch + T::N <= c; ch += T::N) {
        auto v = T::load(row + ch);
        if (centred) {
          v = T::sub(v, T::load(cm + ch));
          v = T::mul(v, v);
        }
        T::store(col + ch, T::add(T::load(col + ch), v));
      }
      for (; ch < c; ++ch) {
        const float v = centred ? (row[ch] - cm[ch]) * (row[ch] - cm[ch]) : row[ch];
        col[ch] += v;
      }
    }
  };
  const double count = static_cast<double>(cg) * l;
  column_pass(false);
  for (int g = 0; g < groups; ++g) {
    double s = 0.0;
    for (int ch = g * cg; ch < (g + 1) * cg; ++ch) s += col[ch];
    for (int ch = g * cg; ch < (g + 1) * cg; ++ch) cm[ch] = static_cast<float>(s / count);
  }
  column_pass(true);
  for (int g = 0; g < groups; ++g) {
    double s = 0.0;
    for (int ch = g * cg; ch < (g + 1) * cg; ++ch) s += col[ch];
    const float inv = static_cast<float>(1.0 / std::sqrt(s / count + static_cast<double>(eps)));
    for (int ch = g * cg; ch < (g + 1) * cg; ++ch) cs[ch] = gamma ? gamma[ch] * inv : inv;
  }
  for (int i = 0; i < l; ++i) {
    const float* row = x + static_cast<size_t>(i) * c;
    float* out = y + static_cast<size_t>(i) * c;
    int ch = 0;
    for (; ch + T::N <= c; ch += T::N) {
      auto v = T::mul(T::sub(T::load(row + ch), T::load(cm + ch)), T::load(cs + ch));
      if (beta) v = T::add(v, T::load(beta + ch));
      T::store(out + ch, v);
    }
    for (; ch < c; ++ch) out[ch] = (row[ch] - cm[ch]) * cs[ch] + (beta ? beta[ch] : 0.0f);
  }
}

// NCHW [c][hw]: each group is a contiguous block; per-channel affine on the normalised block.
template <typename T>
void groupnorm_nchw_t(int c, int hw, int groups, const float* x, const float* gamma,
                      const float* beta, float eps, float* y) {
  const int cg = c / groups;
  const int block = cg * hw;
  for (int g = 0; g < groups; ++g) {
    const float* src = x + static_cast<size_t>(g) * block;
    const float mean = lane_sum<T>(block, src) / static_cast<float>(block);
    const float var = lane_sq_dev<T>(block, src, mean) / static_cast<float>(block);
    const float inv = 1.0f / std::sqrt(var + eps);
    for (int ch = g * cg; ch < (g + 1) * cg; ++ch) {
      const size_t off = static_cast<size_t>(ch) * hw;
      const float scale = gamma ? gamma[ch] * inv : inv;
      const float shift = beta ? beta[ch] : 0.0f;
      const auto mv = T::set1(mean), sv = T::set1(scale), bv = T::set1(shift);
      int p = 0;
      for (; p + T::N <= hw; p += T::N)
        T::store(y + off + p, T::fma(T::sub(T::load(x + off + p), mv), sv, bv));
      for (; p < hw; ++p) y[off + p] = (x[off + p] - mean) * scale + shift;
    }
  }
}

}  // namespace
}  // namespace osmi::kernels
