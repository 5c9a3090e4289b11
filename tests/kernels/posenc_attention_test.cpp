// Sine positional encoding against a direct double evaluation of spec §4.7(b); MHA on
// hand-computed cases (head split, sqrt(d_h) scaling, L_k = 1 reduction, position terms);
// transformer layers' null-position equivalence.
#include <gtest/gtest.h>

#include <cmath>
#include <random>
#include <vector>

#include "osmi/kernels/reference.h"

namespace k = osmi::kernels;

namespace {

std::vector<float> random_vec(size_t n, uint32_t seed, float scale = 1.0f) {
  std::mt19937 rng(seed);
  std::uniform_real_distribution<float> d(-scale, scale);
  std::vector<float> v(n);
  for (auto& x : v) x = d(rng);
  return v;
}

constexpr double kTwoPi = 6.283185307179586;

}  // namespace

TEST(SinePosEnc2dRef, MatchesTheSpecFormulaEvaluatedInDouble) {
  const int h = 15, w = 20, nf = 128;
  std::vector<float> p(static_cast<size_t>(h) * w * 2 * nf);
  k::sine_posenc2d_ref(h, w, nf, 10000.0f, static_cast<float>(kTwoPi), 1e-6f, p.data());
  double max_err = 0;
  for (int r = 0; r < h; ++r)
    for (int c = 0; c < w; ++c)
      for (int kk = 0; kk < nf; ++kk) {
        const double t = std::pow(10000.0, 2.0 * (kk / 2) / nf);
        const double yt = (r + 1) / (h + 1e-6) * kTwoPi, xt = (c + 1) / (w + 1e-6) * kTwoPi;
        const double ey = kk % 2 == 0 ? std::sin(yt / t) : std::cos(yt / t);
        const double ex = kk % 2 == 0 ? std::sin(xt / t) : std::cos(xt / t);
        const size_t n = static_cast<size_t>(r) * w + c;
        max_err = std::max(max_err, std::abs(p[n * 2 * nf + kk] - ey));
        max_err = std::max(max_err, std::abs(p[n * 2 * nf + nf + kk] - ex));
      }
  // float32 rounding of arguments up to 2*pi, amplified by |d sin| <= 1: a few 1e-7.
  EXPECT_LT(max_err, 2e-6);
  // Spot values: token 0, k = 0 is sin(y~) with y~ = 2*pi/(15 + 1e-6); the x half starts at 128.
  EXPECT_NEAR(p[0], std::sin(kTwoPi / 15), 1e-6);
  EXPECT_NEAR(p[1], std::cos(kTwoPi / 15), 1e-6);
  EXPECT_NEAR(p[nf], std::sin(kTwoPi / 20), 1e-6);
  // Last row, last column: y~ = x~ = 2*pi (minus eps), sin ~ 0 and cos ~ 1.
  const size_t last = (static_cast<size_t>(h) * w - 1) * 2 * nf;
  EXPECT_NEAR(p[last], 0.0, 1e-5);
  EXPECT_NEAR(p[last + 1], 1.0, 1e-6);
}

TEST(MhaRef, TwoHeadsSplitColumnsAndScaleByHeadDim) {
  // e = 2, identity projections, zero biases. heads = 1: d_h = 2, one softmax over both columns.
  const std::vector<float> eye = {1, 0, 0, 1}, eye3 = {1, 0, 0, 1, 1, 0, 0, 1, 1, 0, 0, 1};
  const std::vector<float> zeros(6, 0.0f);
  const k::MhaWeights wts{eye3.data(), zeros.data(), eye.data(), zeros.data()};
  const std::vector<float> q = {1, 0}, kv = {1, 0, /*key1*/ 0, 1};
  std::vector<float> out(2), scratch(64);
  const k::MhaShape one{1, 2, 2, 1};
  ASSERT_LE(k::mha_scratch_floats(one), scratch.size());
  k::mha_ref(one, wts, q.data(), nullptr, kv.data(), nullptr, out.data(), scratch.data());
  const double p0 = 1.0 / (1.0 + std::exp(-1.0 / std::sqrt(2.0)));  // scores [1, 0] / sqrt(2)
  EXPECT_NEAR(out[0], p0, 1e-6);
  EXPECT_NEAR(out[1], 1 - p0, 1e-6);
  // heads = 2: d_h = 1. Head 0 sees scores [1, 0] (unscaled); head 1 sees [0, 0] (uniform).
  const k::MhaShape two{1, 2, 2, 2};
  k::mha_ref(two, wts, q.data(), nullptr, kv.data(), nullptr, out.data(), scratch.data());
  EXPECT_NEAR(out[0], 1.0 / (1.0 + std::exp(-1.0)), 1e-6);
  EXPECT_NEAR(out[1], 0.5, 1e-6);
}

TEST(MhaRef, SingleKeyReducesToOutProjOfValueBroadcastWhateverQAndKPositions) {
  const int e = 8, heads = 2, lq = 5;
  const auto in_w = random_vec(3 * e * e, 1), in_b = random_vec(3 * e, 2);
  const auto out_w = random_vec(e * e, 3), out_b = random_vec(e, 4);
  const auto q = random_vec(lq * e, 5, 3.0f), qpos = random_vec(lq * e, 6, 3.0f);
  const auto mem = random_vec(e, 7), mpos = random_vec(e, 8, 5.0f);
  const k::MhaShape s{lq, 1, e, heads};
  std::vector<float> scratch(k::mha_scratch_floats(s)), out(lq * e);
  k::mha_ref(s, {in_w.data(), in_b.data(), out_w.data(), out_b.data()}, q.data(), qpos.data(),
             mem.data(), mpos.data(), out.data(), scratch.data());
  // expected = W_o (W_v m + b_v) + b_o; v never gets the position term.
  std::vector<double> v(e);
  for (int i = 0; i < e; ++i) {
    v[i] = in_b[2 * e + i];
    for (int j = 0; j < e; ++j) v[i] += double(in_w[(2 * e + i) * e + j]) * mem[j];
    v[i] = static_cast<float>(v[i]);
  }
  for (int i = 0; i < e; ++i) {
    double o = out_b[i];
    for (int j = 0; j < e; ++j) o += double(out_w[i * e + j]) * v[j];
    for (int r = 0; r < lq; ++r) EXPECT_NEAR(out[r * e + i], o, 1e-5) << r << "," << i;
  }
}

