// Packed encoder/decoder layers against encoder_layer_ref / decoder_layer_ref on every ISA this
// CPU runs, 1 and 2 threads (bit-identical), at OTVP's shapes (e 256, 8 heads, ff 1024; encoder
// 300 tokens, decoder 10 queries over 300 memory tokens) and a small one.
//
// Tolerance: a layer chains reductions of length K = 4e (q/k, v, out_proj, linear2's residual
// path) + ff + lk + dh, each followed by a LayerNorm that divides by a standard deviation of
// O(1); with the root-sum-square model of independent roundings (see attention_simd_test) that
// is |dy| <= 8 (4 sqrt(K) + 4) eps (1 + |y|) per layer (8: an allowance for the LayerNorm gain
// 1/sigma; the sublayer sums here have sigma ~ 1), x3 for the decoder's three sublayers.
// Measured: <= 0.6% of that bound.
#include <gtest/gtest.h>

#include "isa_param.h"

#include <cfloat>
#include <cmath>
#include <random>
#include <vector>

#include "osmi/kernels/dispatch.h"
#include "osmi/kernels/gemm.h"
#include "osmi/kernels/reference.h"
#include "osmi/kernels/thread_pool.h"
#include "osmi/kernels/transformer.h"

namespace k = osmi::kernels;

namespace {

std::vector<float> randv(size_t n, uint32_t seed, float amp, float offset = 0.0f) {
  std::mt19937 rng(seed);
  std::uniform_real_distribution<float> d(-amp, amp);
  std::vector<float> v(n);
  for (auto& x : v) x = offset + d(rng);
  return v;
}

std::vector<float> packed(int n, int kk, const std::vector<float>& w) {
  std::vector<float> p(k::packed_weight_floats(n, kk));
  k::pack_weight_nk(n, kk, w.data(), p.data());
  return p;
}

// Plain + packed copies of one attention block, FFN and norms.
struct Mha {
  std::vector<float> in_w, in_b, out_w, out_b, pin, pout;
  Mha(int e, uint32_t s)
      : in_w(randv(3 * size_t(e) * e, s, 2.0f / std::sqrt(float(e)))),
        in_b(randv(3 * e, s + 1, 0.1f)),
        out_w(randv(size_t(e) * e, s + 2, 1.0f / std::sqrt(float(e)))),
        out_b(randv(e, s + 3, 0.1f)),
        pin(packed(3 * e, e, in_w)),
        pout(packed(e, e, out_w)) {}
  k::MhaWeights ref() const { return {in_w.data(), in_b.data(), out_w.data(), out_b.data()}; }
  k::MhaPackedWeights pk() const { return {pin.data(), in_b.data(), pout.data(), out_b.data()}; }
};
struct Ffn {
  std::vector<float> w1, b1, w2, b2, p1, p2;
  Ffn(int e, int ff, uint32_t s)
      : w1(randv(size_t(ff) * e, s, 1.0f / std::sqrt(float(e)))),
        b1(randv(ff, s + 1, 0.1f)),
        w2(randv(size_t(e) * ff, s + 2, 1.0f / std::sqrt(float(ff)))),
        b2(randv(e, s + 3, 0.1f)),
        p1(packed(ff, e, w1)),
        p2(packed(e, ff, w2)) {}
  k::FfnNormWeights ref() const { return {w1.data(), b1.data(), w2.data(), b2.data()}; }
  k::FfnPackedWeights pk() const { return {p1.data(), b1.data(), p2.data(), b2.data()}; }
};
struct Ln {
  std::vector<float> g, b;
  Ln(int e, uint32_t s) : g(randv(e, s, 0.3f, 1.0f)), b(randv(e, s + 1, 0.2f)) {}
  k::LnWeights w() const { return {g.data(), b.data()}; }
};

double layer_tol(int e, int ff, int lk, int dh) {
  const double kk = 4.0 * e + ff + lk + dh;
  return 8.0 * (4.0 * std::sqrt(kk) + 4.0) * FLT_EPSILON;
}

void expect_close(const std::vector<float>& got, const std::vector<float>& want, double unit) {
  double worst = 0;
  for (size_t i = 0; i < want.size(); ++i) {
    const double tol = unit * (1.0 + std::fabs(want[i]));
    ASSERT_NEAR(got[i], want[i], tol) << "at " << i;
    worst = std::max(worst, std::fabs(got[i] - want[i]) / tol);
  }
  std::printf("  worst error / tolerance %.4f (tolerance unit %.2g)\n", worst, unit);
}


class TransformerSimd : public osmi::test::IsaParamTest {};

}  // namespace

