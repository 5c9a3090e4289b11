// The kernels' memory contract with the runtime: no heap allocation inside any kernel (counted by
// a replaced global operator new), and no write outside the output and the scratch sized by the
// *_scratch_* functions (checked with canary guards on both sides).
#include <gtest/gtest.h>

#include "alloc_counter.h"

#include <atomic>
#include <cstdlib>
#include <new>
#include <random>
#include <vector>

#include "osmi/kernels/reference.h"
#include "../common/random_floats.h"

using osmi::test::g_allocations;
using osmi::test::g_counting;

namespace k = osmi::kernels;

namespace {

constexpr float kCanaryF = -12345.625f;
constexpr size_t kGuard = 64;

// A buffer of n elements with kGuard canaries on both sides.
template <typename T>
struct Guarded {
  explicit Guarded(size_t n, T canary) : n(n), canary(canary), buf(n + 2 * kGuard, canary) {}
  T* data() { return buf.data() + kGuard; }
  bool intact() const {
    for (size_t i = 0; i < kGuard; ++i)
      if (!(buf[i] == canary) || !(buf[kGuard + n + i] == canary)) return false;
    return true;
  }
  size_t n;
  T canary;
  std::vector<T> buf;
};

const auto rnd = osmi::test::random_floats;

struct CountAllocations {
  CountAllocations() { g_allocations = 0; g_counting = true; }
  ~CountAllocations() { g_counting = false; }
  long count() const { return g_allocations; }
};

}  // namespace

class TransformerContract : public testing::TestWithParam<int> {};

// ff = 24: the attention scratch is the larger part; ff = 256: the FFN hidden is.
TEST_P(TransformerContract, LayersStayInsideOutputAndScratchWithoutAllocating) {
  const int lq = 7, lk = 5, e = 16, heads = 4, ff = GetParam();
  const auto sa_w = rnd(3 * e * e, 1), sa_b = rnd(3 * e, 2), so_w = rnd(e * e, 3), so_b = rnd(e, 4);
  const auto ca_w = rnd(3 * e * e, 5), ca_b = rnd(3 * e, 6), co_w = rnd(e * e, 7), co_b = rnd(e, 8);
  const auto l1w = rnd(ff * e, 9), l1b = rnd(ff, 10), l2w = rnd(e * ff, 11), l2b = rnd(e, 12);
  const auto g = rnd(e, 13), b = rnd(e, 14);
  const auto x = rnd(lq * e, 15), mem = rnd(lk * e, 16), qpos = rnd(lq * e, 17), mpos = rnd(lk * e, 18);
  const k::MhaWeights sa{sa_w.data(), sa_b.data(), so_w.data(), so_b.data()};
  const k::MhaWeights ca{ca_w.data(), ca_b.data(), co_w.data(), co_b.data()};
  const k::FfnNormWeights ffn{l1w.data(), l1b.data(), l2w.data(), l2b.data()};
  const k::LnWeights ln{g.data(), b.data()};

  Guarded<float> y(lq * e, kCanaryF);
  Guarded<float> mha_scr(k::mha_scratch_floats({lq, lk, e, heads}), kCanaryF);
  Guarded<float> enc_scr(k::encoder_layer_scratch_floats(lq, e, heads, ff), kCanaryF);
  Guarded<float> dec_scr(k::decoder_layer_scratch_floats(lq, lk, e, heads, ff), kCanaryF);
  CountAllocations counter;
  k::mha_ref({lq, lk, e, heads}, ca, x.data(), qpos.data(), mem.data(), mpos.data(), y.data(),
             mha_scr.data());
  EXPECT_TRUE(y.intact() && mha_scr.intact());
  k::encoder_layer_ref(lq, e, heads, ff, 1e-5f, {sa, ffn, ln, ln}, x.data(), qpos.data(), y.data(),
                       enc_scr.data());
  EXPECT_TRUE(y.intact() && enc_scr.intact());
  k::decoder_layer_ref(lq, lk, e, heads, ff, 1e-5f, {sa, ca, ffn, ln, ln, ln}, x.data(),
                       mem.data(), qpos.data(), mpos.data(), y.data(), dec_scr.data());
  EXPECT_TRUE(y.intact() && dec_scr.intact());
  EXPECT_EQ(counter.count(), 0);
}
INSTANTIATE_TEST_SUITE_P(FfnWidths, TransformerContract, testing::Values(24, 256));

