// gemm_packed on every ISA this CPU runs, against linear_ref (double accumulation).
//
// Tolerance per element (float32, unit roundoff u = 2^-24): a chain of k FMAs in float has error
// <= k·u·Σ|x·w| (+ the bias add), so we allow
//   |y - ref| <= 2·(k + 2)·u·(Σ_kk |x·w| + |bias|) + 2u·(|ref| + |residual|) + 1e-30,
// the factor 2 covering the scalar path's separate multiply and add roundings. Activations are
// 1-Lipschitz (sigmoid 1/4) so they do not widen it.
// Also: packing layout, padded strides (canaries past n must survive), every epilogue, and
// bit-identical results for 1, 2 and 3 threads, with and without caller scratch.
#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <cstring>
#include <random>
#include <vector>

#include "osmi/kernels/dispatch.h"
#include "osmi/kernels/gemm.h"
#include "osmi/kernels/reference.h"
#include "osmi/kernels/thread_pool.h"
#include "../common/isa_param.h"

namespace k = osmi::kernels;

namespace {

std::vector<float> rnd(size_t n, uint32_t seed, float lo = -1, float hi = 1) {
  std::mt19937 rng(seed);
  std::uniform_real_distribution<float> d(lo, hi);
  std::vector<float> v(n);
  for (auto& x : v) x = d(rng);
  return v;
}

const auto runnable_isas = osmi::test::supported_isas;
using osmi::test::IsaGuard;

struct Case {
  int m, n, k;
  k::Act act;
  bool bias, residual;
};

constexpr float kCanary = -7777.5f;

// Runs one case with padded strides and checks every element against the bound above.
void check_case(const Case& c, k::ThreadPool* pool, bool with_scratch) {
  const int ldx = c.k + 3, ldy = c.n + 5, ldr = c.n + 2;
  auto x = rnd(static_cast<size_t>(c.m) * ldx + 1, 1 + c.m);
  auto w = rnd(static_cast<size_t>(c.n) * c.k + 1, 2 + c.n);
  auto bias = rnd(c.n + 1, 3);
  auto res = rnd(static_cast<size_t>(c.m) * ldr + 1, 4);
  std::vector<float> packed(k::packed_weight_floats(c.n, c.k) + 1);
  k::pack_weight_nk(c.n, c.k, w.data(), packed.data());
  std::vector<float> y(static_cast<size_t>(c.m) * ldy, kCanary);
  k::GemmEpilogue ep;
  ep.bias = c.bias ? bias.data() : nullptr;
  ep.residual = c.residual ? res.data() : nullptr;
  ep.ldr = ldr;
  ep.act = c.act;
  ep.slope = 0.1f;
  const int threads = pool ? pool->threads() : 1;
  const size_t scratch_n = k::gemm_packed_scratch_floats(c.m, c.k, threads);
  std::vector<float> scratch(scratch_n + 64, kCanary);
  if (with_scratch)
    k::gemm_packed(c.m, c.n, c.k, x.data(), ldx, packed.data(), y.data(), ldy, ep, pool, scratch.data());
  else
    k::gemm_packed(c.m, c.n, c.k, x.data(), ldx, packed.data(), y.data(), ldy, ep, pool);
  for (size_t i = scratch_n; i < scratch.size(); ++i)
    ASSERT_EQ(scratch[i], kCanary) << "wrote past the scratch size";

  // Reference on dense copies.
  std::vector<float> xd(static_cast<size_t>(c.m) * c.k), rd(static_cast<size_t>(c.m) * c.n);
  for (int i = 0; i < c.m; ++i) {
    for (int q = 0; q < c.k; ++q) xd[i * c.k + q] = x[i * ldx + q];
    for (int q = 0; q < c.n; ++q) rd[i * c.n + q] = res[i * ldr + q];
  }
  std::vector<float> ref(static_cast<size_t>(c.m) * c.n);
  k::linear_ref(c.m, c.k, c.n, xd.data(), w.data(), ep.bias, c.residual ? rd.data() : nullptr,
                c.act, 0.1f, ref.data());
  const double u = std::ldexp(1.0, -24);
  int bad = 0;
  for (int i = 0; i < c.m; ++i) {
    for (int o = 0; o < c.n; ++o) {
      double s = c.bias ? std::fabs(bias[o]) : 0.0;
      for (int q = 0; q < c.k; ++q) s += std::fabs(double(xd[i * c.k + q]) * w[o * c.k + q]);
      const double r = ref[i * c.n + o], got = y[i * ldy + o];
      const double tol = 2.0 * (c.k + 2) * u * s +
                         2 * u * (std::fabs(r) + (c.residual ? std::fabs(rd[i * c.n + o]) : 0)) + 1e-30;
      if (!(std::fabs(got - r) <= tol) && bad++ < 5)
        ADD_FAILURE() << "m" << c.m << " n" << c.n << " k" << c.k << " act" << int(c.act) << " ["
                      << i << "][" << o << "] got " << got << " ref " << r << " tol " << tol;
    }
    for (int o = c.n; o < ldy; ++o)
      if (y[i * ldy + o] != kCanary && bad++ < 5) ADD_FAILURE() << "wrote past n at row " << i;
  }
  EXPECT_EQ(bad, 0) << k::isa_name(k::active_isa());
}

}  // namespace

