// SIMD LayerNorm (+ fused residual) and GroupNorm (tokens, NCHW) against the double-accumulating
// references on every ISA this CPU runs, at the model's shapes.
// Tolerance, from the reduction length K (elements per statistic) of float32 accumulation:
// |dy| <= (K + 16) * FLT_EPSILON * (|gamma| * (|x_hat| + 1) + |beta|), the worst case of a
// sequential float sum of K terms (the lanes only make it smaller); x_hat is the normalised
// value, so the bound scales with the output, not with the input's offset.
#include <gtest/gtest.h>

#include "isa_param.h"

#include <cfloat>
#include <cmath>
#include <random>
#include <vector>

#include "osmi/kernels/dispatch.h"
#include "osmi/kernels/norm.h"
#include "osmi/kernels/reference.h"
#include "osmi/kernels/thread_pool.h"

namespace k = osmi::kernels;

namespace {

std::vector<float> randv(size_t n, uint32_t seed, float lo, float hi) {
  std::mt19937 rng(seed);
  std::uniform_real_distribution<float> d(lo, hi);
  std::vector<float> v(n);
  for (auto& x : v) x = d(rng);
  return v;
}


// got vs ref with the header's bound; gamma/beta index by channel ch(i).
template <typename Ch>
void expect_close(const std::vector<float>& got, const std::vector<float>& ref, double k_len,
                  const float* gamma, const float* beta, Ch ch) {
  double worst = 0;
  for (size_t i = 0; i < ref.size(); ++i) {
    const double g = gamma ? std::fabs(gamma[ch(i)]) : 1.0, b = beta ? std::fabs(beta[ch(i)]) : 0.0;
    const double xhat = g > 0 ? std::fabs(ref[i] - (beta ? beta[ch(i)] : 0.0)) / g : 0.0;
    const double tol = (k_len + 16) * FLT_EPSILON * (g * (xhat + 1) + b);
    ASSERT_NEAR(got[i], ref[i], tol) << "at " << i;
    worst = std::max(worst, std::fabs(got[i] - ref[i]) / tol);
  }
  std::printf("  worst error / tolerance: %.3f\n", worst);
}

class NormSimd : public osmi::test::IsaParamTest {};

}  // namespace

TEST_P(NormSimd, LayerNormWithResidualMatchesReference) {
  k::ThreadPool pool(k::ThreadPoolOptions{2});
  // SBAE (2048), OTVP (256) widths and an odd width for the tails; inputs offset by 3 so the
  // mean subtraction matters.
  for (int n : {2048, 256, 37}) {
    const int m = 19;
    const auto x = randv(static_cast<size_t>(m) * n, n, 2.0f, 4.0f);
    const auto r = randv(static_cast<size_t>(m) * n, n + 1, -1.0f, 1.0f);
    const auto g = randv(n, n + 2, 0.5f, 1.5f), b = randv(n, n + 3, -0.5f, 0.5f);
    for (bool with_res : {true, false})
      for (k::ThreadPool* p : {static_cast<k::ThreadPool*>(nullptr), &pool}) {
        std::vector<float> want(x.size()), got(x.size());
        const float* res = with_res ? r.data() : nullptr;
        k::layernorm_ref(m, n, x.data(), res, g.data(), b.data(), 1e-5f, want.data());
        k::layernorm(m, n, x.data(), res, g.data(), b.data(), 1e-5f, got.data(), p);
        expect_close(got, want, n, g.data(), b.data(), [n](size_t i) { return i % n; });
        // In place (y == x), as the transformer layers call it.
        std::vector<float> inplace = x;
        k::layernorm(m, n, inplace.data(), res, g.data(), b.data(), 1e-5f, inplace.data(), p);
        EXPECT_EQ(inplace, got);
      }
  }
  // Null gamma/beta.
  const auto x = randv(3 * 64, 7, -1, 1);
  std::vector<float> want(x.size()), got(x.size());
  k::layernorm_ref(3, 64, x.data(), nullptr, nullptr, nullptr, 1e-5f, want.data());
  k::layernorm(3, 64, x.data(), nullptr, nullptr, nullptr, 1e-5f, got.data(), nullptr);
  expect_close(got, want, 64, nullptr, nullptr, [](size_t) { return 0; });
}

TEST_P(NormSimd, GroupNormTokensAndNchwMatchReference) {
  // OTVP input_proj: GroupNorm(32, 256) over 300 positions; plus an odd shape (c = 36, 4 groups).
  const int shapes[][3] = {{300, 256, 32}, {7, 36, 4}, {300, 256, 1}};
  for (const auto& s : shapes) {
    const int l = s[0], c = s[1], groups = s[2];
    const auto x = randv(static_cast<size_t>(l) * c, l + c, 1.0f, 3.0f);
    const auto g = randv(c, c, 0.5f, 1.5f), b = randv(c, c + 1, -0.5f, 0.5f);
    std::vector<float> want(x.size()), got(x.size());
    std::vector<float> scratch(k::groupnorm_tokens_scratch_floats(c));
    const double klen = static_cast<double>(l) * c / groups;
    k::groupnorm_tokens_ref(l, c, groups, x.data(), g.data(), b.data(), 1e-5f, want.data());
    k::groupnorm_tokens(l, c, groups, x.data(), g.data(), b.data(), 1e-5f, got.data(),
                        scratch.data());
    expect_close(got, want, klen, g.data(), b.data(), [c](size_t i) { return i % c; });
    // NCHW: the same data read as [c][hw] with hw = l.
    k::groupnorm_nchw_ref(c, l, groups, x.data(), g.data(), b.data(), 1e-5f, want.data());
    k::groupnorm_nchw(c, l, groups, x.data(), g.data(), b.data(), 1e-5f, got.data());
    expect_close(got, want, klen, g.data(), b.data(), [l](size_t i) { return i / l; });
  }
}

INSTANTIATE_TEST_SUITE_P(Isa, NormSimd, ::testing::ValuesIn(osmi::test::supported_isas()),
                         osmi::test::isa_param_name);