TEST(KernelContract, DenseConvNormKernelsStayInsideTheirOutputsWithoutAllocating) {
  const k::Conv2dShape cs{3, 9, 7, 4, 3, 2};
  const auto x = rnd(3 * 9 * 7, 1), w = rnd(4 * 3 * 9, 2), bias = rnd(4, 3);
  const auto gamma = rnd(8, 4), beta = rnd(8, 5), tok = rnd(5 * 8, 6);
  Guarded<float> conv_y(static_cast<size_t>(cs.cout) * cs.out_h() * cs.out_w(), kCanaryF);
  Guarded<float> pool_y(3 * 4 * 3, kCanaryF), lin_y(5 * 4, kCanaryF), ln_y(5 * 8, kCanaryF);
  Guarded<float> gn_y(5 * 8, kCanaryF), pe(3 * 4 * 16, kCanaryF), mx(8, kCanaryF);
  CountAllocations counter;
  k::conv2d_ref(cs, x.data(), w.data(), bias.data(), nullptr, k::Act::LeakyReLU, 0.1f,
                conv_y.data());
  k::avgpool2x2_ref(3, 9, 7, x.data(), pool_y.data());
  k::linear_ref(5, 8, 4, tok.data(), tok.data(), bias.data(), nullptr, k::Act::Sigmoid, 0, lin_y.data());
  k::layernorm_ref(5, 8, tok.data(), tok.data(), gamma.data(), beta.data(), 1e-5f, ln_y.data());
  k::groupnorm_tokens_ref(5, 8, 4, tok.data(), gamma.data(), beta.data(), 1e-5f, gn_y.data());
  k::sine_posenc2d_ref(3, 4, 8, 10000.0f, 6.2831853f, 1e-6f, pe.data());
  k::max_over_axis_ref(5, 8, 0, tok.data(), mx.data());
  EXPECT_EQ(counter.count(), 0);
  for (auto* gb : {&conv_y, &pool_y, &lin_y, &ln_y, &gn_y, &pe, &mx}) EXPECT_TRUE(gb->intact());
}

TEST(KernelContract, SinkhornAndRasteriserUseOnlyTheirScratch) {
  const int n1 = 10, n2 = 7;
  std::mt19937 rng(3);
  std::uniform_real_distribution<double> d(0, 1);
  std::vector<double> src(2 * n1), dst(2 * n2);
  for (auto& v : src) v = d(rng);
  for (auto& v : dst) v = d(rng);
  Guarded<double> scr(k::sinkhorn_points_scratch_doubles(n1, n2), -777.5);
  std::vector<double> poly(2 * n1);
  for (auto& v : poly) v = d(rng) * 40;
  Guarded<double> rscr(n1, -777.5);
  Guarded<uint8_t> mask(30 * 40, 0x5a);
  CountAllocations counter;
  const auto r = k::sinkhorn_points_ref(n1, src.data(), n2, dst.data(), 0.01, 1000, 1e-9,
                                        scr.data());
  k::rasterize_polygon_evenodd(n1, poly.data(), 30, 40, mask.data(), rscr.data());
  EXPECT_EQ(counter.count(), 0);
  EXPECT_TRUE(std::isfinite(r.cost));
  EXPECT_TRUE(scr.intact());
  EXPECT_TRUE(rscr.intact());
  EXPECT_TRUE(mask.intact());
}