TEST(GemmPacked, PackLayoutIsPanel16ZeroPadded) {
  const int n = 19, kk = 3;
  std::vector<float> w(n * kk);
  for (int i = 0; i < n * kk; ++i) w[i] = float(i + 1);
  ASSERT_EQ(k::packed_weight_floats(n, kk), size_t(32 * kk));
  std::vector<float> p(k::packed_weight_floats(n, kk), -1.0f);
  k::pack_weight_nk(n, kk, w.data(), p.data());
  for (int panel = 0; panel < 2; ++panel)
    for (int q = 0; q < kk; ++q)
      for (int j = 0; j < 16; ++j) {
        const int row = panel * 16 + j;
        EXPECT_EQ(p[panel * 16 * kk + q * 16 + j], row < n ? w[row * kk + q] : 0.0f);
      }
}

TEST(GemmPacked, EveryIsaMatchesReferenceOnEdgeShapes) {
  const Case cases[] = {
      {1, 1, 1, k::Act::None, false, false},      {1, 16, 5, k::Act::ReLU, true, false},
      {3, 17, 7, k::Act::LeakyReLU, true, true},  {13, 33, 300, k::Act::None, true, true},
      {25, 50, 513, k::Act::LeakyReLU, false, true}, {12, 32, 256, k::Act::Sigmoid, true, true},
      {37, 100, 1, k::Act::ReLU, true, true},     {6, 64, 257, k::Act::None, false, false},
      {4, 9, 0, k::Act::LeakyReLU, true, true},   {1, 300, 700, k::Act::Sigmoid, true, false},
      {29, 31, 31, k::Act::ReLU, false, false},   {7, 1100, 40, k::Act::LeakyReLU, true, true},
      // With scratch, K super-blocks of several K blocks: 300 rows x K 1100 is two super-blocks
      // and 400 rows x K 1300 three, so partial sums go through y between super-blocks.
      {300, 50, 1100, k::Act::LeakyReLU, true, true}, {400, 40, 1300, k::Act::ReLU, true, true},
      // One super-block of four K blocks (partial sums in y, next slices prefetched by the
      // kernel), a partial last column tile and the scalar sigmoid finish.
      {30, 45, 800, k::Act::Sigmoid, true, true},
  };
  for (k::Isa isa : runnable_isas()) {
    IsaGuard guard(isa);
    for (const Case& c : cases) {
      check_case(c, nullptr, false);
      check_case(c, nullptr, true);
    }
  }
}

TEST(GemmPacked, EveryIsaMatchesReferenceThreaded) {
  k::ThreadPool pool({3, 20});
  const Case cases[] = {{300, 256, 70, k::Act::LeakyReLU, true, true},
                        {10, 256, 256, k::Act::None, true, false},
                        {1, 2048, 64, k::Act::ReLU, true, true}};
  for (k::Isa isa : runnable_isas()) {
    IsaGuard guard(isa);
    for (const Case& c : cases) {
      check_case(c, &pool, false);
      check_case(c, &pool, true);
    }
  }
}

// Several K blocks, row and column blocks, edge tiles. The first shape splits its columns
// across threads; the second (many rows, few columns) splits its rows when given scratch.
static void expect_bit_identical_for_any_thread_count(int m, int n, int kk) {
  auto x = rnd(size_t(m) * kk, 11), w = rnd(size_t(n) * kk, 12), b = rnd(n, 13);
  std::vector<float> packed(k::packed_weight_floats(n, kk));
  k::pack_weight_nk(n, kk, w.data(), packed.data());
  k::GemmEpilogue ep;
  ep.bias = b.data();
  ep.act = k::Act::LeakyReLU;
  for (k::Isa isa : runnable_isas()) {
    IsaGuard guard(isa);
    std::vector<float> y0(size_t(m) * n);
    k::gemm_packed(m, n, kk, x.data(), kk, packed.data(), y0.data(), n, ep, nullptr);
    for (int threads : {1, 2, 3}) {
      k::ThreadPool pool({threads, 20});
      for (bool with_scratch : {false, true}) {
        const k::GemmPlan plan = k::plan_gemm(m, n, kk, threads, with_scratch);
        if (threads > 1) {
          EXPECT_GT(plan.row_blocks * plan.col_blocks, 1);
        }
        std::vector<float> y(size_t(m) * n, 0.0f);
        std::vector<float> scratch(k::gemm_packed_scratch_floats(m, kk, threads));
        if (with_scratch)
          k::gemm_packed(m, n, kk, x.data(), kk, packed.data(), y.data(), n, ep, &pool, scratch.data());
        else
          k::gemm_packed(m, n, kk, x.data(), kk, packed.data(), y.data(), n, ep, &pool);
        EXPECT_EQ(std::memcmp(y.data(), y0.data(), y.size() * sizeof(float)), 0)
            << k::isa_name(isa) << " threads " << threads << " scratch " << with_scratch << " m " << m;
      }
    }
  }
}

