// The int8 GEMM (gemm_s8.h) and the FP16-weight GEMM (gemm_f16w.h) on every ISA variant this CPU
// runs (isa_param.h): natively scalar only (x86 has no path of its own for them); under
// qemu-aarch64 also NEON, and with -cpu max / cortex-a76 the SDOT tile.
//   int8: exact integer equality with the scalar reference on unpacked W (and bit-equal dequant).
//   fp16 weights: against a double-precision product of the FP16-rounded weights, tolerance
//   from the reduction length as in gemm_packed_test.cpp: 2(k+2)u·Σ|x·w| + 2u·(|ref| + |res|).
#include <gtest/gtest.h>

#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <random>
#include <vector>

#include "isa_param.h"
#include "osmi/kernels/dispatch.h"
#include "osmi/kernels/gemm_f16w.h"
#include "osmi/kernels/gemm_s8.h"
#include "osmi/kernels/thread_pool.h"
#include "../common/random_floats.h"

namespace k = osmi::kernels;
using osmi::test::IsaVariantTest;

namespace {

struct Shape {
  int m, n, k;
};
// Row tails (MR 4 / 6), column tails (16), k tails (groups of 4), and one model-sized k.
const Shape kShapes[] = {{1, 1, 1},  {3, 5, 3},   {4, 16, 4},  {5, 17, 5},  {7, 33, 31},
                         {6, 16, 64}, {9, 40, 67}, {2, 20, 256}, {13, 48, 130}};

std::vector<int8_t> rnd_s8(size_t n, uint32_t seed) {
  std::mt19937 rng(seed);
  std::uniform_int_distribution<int> d(-128, 127);
  std::vector<int8_t> v(n);
  for (auto& x : v) x = int8_t(d(rng));
  return v;
}

const auto rnd_f = osmi::test::random_floats;

k::GemmS8Path expected_s8_path(const osmi::test::IsaVariant& v) {
#if defined(__aarch64__)
  if (v.isa == k::Isa::Neon)
    return (v.arm & k::kArmDotProd) ? k::GemmS8Path::NeonDotProd : k::GemmS8Path::Neon;
#else
  (void)v;
#endif
  return k::GemmS8Path::Scalar;
}

}  // namespace

class GemmS8 : public IsaVariantTest {};

