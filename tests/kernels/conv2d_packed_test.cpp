// conv2d_packed on every ISA this CPU runs, against conv2d_ref (double accumulation).
//
// Tolerance per element, K = cin·k·k taps, u = 2^-24: an in-order float FMA chain over K terms
// errs by at most K·u·Σ|w·x|, so we allow
//   |y - ref| <= 2·(K + 2)·u·(Σ |w·x| + |bias|) + 2u·(|ref| + |residual|) + 1e-30
// (factor 2: the scalar path rounds product and sum separately). Activations are 1-Lipschitz.
// Also: weight packing layout, output canaries, scratch bounds, and bit-identical results for
// 1, 2 and 3 threads.
#include <gtest/gtest.h>

#include <cmath>
#include <cstring>
#include <random>
#include <vector>

#include "osmi/kernels/conv.h"
#include "osmi/kernels/dispatch.h"
#include "osmi/kernels/reference.h"
#include "osmi/kernels/thread_pool.h"
#include "../common/isa_param.h"
#include "../common/random_floats.h"

namespace k = osmi::kernels;

namespace {

const auto rnd = osmi::test::random_floats;

const auto runnable_isas = osmi::test::supported_isas;
using osmi::test::IsaGuard;

constexpr float kCanary = -4321.25f;

struct Case {
  k::Conv2dShape s;
  k::Act act;
  bool bias, residual;
};

void check(const Case& c, k::ThreadPool* pool) {
  const k::Conv2dShape& s = c.s;
  const int oh = s.out_h(), ow = s.out_w(), npix = oh * ow, kdim = s.cin * s.k * s.k;
  auto x = rnd(size_t(s.cin) * s.h * s.w, 1 + s.cin);
  auto w = rnd(size_t(s.cout) * kdim, 2 + s.cout);
  auto b = rnd(s.cout, 3);
  auto r = rnd(size_t(s.cout) * npix, 4);
  std::vector<float> packed(k::conv_weight_floats(s));
  k::pack_conv_weight(s, w.data(), packed.data());
  const int threads = pool ? pool->threads() : 1;
  const size_t sn = k::conv2d_scratch_floats(s, threads);
  std::vector<float> scratch(sn + 64, kCanary);
  const size_t yn = size_t(s.cout) * npix;
  std::vector<float> y(yn + 64, kCanary), ref(yn);
  const float* bias = c.bias ? b.data() : nullptr;
  const float* res = c.residual ? r.data() : nullptr;
  k::conv2d_packed(s, x.data(), packed.data(), bias, res, c.act, 0.1f, y.data(), scratch.data(), pool);
  k::conv2d_ref(s, x.data(), w.data(), bias, res, c.act, 0.1f, ref.data());
  for (size_t i = sn; i < scratch.size(); ++i) ASSERT_EQ(scratch[i], kCanary) << "scratch overrun";
  for (size_t i = yn; i < y.size(); ++i) ASSERT_EQ(y[i], kCanary) << "output overrun";

  const double u = std::ldexp(1.0, -24);
  const int pad = s.k / 2;
  int bad = 0;
  for (int o = 0; o < s.cout; ++o)
    for (int oy = 0; oy < oh; ++oy)
      for (int ox = 0; ox < ow; ++ox) {
        double sum = c.bias ? std::fabs(b[o]) : 0.0;
        for (int ci = 0; ci < s.cin; ++ci)
          for (int ky = 0; ky < s.k; ++ky)
            for (int kx = 0; kx < s.k; ++kx) {
              const int iy = oy * s.stride + ky - pad, ix = ox * s.stride + kx - pad;
              if (iy < 0 || iy >= s.h || ix < 0 || ix >= s.w) continue;
              sum += std::fabs(double(w[((size_t(o) * s.cin + ci) * s.k + ky) * s.k + kx]) *
                               x[(size_t(ci) * s.h + iy) * s.w + ix]);
            }
        const size_t idx = (size_t(o) * oh + oy) * ow + ox;
        const double rv = ref[idx], got = y[idx];
        const double tol = 2.0 * (kdim + 2) * u * sum +
                           2 * u * (std::fabs(rv) + (c.residual ? std::fabs(r[idx]) : 0)) + 1e-30;
        if (!(std::fabs(got - rv) <= tol) && bad++ < 5)
          ADD_FAILURE() << k::isa_name(k::active_isa()) << " cin" << s.cin << " " << s.h << "x" << s.w
                        << " cout" << s.cout << " k" << s.k << " s" << s.stride << " at [" << o << "]["
                        << oy << "][" << ox << "] got " << got << " ref " << rv << " tol " << tol;
      }
  EXPECT_EQ(bad, 0);
}

// Odd sizes, both strides, 1x1 and 3x3, channel counts around the 12-row tile and pixel counts
// around the 16/32-pixel tiles and the pixel blocks (one per thread up to 384 pixels, else 128),
// K across blocks.
const Case kCases[] = {
    {{3, 13, 17, 5, 3, 1}, k::Act::LeakyReLU, true, false},
    {{3, 13, 17, 13, 3, 2}, k::Act::LeakyReLU, true, false},
    {{8, 9, 7, 12, 1, 1}, k::Act::None, false, true},
    {{7, 20, 15, 25, 1, 1}, k::Act::LeakyReLU, true, true},
    {{61, 11, 10, 24, 3, 1}, k::Act::LeakyReLU, true, true},   // K = 549 > 512
    {{16, 17, 33, 7, 3, 2}, k::Act::ReLU, true, false},
    {{5, 1, 1, 3, 3, 1}, k::Act::Sigmoid, true, true},
    {{4, 2, 40, 16, 3, 1}, k::Act::None, true, false},         // panels spanning rows
    {{10, 30, 31, 37, 3, 1}, k::Act::LeakyReLU, true, true},   // several pixel blocks
    // One pixel block of up to 384 pixels (the deep stages' 15x20), 1 and several K blocks:
    {{30, 15, 20, 26, 3, 1}, k::Act::LeakyReLU, true, true},   // 300 px, K = 270
    {{12, 30, 40, 14, 3, 2}, k::Act::LeakyReLU, true, false},  // 15x20 out, strided
    {{9, 16, 24, 13, 3, 1}, k::Act::ReLU, true, true},         // 384 px: the largest single block
    {{9, 17, 23, 13, 3, 1}, k::Act::ReLU, true, false},        // 391 px: blocks of 128 again
    {{64, 6, 5, 8, 1, 1}, k::Act::LeakyReLU, false, false},
};

}  // namespace