TEST(MhaRef, QueryPositionActsAsAnAddedQueryAndOutputMayAliasTheQuery) {
  const int e = 8, heads = 4, lq = 3, lk = 6;
  const auto in_w = random_vec(3 * e * e, 11), in_b = random_vec(3 * e, 12);
  const auto out_w = random_vec(e * e, 13), out_b = random_vec(e, 14);
  const k::MhaWeights wts{in_w.data(), in_b.data(), out_w.data(), out_b.data()};
  const auto q = random_vec(lq * e, 15, 2.0f), qpos = random_vec(lq * e, 16, 2.0f);
  const auto kv = random_vec(lk * e, 17, 2.0f), kpos = random_vec(lk * e, 18, 2.0f);
  const k::MhaShape s{lq, lk, e, heads};
  std::vector<float> scratch(k::mha_scratch_floats(s)), with_pos(lq * e), summed(lq * e);
  k::mha_ref(s, wts, q.data(), qpos.data(), kv.data(), nullptr, with_pos.data(), scratch.data());
  std::vector<float> q_plus(lq * e);
  for (int i = 0; i < lq * e; ++i) q_plus[i] = q[i] + qpos[i];
  k::mha_ref(s, wts, q_plus.data(), nullptr, kv.data(), nullptr, q_plus.data(), scratch.data());
  EXPECT_EQ(with_pos, q_plus);
  // A key position must change the result when L_k > 1 (it moves the attention weights).
  std::vector<float> with_kpos(lq * e);
  k::mha_ref(s, wts, q.data(), qpos.data(), kv.data(), kpos.data(), with_kpos.data(),
             scratch.data());
  double diff = 0;
  for (int i = 0; i < lq * e; ++i) diff = std::max(diff, double(std::abs(with_kpos[i] - with_pos[i])));
  EXPECT_GT(diff, 1e-3);
}

TEST(TransformerLayersRef, NullPositionsEqualZeroPositions) {
  const int l = 4, lk = 3, e = 8, heads = 2, ff = 16;
  int seed = 100;
  auto rv = [&](size_t n) { return random_vec(n, seed++); };
  auto mk_mha = [&](std::vector<std::vector<float>>& store) {
    store.push_back(rv(3 * e * e)); store.push_back(rv(3 * e));
    store.push_back(rv(e * e)); store.push_back(rv(e));
    const size_t n = store.size();
    return k::MhaWeights{store[n - 4].data(), store[n - 3].data(), store[n - 2].data(),
                         store[n - 1].data()};
  };
  std::vector<std::vector<float>> store;
  store.reserve(64);
  const k::MhaWeights sa = mk_mha(store), ca = mk_mha(store);
  store.push_back(rv(ff * e)); store.push_back(rv(ff)); store.push_back(rv(e * ff));
  store.push_back(rv(e));
  const size_t f0 = store.size() - 4;
  const k::FfnNormWeights ffn{store[f0].data(), store[f0 + 1].data(), store[f0 + 2].data(),
                              store[f0 + 3].data()};
  std::vector<k::LnWeights> ln;
  for (int i = 0; i < 3; ++i) {
    store.push_back(rv(e)); store.push_back(rv(e));
    ln.push_back({store[store.size() - 2].data(), store[store.size() - 1].data()});
  }
  const auto x = rv(l * e), mem = rv(lk * e);
  const std::vector<float> zeros_q(l * e, 0.0f), zeros_k(lk * e, 0.0f);
  std::vector<float> a(l * e), b(l * e);
  std::vector<float> scratch(std::max(k::encoder_layer_scratch_floats(l, e, heads, ff),
                                      k::decoder_layer_scratch_floats(l, lk, e, heads, ff)));
  const k::EncoderLayerWeights enc{sa, ffn, ln[0], ln[1]};
  k::encoder_layer_ref(l, e, heads, ff, 1e-5f, enc, x.data(), nullptr, a.data(), scratch.data());
  k::encoder_layer_ref(l, e, heads, ff, 1e-5f, enc, x.data(), zeros_q.data(), b.data(),
                       scratch.data());
  EXPECT_EQ(a, b);
  const k::DecoderLayerWeights dec{sa, ca, ffn, ln[0], ln[1], ln[2]};
  k::decoder_layer_ref(l, lk, e, heads, ff, 1e-5f, dec, x.data(), mem.data(), nullptr, nullptr,
                       a.data(), scratch.data());
  k::decoder_layer_ref(l, lk, e, heads, ff, 1e-5f, dec, x.data(), mem.data(), zeros_q.data(),
                       zeros_k.data(), b.data(), scratch.data());
  EXPECT_EQ(a, b);
  // Each post-norm output row is LayerNorm'ed with these gammas/betas: finite, not the input.
  for (float v : a) EXPECT_TRUE(std::isfinite(v));
  EXPECT_NE(a, x);
}