TEST_P(GemmS8, ExactAgainstScalarReference) {
  ASSERT_EQ(k::gemm_s8_path(), expected_s8_path(GetParam()));
  k::ThreadPool pool(k::ThreadPoolOptions{2});
  for (const Shape& s : kShapes) {
    for (int extreme = 0; extreme < 2; ++extreme) {
      const int ldx = s.k + 3;  // row stride past k: the tail loads must stop at k
      auto x = rnd_s8(size_t(s.m) * ldx, 11 + s.k);
      auto w = rnd_s8(size_t(s.n) * s.k, 29 + s.n);
      if (extreme) {  // -128 · -128 everywhere: the largest products, int16 pair sums overflow
        std::fill(x.begin(), x.end(), int8_t(-128));
        std::fill(w.begin(), w.end(), int8_t(-128));
      }
      std::vector<int8_t> packed(k::packed_weight_s8_bytes(s.n, s.k));
      ASSERT_TRUE(k::pack_weight_s8(s.n, s.k, w.data(), packed.data()));
      const int ldy = s.n + 1;
      std::vector<int32_t> ref(size_t(s.m) * ldy, 0), got(size_t(s.m) * ldy, 0);
      k::gemm_s8_ref(s.m, s.n, s.k, x.data(), ldx, w.data(), ref.data(), ldy);
      for (k::ThreadPool* p : {static_cast<k::ThreadPool*>(nullptr), &pool}) {
        std::fill(got.begin(), got.end(), 0);
        ASSERT_TRUE(k::gemm_s8(s.m, s.n, s.k, x.data(), ldx, packed.data(), got.data(), ldy, p));
        int bad = 0;
        for (int i = 0; i < s.m; ++i)
          for (int j = 0; j < s.n; ++j)
            if (got[size_t(i) * ldy + j] != ref[size_t(i) * ldy + j] && bad++ < 3)
              ADD_FAILURE() << "m" << s.m << " n" << s.n << " k" << s.k << " extreme " << extreme
                            << " [" << i << "][" << j << "] got " << got[size_t(i) * ldy + j]
                            << " ref " << ref[size_t(i) * ldy + j];
        EXPECT_EQ(bad, 0);
        for (int i = 0; i < s.m; ++i) EXPECT_EQ(got[size_t(i) * ldy + s.n], 0) << "wrote past n";
      }
      // Dequantised form: the same integers, scaled in the documented order -> bit-equal.
      auto xs = rnd_f(s.m, 3), ws = rnd_f(s.n, 4), bias = rnd_f(s.n, 5);
      std::vector<float> yf(size_t(s.m) * ldy);
      ASSERT_TRUE(k::gemm_s8_dequant(s.m, s.n, s.k, x.data(), ldx, packed.data(), xs.data(),
                                     ws.data(), bias.data(), yf.data(), ldy, nullptr));
      for (int i = 0; i < s.m; ++i)
        for (int j = 0; j < s.n; ++j) {
          const float e = float(ref[size_t(i) * ldy + j]) * (xs[i] * ws[j]) + bias[j];
          ASSERT_EQ(std::memcmp(&e, &yf[size_t(i) * ldy + j], 4), 0)
              << "dequant [" << i << "][" << j << "] " << yf[size_t(i) * ldy + j] << " vs " << e;
        }
    }
  }
}

INSTANTIATE_TEST_SUITE_P(Variants, GemmS8, ::testing::ValuesIn(osmi::test::supported_isa_variants()),
                         osmi::test::isa_variant_name);

TEST(GemmS8Api, RejectsBadSizes) {
  int8_t x[8] = {}, packed[64] = {};
  int32_t y[4] = {};
  EXPECT_FALSE(k::pack_weight_s8(1, 0, x, packed));
  EXPECT_FALSE(k::pack_weight_s8(1, k::kGemmS8MaxK + 1, x, packed));
  EXPECT_FALSE(k::gemm_s8(1, 1, k::kGemmS8MaxK + 1, x, k::kGemmS8MaxK + 1, packed, y, 1, nullptr));
  EXPECT_FALSE(k::gemm_s8(1, 1, 4, x, 3, packed, y, 1, nullptr));  // ldx < k
  EXPECT_FALSE(k::gemm_s8(1, 2, 4, x, 4, packed, y, 1, nullptr));  // ldy < n
  EXPECT_FALSE(k::gemm_s8(0, 1, 4, x, 4, packed, y, 1, nullptr));
  EXPECT_FALSE(k::gemm_s8_dequant(1, 1, 4, x, 4, packed, nullptr, nullptr, nullptr, nullptr, 1,
                                  nullptr));
  EXPECT_EQ(k::packed_weight_s8_bytes(17, 5), size_t(32 * 8));
}

class GemmF16w : public IsaVariantTest {};