TEST(Conv2dPacked, WeightPackingIsRowTile12KMajor) {
  const k::Conv2dShape s{2, 4, 4, 14, 3, 1};  // cout 14: two tiles, the second with 2 rows
  const int kdim = 18;
  std::vector<float> w(14 * kdim);
  for (size_t i = 0; i < w.size(); ++i) w[i] = float(i + 1);
  ASSERT_EQ(k::conv_weight_floats(s), size_t(24 * kdim));
  std::vector<float> p(k::conv_weight_floats(s), -1);
  k::pack_conv_weight(s, w.data(), p.data());
  for (int t = 0; t < 2; ++t)
    for (int kk = 0; kk < kdim; ++kk)
      for (int i = 0; i < 12; ++i) {
        const int co = t * 12 + i;
        EXPECT_EQ(p[(t * kdim + kk) * 12 + i], co < 14 ? w[co * kdim + kk] : 0.0f);
      }
}

TEST(Conv2dPacked, EveryIsaMatchesReference) {
  for (k::Isa isa : runnable_isas()) {
    IsaGuard guard(isa);
    for (const Case& c : kCases) check(c, nullptr);
  }
}

TEST(Conv2dPacked, EveryIsaMatchesReferenceThreaded) {
  k::ThreadPool pool({3, 20});
  for (k::Isa isa : runnable_isas()) {
    IsaGuard guard(isa);
    for (const Case& c : kCases) check(c, &pool);
  }
}

TEST(Conv2dPacked, ResultIsBitIdenticalForAnyThreadCount) {
  const k::Conv2dShape s{40, 23, 29, 50, 3, 1};  // K = 360, 667 pixels: 3 blocks, 5 tiles
  auto x = rnd(size_t(s.cin) * s.h * s.w, 7), w = rnd(size_t(s.cout) * s.cin * 9, 8), b = rnd(s.cout, 9);
  std::vector<float> packed(k::conv_weight_floats(s));
  k::pack_conv_weight(s, w.data(), packed.data());
  const size_t yn = size_t(s.cout) * s.out_h() * s.out_w();
  for (k::Isa isa : runnable_isas()) {
    IsaGuard guard(isa);
    std::vector<float> y0(yn), scratch0(k::conv2d_scratch_floats(s, 1));
    k::conv2d_packed(s, x.data(), packed.data(), b.data(), nullptr, k::Act::LeakyReLU, 0.1f,
                     y0.data(), scratch0.data(), nullptr);
    for (int threads : {1, 2, 3}) {
      k::ThreadPool pool({threads, 20});
      std::vector<float> y(yn), scratch(k::conv2d_scratch_floats(s, threads));
      k::conv2d_packed(s, x.data(), packed.data(), b.data(), nullptr, k::Act::LeakyReLU, 0.1f,
                       y.data(), scratch.data(), &pool);
      EXPECT_EQ(std::memcmp(y.data(), y0.data(), yn * sizeof(float)), 0)
          << k::isa_name(isa) << " threads " << threads;
    }
  }
}
