// Linear, LayerNorm, GroupNorm and the elementwise/layout kernels on hand-computed values.
#include <gtest/gtest.h>

#include <cmath>
#include <limits>
#include <random>
#include <vector>

#include "osmi/kernels/reference.h"

namespace k = osmi::kernels;

TEST(LinearRef, ComputesXWTransposePlusBiasThenActThenResidual) {
  const std::vector<float> x = {1, 2, /*row1*/ -1, 0};
  const std::vector<float> w = {1, 1, /*n1*/ 2, -1, /*n2*/ 0, 3};  // [3][2]
  const std::vector<float> b = {0, 1, -10};
  std::vector<float> y(6);
  k::linear_ref(2, 2, 3, x.data(), w.data(), b.data(), nullptr, k::Act::None, 0.0f, y.data());
  EXPECT_EQ(y, (std::vector<float>{3, 1, -4, -1, -1, -10}));
  const std::vector<float> res(6, 1.0f);
  k::linear_ref(2, 2, 3, x.data(), w.data(), b.data(), res.data(), k::Act::ReLU, 0.0f, y.data());
  EXPECT_EQ(y, (std::vector<float>{4, 2, 1, 1, 1, 1}));
  k::linear_ref(2, 2, 3, x.data(), w.data(), nullptr, nullptr, k::Act::LeakyReLU, 0.1f, y.data());
  EXPECT_EQ(y, (std::vector<float>{3, 0, 6, -0.1f, -0.2f, 0}));
}

TEST(LayerNormRef, NormalisesEachRowWithBiasedVariance) {
  const std::vector<float> x = {1, 2, 3, 4};
  const std::vector<float> g = {1, 2, 1, 1}, b = {0, 0, 0, 5};
  std::vector<float> y(4);
  k::layernorm_ref(1, 4, x.data(), nullptr, g.data(), b.data(), 1e-5f, y.data());
  const double inv = 1.0 / std::sqrt(1.25 + 1e-5);  // mean 2.5, biased variance 1.25
  EXPECT_NEAR(y[0], -1.5 * inv, 1e-6);
  EXPECT_NEAR(y[1], 2 * -0.5 * inv, 1e-6);
  EXPECT_NEAR(y[2], 0.5 * inv, 1e-6);
  EXPECT_NEAR(y[3], 1.5 * inv + 5, 1e-6);
}

TEST(LayerNormRef, ResidualIsAddedBeforeNormalisingAndInPlaceWorks) {
  std::vector<float> x = {0, 0, 0, /*row1*/ 1, 1, 1};
  const std::vector<float> r = {-1, 0, 1, /*row1*/ 5, 5, 5};
  const std::vector<float> g(3, 1.0f), b(3, 0.0f);
  k::layernorm_ref(2, 3, x.data(), r.data(), g.data(), b.data(), 1e-5f, x.data());
  const double inv = 1.0 / std::sqrt(2.0 / 3.0 + 1e-5);
  EXPECT_NEAR(x[0], -inv, 1e-6);
  EXPECT_NEAR(x[1], 0.0, 1e-6);
  EXPECT_NEAR(x[2], inv, 1e-6);
  for (int j = 3; j < 6; ++j) EXPECT_EQ(x[j], 0.0f);  // constant row normalises to beta
}

TEST(GroupNormRef, StatisticsSpanTheGroupsChannelsAndPositions) {
  // c = 4, 2 groups of 2 channels, hw = 3. Group 0 = {0..5}: mean 2.5, variance 17.5/6.
  std::vector<float> x(12);
  for (size_t i = 0; i < 12; ++i) x[i] = static_cast<float>(i);
  x[6] = 100;  // only group 1 sees this
  const std::vector<float> g = {1, 1, 2, 1}, b = {0, 1, 0, 0};
  std::vector<float> y(12);
  k::groupnorm_nchw_ref(4, 3, 2, x.data(), g.data(), b.data(), 1e-5f, y.data());
  const double inv0 = 1.0 / std::sqrt(17.5 / 6.0 + 1e-5);
  EXPECT_NEAR(y[0], -2.5 * inv0, 1e-6);
  EXPECT_NEAR(y[5], 2.5 * inv0 + 1, 1e-6);  // channel 1: beta 1
  double mean1 = 0, var1 = 0;
  for (int i = 6; i < 12; ++i) mean1 += x[i] / 6.0;
  for (int i = 6; i < 12; ++i) var1 += (x[i] - mean1) * (x[i] - mean1) / 6.0;
  EXPECT_NEAR(y[6], 2 * (100 - mean1) / std::sqrt(var1 + 1e-5), 1e-5);  // channel 2: gamma 2
  EXPECT_NEAR(y[11], (11 - mean1) / std::sqrt(var1 + 1e-5), 1e-5);
}