TEST_P(GemmF16w, MatchesDoubleReferenceOfRoundedWeights) {
#if defined(__aarch64__)
  EXPECT_EQ(k::gemm_f16w_path(),
            GetParam().isa == k::Isa::Neon ? k::GemmF16wPath::Neon : k::GemmF16wPath::Scalar);
#else
  EXPECT_EQ(k::gemm_f16w_path(), k::GemmF16wPath::Scalar);
#endif
  const double u = std::ldexp(1.0, -24);
  const k::Act acts[] = {k::Act::None, k::Act::ReLU, k::Act::LeakyReLU, k::Act::Sigmoid};
  k::ThreadPool pool(k::ThreadPoolOptions{2});
  int case_no = 0;
  for (const Shape& s : kShapes) {
    const k::Act act = acts[case_no++ % 4];
    const int ldx = s.k + 2, ldy = s.n + 3;
    auto x = rnd_f(size_t(s.m) * ldx, 7 + s.k), w = rnd_f(size_t(s.n) * s.k, 8 + s.n);
    auto bias = rnd_f(s.n, 9), res = rnd_f(size_t(s.m) * s.n, 10);
    std::vector<uint16_t> packed(k::packed_weight_f16_count(s.n, s.k));
    ASSERT_TRUE(k::pack_weight_nk_f16(s.n, s.k, w.data(), packed.data()));
    k::GemmEpilogue ep;
    ep.bias = bias.data();
    ep.residual = res.data();
    ep.ldr = s.n;
    ep.act = act;
    std::vector<float> y(size_t(s.m) * ldy, -7.0f), y2(y.size(), -7.0f);
    k::gemm_packed_f16w(s.m, s.n, s.k, x.data(), ldx, packed.data(), y.data(), ldy, ep, nullptr);
    k::gemm_packed_f16w(s.m, s.n, s.k, x.data(), ldx, packed.data(), y2.data(), ldy, ep, &pool);
    EXPECT_EQ(std::memcmp(y.data(), y2.data(), y.size() * 4), 0) << "thread count changed bits";
    int bad = 0;
    for (int i = 0; i < s.m; ++i) {
      for (int j = 0; j < s.n; ++j) {
        double acc = bias[j], abs_sum = std::fabs(bias[j]);
        for (int kk = 0; kk < s.k; ++kk) {
          const double p = double(x[size_t(i) * ldx + kk]) *
                           k::f16_bits_to_f32(k::f32_to_f16_bits(w[size_t(j) * s.k + kk]));
          acc += p;
          abs_sum += std::fabs(p);
        }
        double r = acc;
        if (act == k::Act::ReLU) r = r > 0 ? r : 0;
        if (act == k::Act::LeakyReLU) r = r > 0 ? r : double(0.1f) * r;
        if (act == k::Act::Sigmoid) r = 1.0 / (1.0 + std::exp(-r));
        const double rv = res[size_t(i) * s.n + j];
        r += rv;
        // Sigmoid has slope <= 1/4, so the pre-activation bound still holds after it.
        const double tol = 2.0 * (s.k + 2) * u * abs_sum + 2 * u * (std::fabs(r) + std::fabs(rv)) + 1e-30;
        const double got = y[size_t(i) * ldy + j];
        if (!(std::fabs(got - r) <= tol) && bad++ < 3)
          ADD_FAILURE() << "m" << s.m << " n" << s.n << " k" << s.k << " [" << i << "][" << j
                        << "] got " << got << " ref " << r << " tol " << tol;
      }
      EXPECT_EQ(y[size_t(i) * ldy + s.n], -7.0f) << "wrote past n";
    }
    EXPECT_EQ(bad, 0);
  }
}

INSTANTIATE_TEST_SUITE_P(Variants, GemmF16w, ::testing::ValuesIn(osmi::test::supported_isa_variants()),
                         osmi::test::isa_variant_name);

