// Conv2d / AvgPool2d / token layout reference kernels on hand-checkable cases, plus a brute-force
// check of the blocked conv loop against the textbook six-loop form.
#include <gtest/gtest.h>

#include <cmath>
#include <random>
#include <vector>

#include "osmi/kernels/reference.h"
#include "../common/random_floats.h"

namespace k = osmi::kernels;

namespace {

const auto random_vec = osmi::test::random_floats;

// Textbook convolution (no blocking), bias, LeakyReLU, residual after the activation.
std::vector<float> naive_conv(const k::Conv2dShape& s, const std::vector<float>& x,
                              const std::vector<float>& w, const std::vector<float>& b,
                              const float* residual, float slope) {
  const int oh = (s.h + 2 * (s.k / 2) - s.k) / s.stride + 1;
  const int ow = (s.w + 2 * (s.k / 2) - s.k) / s.stride + 1;
  std::vector<float> y(static_cast<size_t>(s.cout) * oh * ow);
  for (int o = 0; o < s.cout; ++o)
    for (int oy = 0; oy < oh; ++oy)
      for (int ox = 0; ox < ow; ++ox) {
        double acc = b[o];
        for (int c = 0; c < s.cin; ++c)
          for (int ky = 0; ky < s.k; ++ky)
            for (int kx = 0; kx < s.k; ++kx) {
              const int iy = oy * s.stride - s.k / 2 + ky, ix = ox * s.stride - s.k / 2 + kx;
              if (iy < 0 || ix < 0 || iy >= s.h || ix >= s.w) continue;
              acc += static_cast<double>(x[(c * s.h + iy) * s.w + ix]) *
                     w[((o * s.cin + c) * s.k + ky) * s.k + kx];
            }
        float v = static_cast<float>(acc);
        v = v > 0 ? v : v * slope;
        const size_t idx = (static_cast<size_t>(o) * oh + oy) * ow + ox;
        y[idx] = v + (residual ? residual[idx] : 0.0f);
      }
  return y;
}

}  // namespace

TEST(Conv2dRef, AllOnes3x3SumsTheZeroPaddedNeighbourhood) {
  const k::Conv2dShape s{1, 3, 3, 1, 3, 1};
  const std::vector<float> x = {1, 2, 3, 4, 5, 6, 7, 8, 9};
  const std::vector<float> w(9, 1.0f);
  std::vector<float> y(9);
  k::conv2d_ref(s, x.data(), w.data(), nullptr, nullptr, k::Act::None, 0.0f, y.data());
  const std::vector<float> expected = {12, 21, 16, 27, 45, 33, 24, 39, 28};
  EXPECT_EQ(y, expected);
}

TEST(Conv2dRef, Stride2GivesCeilHalfAndSamplesEvenPositions) {
  for (int h : {5, 6, 7}) {
    for (int w : {6, 7}) {
      const k::Conv2dShape s{1, h, w, 1, 3, 2};
      ASSERT_EQ(s.out_h(), (h + 1) / 2) << "h=" << h;
      ASSERT_EQ(s.out_w(), (w + 1) / 2) << "w=" << w;
      std::vector<float> x(static_cast<size_t>(h) * w);
      for (size_t i = 0; i < x.size(); ++i) x[i] = static_cast<float>(i);
      std::vector<float> centre(9, 0.0f);
      centre[4] = 1.0f;  // identity tap: y[oy][ox] = x[2oy][2ox]
      std::vector<float> y(static_cast<size_t>(s.out_h()) * s.out_w());
      k::conv2d_ref(s, x.data(), centre.data(), nullptr, nullptr, k::Act::None, 0.0f, y.data());
      for (int oy = 0; oy < s.out_h(); ++oy)
        for (int ox = 0; ox < s.out_w(); ++ox)
          EXPECT_EQ(y[oy * s.out_w() + ox], x[(2 * oy) * w + 2 * ox]) << oy << "," << ox;
    }
  }
}

TEST(Conv2dRef, PointwiseConvMixesChannelsWithBias) {
  const k::Conv2dShape s{2, 1, 2, 2, 1, 1};
  const std::vector<float> x = {1, 2, /*ch1*/ 3, 4};
  const std::vector<float> w = {1, 10, /*o1*/ -1, 0.5f};
  const std::vector<float> b = {100, 0};
  std::vector<float> y(4);
  k::conv2d_ref(s, x.data(), w.data(), b.data(), nullptr, k::Act::None, 0.0f, y.data());
  EXPECT_EQ(y, (std::vector<float>{131, 142, 0.5f, 0.0f}));
}

TEST(Conv2dRef, ResidualIsAddedAfterTheLeakyRelu) {
  const k::Conv2dShape s{1, 1, 1, 1, 1, 1};
  const float x = 1.0f, w = -2.0f, residual = 1.0f;
  float y = 0.0f;
  k::conv2d_ref(s, &x, &w, nullptr, &residual, k::Act::LeakyReLU, 0.1f, &y);
  // act(-2) + 1 = -0.2 + 1 = 0.8; adding before the activation would give act(-1) = -0.1.
  EXPECT_FLOAT_EQ(y, 0.8f);
}

TEST(Conv2dRef, MatchesTextbookLoopsAcrossColumnBlocks) {
  // w = 150 spans three 64-column accumulation blocks; odd sizes and stride 2 hit the edges.
  for (int stride : {1, 2}) {
    for (int ksz : {1, 3}) {
      const k::Conv2dShape s{3, 5, 150, 4, ksz, stride};
      const auto x = random_vec(static_cast<size_t>(s.cin) * s.h * s.w, 1);
      const auto w = random_vec(static_cast<size_t>(s.cout) * s.cin * ksz * ksz, 2);
      const auto b = random_vec(s.cout, 3);
      const auto res = random_vec(static_cast<size_t>(s.cout) * s.out_h() * s.out_w(), 4);
      std::vector<float> y(res.size());
      k::conv2d_ref(s, x.data(), w.data(), b.data(), res.data(), k::Act::LeakyReLU, 0.1f,
                    y.data());
      const auto expected = naive_conv(s, x, w, b, res.data(), 0.1f);
      for (size_t i = 0; i < y.size(); ++i) ASSERT_NEAR(y[i], expected[i], 1e-6) << i;
    }
  }
}

TEST(AvgPool2x2Ref, FloorModeDropsTheOddLastRowAndColumn) {
  // 3 x 5 -> 1 x 2: row 2 and column 4 are ignored.
  const std::vector<float> x = {1, 2, 3, 4, 100,  //
                                5, 6, 7, 8, 100,  //
                                100, 100, 100, 100, 100};
  std::vector<float> y(2);
  k::avgpool2x2_ref(1, 3, 5, x.data(), y.data());
  EXPECT_EQ(y, (std::vector<float>{3.5f, 5.5f}));
}

TEST(AvgPool2x2Ref, ChannelsArePooledIndependently) {
  std::vector<float> x(2 * 2 * 2);
  for (size_t i = 0; i < x.size(); ++i) x[i] = static_cast<float>(i);
  std::vector<float> y(2);
  k::avgpool2x2_ref(2, 2, 2, x.data(), y.data());
  EXPECT_EQ(y, (std::vector<float>{1.5f, 5.5f}));
}

TEST(NchwToTokensRef, TokenIndexIsRowMajorPositionAndChannelIsInner) {
  const std::vector<float> x = {0, 1, 2, /*ch1*/ 10, 11, 12};
  std::vector<float> y(6);
  k::nchw_to_tokens_ref(2, 3, x.data(), y.data());
  EXPECT_EQ(y, (std::vector<float>{0, 10, 1, 11, 2, 12}));
}
