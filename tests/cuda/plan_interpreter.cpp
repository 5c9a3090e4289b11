#include "plan_interpreter.h"

#include <algorithm>
#include <cmath>
#include <cstring>
#include <limits>
#include <vector>

#include "cuda/packed_index.h"

namespace osmi::test {
namespace {

using namespace osmi::cuda;

float act(float v, Act a, float slope) {
  switch (a) {
    case Act::ReLU: return v > 0 ? v : 0;
    case Act::LeakyReLU: return v > 0 ? v : v * slope;
    case Act::Sigmoid: return 1.0f / (1.0f + std::exp(-v));
    case Act::None: break;
  }
  return v;
}

float b_at(const GemmStep& g, int kk, int n) {
  if (g.b_src == BSource::kTokens) {
    const size_t i = static_cast<size_t>(n) * g.k + kk;
    return g.x_add ? g.x[i] + g.x_add[i] : g.x[i];
  }
  const int ci = kk / (g.k_size * g.k_size), rem = kk % (g.k_size * g.k_size);
  const int ky = rem / g.k_size, kx = rem % g.k_size;
  const int oy = n / g.out_w, ox = n % g.out_w, pad = g.k_size / 2;
  const int iy = oy * g.stride - pad + ky, ix = ox * g.stride - pad + kx;
  if (iy < 0 || iy >= g.h || ix < 0 || ix >= g.w) return 0.0f;
  return g.x[(static_cast<size_t>(ci) * g.h + iy) * g.w + ix];
}

void run(const GemmStep& g) {
  for (int m = 0; m < g.m; ++m)
    for (int n = 0; n < g.n; ++n) {
      double acc = 0;
      for (int kk = 0; kk < g.k; ++kk)
        acc += static_cast<double>(g.a[packed_index(g.a_packing, static_cast<size_t>(g.a_row0 + m), kk, g.k)]) *
               b_at(g, kk, n);
      float v = static_cast<float>(acc) + (g.bias ? g.bias[m] : 0.0f);
      v = act(v, g.act, g.slope);
      const size_t idx = static_cast<size_t>(m) * g.ys_m + static_cast<size_t>(n) * g.ys_n;
      if (g.residual) v += g.residual[idx];
      g.y[idx] = v;
    }
}
void run(const Copy2DStep& c) {
  for (size_t r = 0; r < c.height; ++r)
    std::memcpy(reinterpret_cast<char*>(c.dst) + r * c.dpitch,
                reinterpret_cast<const char*>(c.src) + r * c.spitch, c.width);
}
void run(const AvgPoolStep& s) {
  const int oh = s.h / 2, ow = s.w / 2;
  for (int ch = 0; ch < s.c; ++ch)
    for (int oy = 0; oy < oh; ++oy)
      for (int ox = 0; ox < ow; ++ox) {
        const float* r0 = s.x + (static_cast<size_t>(ch) * s.h + 2 * oy) * s.w + 2 * ox;
        const double sum = static_cast<double>(r0[0]) + r0[1] + r0[s.w] + r0[s.w + 1];
        s.y[(static_cast<size_t>(ch) * oh + oy) * ow + ox] = static_cast<float>(sum * 0.25);
      }
}
void run(const ToTokensStep& s) {
  for (int p = 0; p < s.hw; ++p)
    for (int ch = 0; ch < s.c; ++ch) s.y[static_cast<size_t>(p) * s.c + ch] = s.x[static_cast<size_t>(ch) * s.hw + p];
}
void run(const LayerNormStep& s) {
  for (int r = 0; r < s.m; ++r) {
    const size_t b = static_cast<size_t>(r) * s.n;
    std::vector<double> v(static_cast<size_t>(s.n));
    double mean = 0, var = 0;
    for (int i = 0; i < s.n; ++i) mean += v[i] = s.x[b + i] + (s.res ? s.res[b + i] : 0.0f);
    mean /= s.n;
    for (int i = 0; i < s.n; ++i) var += (v[i] - mean) * (v[i] - mean);
    const double inv = 1.0 / std::sqrt(var / s.n + s.eps);
    for (int i = 0; i < s.n; ++i) s.y[b + i] = static_cast<float>((v[i] - mean) * inv * s.gamma[i] + s.beta[i]);
  }
}
void run(const GroupNormStep& s) {
  const int cg = s.c / s.groups;
  for (int g = 0; g < s.groups; ++g) {
    double sum = 0, sq = 0;
    const double count = static_cast<double>(cg) * s.positions;
    auto at = [&](int ch, int p) { return static_cast<size_t>(p) * s.pos_stride + static_cast<size_t>(ch) * s.ch_stride; };
    for (int ch = g * cg; ch < (g + 1) * cg; ++ch)
      for (int p = 0; p < s.positions; ++p) sum += s.x[at(ch, p)];
    const double mean = sum / count;
    for (int ch = g * cg; ch < (g + 1) * cg; ++ch)
      for (int p = 0; p < s.positions; ++p) sq += (s.x[at(ch, p)] - mean) * (s.x[at(ch, p)] - mean);
    const double inv = 1.0 / std::sqrt(sq / count + s.eps);
    for (int ch = g * cg; ch < (g + 1) * cg; ++ch)
      for (int p = 0; p < s.positions; ++p)
        s.y[at(ch, p)] = static_cast<float>((s.x[at(ch, p)] - mean) * inv * s.gamma[ch] + s.beta[ch]);
  }
}
void run(const AttentionStep& s) {
  const int dh = s.e / s.heads;
  std::vector<double> p(static_cast<size_t>(s.lk));
  for (int h = 0; h < s.heads; ++h)
    for (int i = 0; i < s.lq; ++i) {
      double mx = -std::numeric_limits<double>::infinity(), sum = 0;
      for (int j = 0; j < s.lk; ++j) {
        double d = 0;
        for (int c = 0; c < dh; ++c)
          d += static_cast<double>(s.q[static_cast<size_t>(i) * s.e + h * dh + c]) * s.k[static_cast<size_t>(j) * s.e + h * dh + c];
        p[j] = d / std::sqrt(static_cast<double>(dh));
        mx = std::max(mx, p[j]);
      }
      for (int j = 0; j < s.lk; ++j) sum += p[j] = std::exp(p[j] - mx);
      for (int c = 0; c < dh; ++c) {
        double o = 0;
        for (int j = 0; j < s.lk; ++j) o += p[j] * s.v[static_cast<size_t>(j) * s.e + h * dh + c];
        s.out[static_cast<size_t>(i) * s.e + h * dh + c] = static_cast<float>(o / sum);
      }
    }
}
void run(const PosEncStep& s) {
  for (int r = 0; r < s.h; ++r)
    for (int c = 0; c < s.w; ++c)
      for (int col = 0; col < 2 * s.feats; ++col) {
        const bool yh = col < s.feats;
        const int k = yh ? col : col - s.feats, idx = yh ? r : c, n = yh ? s.h : s.w;
        const float embed = (static_cast<float>(idx + 1) / (static_cast<float>(n) + s.eps)) * s.scale;
        const float dim_t = std::pow(s.temperature, static_cast<float>(2 * (k / 2)) / static_cast<float>(s.feats));
        const float arg = embed / dim_t;
        s.p[(static_cast<size_t>(r) * s.w + c) * 2 * s.feats + col] =
            static_cast<float>(k % 2 == 0 ? std::sin(static_cast<double>(arg)) : std::cos(static_cast<double>(arg)));
      }
}
void run(const SigmoidStep& s) {
  for (size_t i = 0; i < s.n; ++i) s.y[i] = 1.0f / (1.0f + std::exp(-s.x[i]));
}
void run(const MaxStep& s) {
  const int n = s.axis == 0 ? s.cols : s.rows, len = s.axis == 0 ? s.rows : s.cols;
  for (int o = 0; o < n; ++o) {
    auto at = [&](int i) { return s.axis == 0 ? s.x[static_cast<size_t>(i) * s.cols + o] : s.x[static_cast<size_t>(o) * s.cols + i]; };
    float m = at(0);
    for (int i = 1; i < len; ++i)
      if (at(i) > m || std::isnan(at(i))) m = at(i);
    s.y[o] = m;
  }
}
void run(const FillStep& s) { std::fill(s.y, s.y + s.n, s.value); }
// Uses only the step's scratch, laid out as cuda_plan.h says: cost | f | g | col.
void run(const SinkhornStep& s) {
  const int n1 = s.n1, n2 = s.n2;
  double* cost = s.scratch;
  double* f = cost + static_cast<size_t>(n1) * n2;
  double* g = f + n1;
  double* col = g + n2;
  for (int i = 0; i < n1; ++i)
    for (int j = 0; j < n2; ++j) {
      const double du = static_cast<double>(s.src[2 * i]) - s.dst[2 * j];
      const double dv = static_cast<double>(s.src[2 * i + 1]) - s.dst[2 * j + 1];
      cost[static_cast<size_t>(i) * n2 + j] = std::sqrt(du * du + dv * dv);
    }
  std::fill(f, f + n1, 0.0);
  std::fill(g, g + n2, 0.0);
  auto mr = [&](int i, int j) { return -cost[static_cast<size_t>(i) * n2 + j] / s.reg; };
  auto lse = [](int count, auto z) {
    double zmax = -INFINITY;
    for (int k = 0; k < count; ++k) zmax = std::max(zmax, z(k));
    if (!std::isfinite(zmax)) zmax = 0;
    double sum = 0;
    for (int k = 0; k < count; ++k) sum += std::exp(z(k) - zmax);
    return std::log(sum) + zmax;
  };
  for (int it = 0; it < s.max_iter; ++it) {
    for (int j = 0; j < n2; ++j) g[j] = std::log(1.0 / n2) - lse(n1, [&](int i) { return mr(i, j) + f[i]; });
    for (int i = 0; i < n1; ++i) f[i] = std::log(1.0 / n1) - lse(n2, [&](int j) { return mr(i, j) + g[j]; });
    if (it % 10 == 0) {
      double sq = 0;
      for (int j = 0; j < n2; ++j) {
        col[j] = 0;
        for (int i = 0; i < n1; ++i) col[j] += std::exp(mr(i, j) + f[i] + g[j]);
        sq += (col[j] - 1.0 / n2) * (col[j] - 1.0 / n2);
      }
      if (std::sqrt(sq) < s.tol) break;
    }
  }
  double total = 0;
  for (int i = 0; i < n1; ++i)
    for (int j = 0; j < n2; ++j) total += cost[static_cast<size_t>(i) * n2 + j] * std::exp(mr(i, j) + f[i] + g[j]);
  s.cost[0] = static_cast<float>(total);
}

}  // namespace

void run_plan_on_host(const Plan& plan) {
  for (const Step& s : plan.steps) std::visit([](const auto& a) { run(a); }, s.args);
}

}  // namespace osmi::test