TEST(F16Convert, KnownValuesAndTiesToEven) {
  EXPECT_EQ(k::f32_to_f16_bits(1.0f), 0x3c00);
  EXPECT_EQ(k::f32_to_f16_bits(-2.0f), 0xc000);
  EXPECT_EQ(k::f32_to_f16_bits(65504.0f), 0x7bff);
  EXPECT_EQ(k::f32_to_f16_bits(65519.0f), 0x7bff);
  EXPECT_EQ(k::f32_to_f16_bits(65520.0f), 0x7c00);  // rounds past the largest finite half
  EXPECT_EQ(k::f32_to_f16_bits(1.0f + std::ldexp(1.0f, -11)), 0x3c00);      // tie -> even
  EXPECT_EQ(k::f32_to_f16_bits(1.0f + 3 * std::ldexp(1.0f, -11)), 0x3c02);  // tie -> even
  EXPECT_EQ(k::f32_to_f16_bits(std::ldexp(1.0f, -24)), 0x0001);             // smallest subnormal
  EXPECT_EQ(k::f32_to_f16_bits(std::ldexp(1.0f, -25)), 0x0000);             // tie -> 0
  EXPECT_EQ(k::f32_to_f16_bits(3 * std::ldexp(1.0f, -25)), 0x0002);         // tie -> even
  EXPECT_EQ(k::f32_to_f16_bits(std::ldexp(1.0f, -14)), 0x0400);             // smallest normal
  EXPECT_EQ(k::f32_to_f16_bits(-0.0f), 0x8000);
  EXPECT_EQ(k::f32_to_f16_bits(INFINITY), 0x7c00);
  EXPECT_EQ(k::f32_to_f16_bits(NAN) & 0x7c00, 0x7c00);
  EXPECT_NE(k::f32_to_f16_bits(NAN) & 0x3ff, 0);
}

TEST(F16Convert, EveryHalfRoundTrips) {
  for (uint32_t h = 0; h < 65536; ++h) {
    const float f = k::f16_bits_to_f32(uint16_t(h));
    if (std::isnan(f)) continue;
    ASSERT_EQ(k::f32_to_f16_bits(f), h) << std::hex << h;
  }
}

#if defined(__aarch64__)
// An independent converter: the CPU's own FCVT (round to nearest even by default FPCR).
TEST(F16Convert, MatchesHardwareFcvt) {
  std::mt19937 rng(1);
  std::uniform_int_distribution<uint32_t> bits(0, 0xffffffffu);
  for (int i = 0; i < 200000; ++i) {
    uint32_t b = bits(rng);
    if (i % 2) b = (b & 0x80ffffffu) | (uint32_t(100 + i % 60) << 23);  // half's range densely
    float f;
    std::memcpy(&f, &b, 4);
    if (std::isnan(f)) continue;
    const __fp16 hw = static_cast<__fp16>(f);
    uint16_t hb;
    std::memcpy(&hb, &hw, 2);
    ASSERT_EQ(k::f32_to_f16_bits(f), hb) << std::hexfloat << f;
  }
}
#endif

TEST(GemmF16wApi, PackRejectsWeightsOutsideFp16) {
  std::vector<uint16_t> packed(k::packed_weight_f16_count(2, 3));
  const float ok[6] = {1, -65504, 0.5f, 3, 4, 5};
  const float big[6] = {1, 2, 3, 4, 70000.0f, 6};
  const float nan[6] = {1, 2, NAN, 4, 5, 6};
  EXPECT_TRUE(k::pack_weight_nk_f16(2, 3, ok, packed.data()));
  EXPECT_FALSE(k::pack_weight_nk_f16(2, 3, big, packed.data()));
  EXPECT_FALSE(k::pack_weight_nk_f16(2, 3, nan, packed.data()));
}

// scripts/test_cpu_variants.sh sets OSMI_EXPECT_S8_PATH per qemu -cpu model (and per
// OSMI_ARM_FEATURES override): the default dispatch must pick exactly that int8 tile.
TEST(GemmS8Api, DefaultPathMatchesExpectedCpu) {
  const char* want = std::getenv("OSMI_EXPECT_S8_PATH");
  if (!want) GTEST_SKIP() << "set by scripts/test_cpu_variants.sh only";
  std::printf("gemm_s8 path: %s, gemm_f16w path: %s\n", k::gemm_s8_path_name(k::gemm_s8_path()),
              k::gemm_f16w_path_name(k::gemm_f16w_path()));
  EXPECT_STREQ(k::gemm_s8_path_name(k::gemm_s8_path()), want);
}