TEST_P(TransformerSimd, EncoderLayerMatchesReference) {
  k::ThreadPool pool(k::ThreadPoolOptions{2});
  const int shapes[][4] = {{300, 256, 8, 1024}, {23, 64, 4, 96}};  // l, e, heads, ff
  for (const auto& s : shapes) {
    const int l = s[0], e = s[1], heads = s[2], ff = s[3];
    const Mha sa(e, 10);
    const Ffn f(e, ff, 20);
    const Ln n1(e, 30), n2(e, 40);
    const auto x = randv(size_t(l) * e, 1, 1.0f), pos = randv(size_t(l) * e, 2, 1.0f);
    // Without a positional embedding on the small shape only: the null-pos path is one branch
    // (q = k = x), and OTVP's shape, run through the scalar reference, is most of the 36 s
    // this test took under qemu.
    const bool big = l == 300;
    for (const float* p : {pos.data(), static_cast<const float*>(nullptr)}) {
      if (big && !p) continue;
      std::vector<float> want(x.size()), rs(k::encoder_layer_scratch_floats(l, e, heads, ff));
      k::encoder_layer_ref(l, e, heads, ff, 1e-5f, {sa.ref(), f.ref(), n1.w(), n2.w()}, x.data(),
                           p, want.data(), rs.data());
      std::vector<float> got1(x.size()), got2(x.size());
      std::vector<float> ps(k::encoder_layer_packed_scratch_floats(l, e, heads, ff, pool.threads()));
      const k::EncoderLayerPacked w{sa.pk(), f.pk(), n1.w(), n2.w()};
      k::encoder_layer_packed(l, e, heads, ff, 1e-5f, w, x.data(), p, got1.data(), ps.data(),
                              nullptr);
      k::encoder_layer_packed(l, e, heads, ff, 1e-5f, w, x.data(), p, got2.data(), ps.data(),
                              &pool);
      EXPECT_EQ(got1, got2);
      expect_close(got1, want, layer_tol(e, ff, l, e / heads));
    }
  }
}

TEST_P(TransformerSimd, DecoderLayerMatchesReference) {
  k::ThreadPool pool(k::ThreadPoolOptions{2});
  const int shapes[][5] = {{10, 300, 256, 8, 1024}, {7, 1, 64, 4, 96}, {5, 19, 64, 2, 80}};
  for (const auto& s : shapes) {
    const int lq = s[0], lk = s[1], e = s[2], heads = s[3], ff = s[4];
    const Mha sa(e, 50), ca(e, 60);
    const Ffn f(e, ff, 70);
    const Ln n1(e, 80), n2(e, 90), n3(e, 100);
    const auto tgt = randv(size_t(lq) * e, 3, 1.0f), mem = randv(size_t(lk) * e, 4, 1.0f);
    const auto qpos = randv(size_t(lq) * e, 5, 1.0f), mpos = randv(size_t(lk) * e, 6, 1.0f);
    std::vector<float> want(tgt.size()), rs(k::decoder_layer_scratch_floats(lq, lk, e, heads, ff));
    k::decoder_layer_ref(lq, lk, e, heads, ff, 1e-5f, {sa.ref(), ca.ref(), f.ref(), n1.w(), n2.w(), n3.w()},
                         tgt.data(), mem.data(), qpos.data(), mpos.data(), want.data(), rs.data());
    std::vector<float> got1(tgt.size()), got2(tgt.size());
    std::vector<float> ps(k::decoder_layer_packed_scratch_floats(lq, lk, e, heads, ff, pool.threads()));
    const k::DecoderLayerPacked w{sa.pk(), ca.pk(), f.pk(), n1.w(), n2.w(), n3.w()};
    k::decoder_layer_packed(lq, lk, e, heads, ff, 1e-5f, w, tgt.data(), mem.data(), qpos.data(),
                            mpos.data(), got1.data(), ps.data(), nullptr);
    k::decoder_layer_packed(lq, lk, e, heads, ff, 1e-5f, w, tgt.data(), mem.data(), qpos.data(),
                            mpos.data(), got2.data(), ps.data(), &pool);
    EXPECT_EQ(got1, got2);
    expect_close(got1, want, 3 * layer_tol(e, ff, std::max(lq, lk), e / heads));
  }
}

INSTANTIATE_TEST_SUITE_P(Isa, TransformerSimd, ::testing::ValuesIn(osmi::test::supported_isas()),
                         osmi::test::isa_param_name);