TEST(GroupNormRef, TokensLayoutEqualsNchwLayoutTransposed) {
  const int c = 8, hw = 5, groups = 4;
  std::mt19937 rng(7);
  std::normal_distribution<float> d(0.0f, 3.0f);
  std::vector<float> nchw(c * hw), g(c), b(c);
  for (auto& v : nchw) v = d(rng);
  for (auto& v : g) v = d(rng);
  for (auto& v : b) v = d(rng);
  std::vector<float> tokens(c * hw), y_nchw(c * hw), y_tok(c * hw), y_tok_t(c * hw);
  k::nchw_to_tokens_ref(c, hw, nchw.data(), tokens.data());
  k::groupnorm_nchw_ref(c, hw, groups, nchw.data(), g.data(), b.data(), 1e-5f, y_nchw.data());
  k::groupnorm_tokens_ref(hw, c, groups, tokens.data(), g.data(), b.data(), 1e-5f, y_tok.data());
  k::nchw_to_tokens_ref(c, hw, y_nchw.data(), y_tok_t.data());
  EXPECT_EQ(y_tok, y_tok_t);
}

TEST(ElementwiseRef, SigmoidAndLeakyRelu) {
  const std::vector<float> x = {-2, 0, 3};
  std::vector<float> y(3);
  k::sigmoid_ref(3, x.data(), y.data());
  EXPECT_FLOAT_EQ(y[0], static_cast<float>(1 / (1 + std::exp(2.0))));
  EXPECT_EQ(y[1], 0.5f);
  EXPECT_FLOAT_EQ(y[2], static_cast<float>(1 / (1 + std::exp(-3.0))));
  k::leaky_relu_ref(3, x.data(), 0.1f, y.data());
  EXPECT_EQ(y, (std::vector<float>{-0.2f, 0, 3}));
}

TEST(ElementwiseRef, MaxOverEitherAxis) {
  const std::vector<float> x = {1, 9, 3, /*row1*/ 4, -5, 6};
  std::vector<float> cols(3), rows(2);
  k::max_over_axis_ref(2, 3, 0, x.data(), cols.data());
  k::max_over_axis_ref(2, 3, 1, x.data(), rows.data());
  EXPECT_EQ(cols, (std::vector<float>{4, 9, 6}));
  EXPECT_EQ(rows, (std::vector<float>{9, 6}));
  const std::vector<float> with_nan = {1, std::numeric_limits<float>::quiet_NaN(), 2};
  float m = 0;
  k::max_over_axis_ref(1, 3, 1, with_nan.data(), &m);
  EXPECT_TRUE(std::isnan(m));  // torch.max propagates NaN
}

TEST(ElementwiseRef, ConcatAlongInnerAndOuterAxes) {
  const std::vector<float> a = {1, 2, 3, 4}, b = {10, 20};
  const float* xs[] = {a.data(), b.data()};
  // Tokens [2, 2] | [2, 1] along C: outer = 2 rows.
  const size_t inner_tokens[] = {2, 1};
  std::vector<float> y(6);
  k::concat_ref(2, xs, inner_tokens, 2, y.data());
  EXPECT_EQ(y, (std::vector<float>{1, 2, 10, 3, 4, 20}));
  // Feature maps along C: outer = 1, blocks are whole tensors.
  const size_t inner_maps[] = {4, 2};
  k::concat_ref(2, xs, inner_maps, 1, y.data());
  EXPECT_EQ(y, (std::vector<float>{1, 2, 3, 4, 10, 20}));
}