TEST(GemmPacked, ResultIsBitIdenticalForAnyThreadCount) {
  expect_bit_identical_for_any_thread_count(61, 1100, 600);
  expect_bit_identical_for_any_thread_count(150, 64, 600);
}

// A one-row GEMM runs the GEMV kernels (several panels per call, whole K), a wider one the
// micro-kernels; both compute each element as one FMA chain in increasing k, so the GEMV's row
// must equal, bit for bit, row 0 of the same product with x repeated in a second row: every
// epilogue, full and partial last panels, K of 0, 1 and several K blocks, 1 and 3 threads.
TEST(GemmPacked, OneRowGemvIsBitIdenticalToTheMicroKernels) {
  k::ThreadPool pool({3, 20});
  const int ns[] = {16, 48, 80, 300, 1100};
  const int ks[] = {0, 1, 7, 256, 700};
  const k::Act acts[] = {k::Act::None, k::Act::ReLU, k::Act::LeakyReLU, k::Act::Sigmoid};
  for (k::Isa isa : runnable_isas()) {
    IsaGuard guard(isa);
    for (int n : ns)
      for (int kk : ks) {
        auto x1 = rnd(size_t(kk) + 1, 21 + kk), w = rnd(size_t(n) * kk + 1, 22 + n), b = rnd(n, 23);
        auto res = rnd(size_t(2) * n, 24);
        std::vector<float> x2(2 * size_t(kk) + 1);
        std::copy(x1.begin(), x1.begin() + kk, x2.begin());
        std::copy(x1.begin(), x1.begin() + kk, x2.begin() + kk);
        std::copy(res.begin(), res.begin() + n, res.begin() + n);  // row 1's residual = row 0's
        std::vector<float> packed(k::packed_weight_floats(n, kk) + 1);
        k::pack_weight_nk(n, kk, w.data(), packed.data());
        for (int e = 0; e < 8; ++e) {
          k::GemmEpilogue ep;
          ep.act = acts[e % 4];
          ep.slope = 0.1f;
          ep.bias = e & 1 ? b.data() : nullptr;
          ep.residual = e >= 4 ? res.data() : nullptr;
          ep.ldr = n;
          for (k::ThreadPool* p : {static_cast<k::ThreadPool*>(nullptr), &pool}) {
            std::vector<float> y1(n, kCanary), y2(2 * size_t(n), kCanary);
            k::gemm_packed(1, n, kk, x1.data(), kk, packed.data(), y1.data(), n, ep, p);
            k::gemm_packed(2, n, kk, x2.data(), kk, packed.data(), y2.data(), n, ep, p);
            ASSERT_EQ(std::memcmp(y1.data(), y2.data(), n * sizeof(float)), 0)
                << k::isa_name(isa) << " n " << n << " k " << kk << " epilogue " << e << " threads "
                << (p ? p->threads() : 1);
          }
        }
      }
  }
}

// The 2-thread plan moves the least per chunk: few columns and many rows split by rows (each
// thread packs only its rows of x), many columns by columns (each reads only its share of W).
TEST(GemmPacked, ThreadedPlanSplitsRowsOrColumnsByTraffic) {
  const k::GemmPlan narrow = k::plan_gemm(300, 256, 2048, 2, true);
  EXPECT_EQ(narrow.col_blocks, 1);
  EXPECT_GE(narrow.row_blocks, 4);
  const k::GemmPlan wide = k::plan_gemm(300, 2048, 2048, 2, true);
  EXPECT_EQ(wide.row_blocks, 1);
  EXPECT_GE(wide.col_blocks, 4);
}

TEST(GemmPacked, AtLeastTwoIsasTestedOnX86) {
  // Guards against a build where the SIMD paths are silently absent (the tests above would pass
  // on scalar alone).
#if OSMI_KERNELS_X86
  EXPECT_GE(runnable_isas().size(), 2u);
#else
  GTEST_SKIP() << "not x86";
#endif
}
