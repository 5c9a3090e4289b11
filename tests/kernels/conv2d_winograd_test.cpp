// conv2d_winograd (F(2x2, 3x3)) on every ISA this CPU runs, against conv2d_ref (double
// accumulation).
//
// Tolerance per element, u = 2^-24. The kernel rounds U once (from double), V in three float
// additions, each M_ξ in an in-order FMA chain over cin, and the output transform in four
// additions. With the absolute transforms Ua = |G| |g| |G|ᵀ, Va = |Bᵀ| |d| |B| and
// S = Σ_ξ |A|-weight(ξ) · Σ_ci Ua_ξ · Va_ξ (everything the rounded sums touch), each step errs by
// at most (its length)·u·S to first order, so we allow
//   |y − ref| <= 2·(cin + n_t)·u·S + 2u·(|ref| + |bias| + |residual|) + 1e-30
// (factor 2 as in conv2d_packed_test: the scalar path rounds product and sum separately), n_t
// the transforms' rounding steps: 10 for F(2x2, 3x3) and its stride-2 form (3 input, 4 output,
// U once, with margin), 20 for F(4x4, 3x3) (two passes of up to 4 operations each way).
// S ≥ Σ|w·x|, so this is looser than the direct convolution's bound by the transforms' growth
// (≤ 4x for F(2x2, 3x3); F(4x4, 3x3)'s coefficients up to 8 and 5 grow it by up to ~100x in
// the worst case, about 10x on random data), which is what Winograd costs in accuracy.
// Also: the weight transform against hand values, output and scratch canaries, and
// bit-identical results for 1, 2 and 3 threads.
#include <gtest/gtest.h>

#include <cmath>
#include <cstring>
#include <vector>

#include "osmi/kernels/conv.h"
#include "osmi/kernels/conv_winograd.h"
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

// The transforms, written out as matrices (the kernel's are hand-expanded expressions): the
// patch of an out x out output tile is alpha x alpha input samples from (step·ty − 1, step·tx − 1).
struct Transform {
  int alpha, step, out, steps;  // steps: n_t of the bound above
  double g[6][3], bt[6][6], at[4][6];
};
// Stride 1, Lavin & Gray's F(2x2, 3x3).
const Transform kF2x3{4, 2, 2, 10,
                      {{1, 0, 0}, {0.5, 0.5, 0.5}, {0.5, -0.5, 0.5}, {0, 0, 1}},
                      {{1, 0, -1, 0}, {0, 1, 1, 0}, {0, -1, 1, 0}, {0, 1, 0, -1}},
                      {{1, 1, 1, 0}, {0, 1, -1, -1}}};
// Stride 2: the odd samples of d = x(−1..3) through F(2, 2) with taps (w0, w2), the even ones
// times w1 (conv_winograd.h).
const Transform kF2x3S2{5, 4, 2, 10,
                        {{1, 0, 0}, {1, 0, 1}, {0, 0, 1}, {0, 1, 0}, {0, 1, 0}},
                        {{1, 0, -1, 0, 0}, {0, 0, 1, 0, 0}, {0, 0, -1, 0, 1}, {0, 1, 0, 0, 0}, {0, 0, 0, 1, 0}},
                        {{1, 1, 0, 1, 0}, {0, 1, 1, 0, 1}}};
// Stride 1, F(4x4, 3x3) at the points 0, ±1, ±2, ∞ (Lavin & Gray's, as in wincnn).
const Transform kF4x3{6, 4, 4, 20,
                      {{0.25, 0, 0},
                       {-1.0 / 6, -1.0 / 6, -1.0 / 6},
                       {-1.0 / 6, 1.0 / 6, -1.0 / 6},
                       {1.0 / 24, 1.0 / 12, 1.0 / 6},
                       {1.0 / 24, -1.0 / 12, 1.0 / 6},
                       {0, 0, 1}},
                      {{4, 0, -5, 0, 1, 0},
                       {0, -4, -4, 1, 1, 0},
                       {0, 4, -4, -1, 1, 0},
                       {0, -2, -1, 2, 1, 0},
                       {0, 2, -1, -2, 1, 0},
                       {0, 4, 0, -5, 0, 1}},
                      {{1, 1, 1, 1, 1, 0}, {0, 1, -1, 2, -2, 0}, {0, 1, 1, 4, 4, 0}, {0, 1, -1, 8, -8, 1}}};
const Transform& transform_of(const k::Conv2dShape& s, k::WinoTile tile) {
  return s.stride == 2 ? kF2x3S2 : tile == k::WinoTile::k4x4 ? kF4x3 : kF2x3;
}

// |G| |g| |G|ᵀ for one 3x3 kernel, ua[alpha·r + c].
void abs_u(const Transform& t, const float* g, double* ua) {
  for (int r = 0; r < t.alpha; ++r)
    for (int c = 0; c < t.alpha; ++c) {
      double s = 0;
      for (int a = 0; a < 3; ++a)
        for (int b = 0; b < 3; ++b) s += std::fabs(t.g[r][a]) * std::fabs(g[3 * a + b]) * std::fabs(t.g[c][b]);
      ua[t.alpha * r + c] = s;
    }
}

struct Case {
  k::Conv2dShape s;
  k::Act act;
  bool bias, residual;
  k::WinoTile tile = k::WinoTile::k2x2;
};

void check(const Case& c, k::ThreadPool* pool) {
  const k::Conv2dShape& s = c.s;
  const k::WinoTile tile = c.tile;
  ASSERT_TRUE(k::conv_winograd_applies(s, tile));
  const Transform& tf = transform_of(s, tile);
  const int h = s.h, w = s.w, oh = s.out_h(), ow = s.out_w();
  const size_t hw = size_t(h) * w, ohw = size_t(oh) * ow;
  const int al = tf.alpha, planes = al * al;
  auto x = rnd(size_t(s.cin) * hw, 11 + s.cin);
  auto wt = rnd(size_t(s.cout) * s.cin * 9, 12 + s.cout);
  auto b = rnd(s.cout, 13);
  auto r = rnd(size_t(s.cout) * ohw, 14);
  std::vector<float> packed(k::conv_winograd_weight_floats(s, tile));
  k::pack_conv_weight_winograd(s, wt.data(), packed.data(), nullptr, tile);
  const int threads = pool ? pool->threads() : 1;
  const size_t sn = k::conv2d_winograd_scratch_floats(s, threads, tile);
  std::vector<float> scratch(sn + 64, kCanary);
  const size_t yn = size_t(s.cout) * ohw;
  std::vector<float> y(yn + 64, kCanary), ref(yn);
  const float* bias = c.bias ? b.data() : nullptr;
  const float* res = c.residual ? r.data() : nullptr;
  k::conv2d_winograd(s, x.data(), packed.data(), bias, res, c.act, 0.1f, y.data(), scratch.data(), pool, tile);
  k::conv2d_ref(s, x.data(), wt.data(), bias, res, c.act, 0.1f, ref.data());
  for (size_t i = sn; i < scratch.size(); ++i) ASSERT_EQ(scratch[i], kCanary) << "scratch overrun";
  for (size_t i = yn; i < y.size(); ++i) ASSERT_EQ(y[i], kCanary) << "output overrun";

  // Va for every (ci, tile), Ua for every (co, ci).
  const int to = tf.out, th = (oh + to - 1) / to, tw = (ow + to - 1) / to;
  std::vector<double> va(size_t(s.cin) * th * tw * planes), ua(size_t(s.cout) * s.cin * planes);
  for (int ci = 0; ci < s.cin; ++ci)
    for (int ty = 0; ty < th; ++ty)
      for (int tx = 0; tx < tw; ++tx) {
        double d[6][6];
        for (int i = 0; i < al; ++i)
          for (int j = 0; j < al; ++j) {
            const int iy = tf.step * ty - 1 + i, ix = tf.step * tx - 1 + j;
            d[i][j] = iy >= 0 && iy < h && ix >= 0 && ix < w ? std::fabs(x[ci * hw + size_t(iy) * w + ix]) : 0;
          }
        double* out = &va[((size_t(ci) * th + ty) * tw + tx) * planes];
        for (int p = 0; p < al; ++p)
          for (int q = 0; q < al; ++q) {
            double sum = 0;
            for (int i = 0; i < al; ++i)
              for (int j = 0; j < al; ++j) sum += std::fabs(tf.bt[p][i]) * d[i][j] * std::fabs(tf.bt[q][j]);
            out[al * p + q] = sum;
          }
      }
  for (int co = 0; co < s.cout; ++co)
    for (int ci = 0; ci < s.cin; ++ci)
      abs_u(tf, &wt[(size_t(co) * s.cin + ci) * 9], &ua[(size_t(co) * s.cin + ci) * planes]);

  const double u = std::ldexp(1.0, -24);
  int bad = 0;
  for (int o = 0; o < s.cout; ++o)
    for (int oy = 0; oy < oh; ++oy)
      for (int ox = 0; ox < ow; ++ox) {
        const int ty = oy / to, tx = ox / to, a = oy % to, bb = ox % to;
        double sum = 0;
        for (int xi = 0; xi < planes; ++xi) {
          const double coef = std::fabs(tf.at[a][xi / al]) * std::fabs(tf.at[bb][xi % al]);
          if (coef == 0) continue;
          double m = 0;
          for (int ci = 0; ci < s.cin; ++ci)
            m += ua[(size_t(o) * s.cin + ci) * planes + xi] * va[((size_t(ci) * th + ty) * tw + tx) * planes + xi];
          sum += coef * m;
        }
        const size_t idx = (size_t(o) * oh + oy) * ow + ox;
        const double rv = ref[idx], got = y[idx];
        const double tol = 2.0 * (s.cin + tf.steps) * u * sum +
                           2 * u * (std::fabs(rv) + (c.bias ? std::fabs(b[o]) : 0) +
                                    (c.residual ? std::fabs(r[idx]) : 0)) + 1e-30;
        if (!(std::fabs(got - rv) <= tol) && bad++ < 5)
          ADD_FAILURE() << k::isa_name(k::active_isa()) << " stride " << s.stride << " tile " << to << " cin" << s.cin << " " << h << "x" << w
                        << " cout" << s.cout << " at [" << o << "][" << oy << "][" << ox << "] got "
                        << got << " ref " << rv << " tol " << tol;
      }
  EXPECT_EQ(bad, 0);
}

// Odd and even sizes (partial last tile row / column), tile blocks spanning tile rows and
// several blocks, 1 and several 128-channel K blocks, channel counts around the 12-row tile and
// past one 192-channel M pass, a single pixel, a single row or column.
const Case kCases[] = {
    {{3, 13, 17, 5, 3, 1}, k::Act::LeakyReLU, true, false},
    {{1, 1, 1, 1, 3, 1}, k::Act::None, true, true},
    {{2, 1, 9, 13, 3, 1}, k::Act::ReLU, true, false},
    {{2, 10, 1, 13, 3, 1}, k::Act::LeakyReLU, false, true},
    {{8, 2, 40, 16, 3, 1}, k::Act::None, true, false},          // 20 tiles in one row
    {{61, 11, 10, 24, 3, 1}, k::Act::LeakyReLU, true, true},    // 30 tiles, 6 per row
    {{130, 15, 20, 26, 3, 1}, k::Act::LeakyReLU, true, true},   // 80 tiles, cin > 128
    {{10, 30, 31, 37, 3, 1}, k::Act::LeakyReLU, true, true},    // 240 tiles: 4 blocks
    {{20, 9, 13, 200, 3, 1}, k::Act::LeakyReLU, true, true},    // cout 200: two M passes
    {{5, 6, 7, 3, 3, 1}, k::Act::Sigmoid, true, true},
    {{257, 5, 6, 13, 3, 1}, k::Act::LeakyReLU, true, false},    // three K blocks
    // Stride 2: output (h − 1)/2 + 1; every h, w mod 4 (the patch's last row / column past the
    // image or not), a 1x1 and 2x2 input, several tile blocks and K blocks, cout past 192.
    {{3, 13, 17, 5, 3, 2}, k::Act::LeakyReLU, true, false},
    {{1, 1, 1, 1, 3, 2}, k::Act::None, true, true},
    {{2, 2, 2, 3, 3, 2}, k::Act::ReLU, false, true},
    {{4, 3, 4, 7, 3, 2}, k::Act::LeakyReLU, true, true},
    {{5, 5, 6, 13, 3, 2}, k::Act::Sigmoid, true, true},
    {{8, 2, 79, 16, 3, 2}, k::Act::None, true, false},          // 20 tiles in one row
    {{61, 22, 41, 24, 3, 2}, k::Act::LeakyReLU, true, true},    // 6 x 11 tiles
    {{130, 30, 40, 26, 3, 2}, k::Act::LeakyReLU, true, true},   // 8 x 10 tiles, cin > 128
    {{10, 60, 75, 37, 3, 2}, k::Act::LeakyReLU, true, true},    // 15 x 19 tiles: 5 blocks
    {{20, 17, 26, 200, 3, 2}, k::Act::LeakyReLU, true, true},   // cout 200: two M passes
    {{257, 9, 11, 13, 3, 2}, k::Act::LeakyReLU, true, false},   // three K blocks
    // F(4x4, 3x3): every h, w mod 4 (partial last tile rows / columns), a 1x1 input, one tile
    // row, tile blocks spanning tile rows and several blocks, K blocks, cout past 192.
    {{3, 13, 17, 5, 3, 1}, k::Act::LeakyReLU, true, false, k::WinoTile::k4x4},
    {{1, 1, 1, 1, 3, 1}, k::Act::None, true, true, k::WinoTile::k4x4},
    {{2, 2, 3, 3, 3, 1}, k::Act::ReLU, false, true, k::WinoTile::k4x4},
    {{4, 4, 5, 7, 3, 1}, k::Act::LeakyReLU, true, true, k::WinoTile::k4x4},
    {{5, 6, 7, 13, 3, 1}, k::Act::Sigmoid, true, true, k::WinoTile::k4x4},
    {{8, 3, 80, 16, 3, 1}, k::Act::None, true, false, k::WinoTile::k4x4},        // 20 tiles in one row
    {{61, 22, 41, 24, 3, 1}, k::Act::LeakyReLU, true, true, k::WinoTile::k4x4},  // 6 x 11 tiles
    {{130, 30, 40, 26, 3, 1}, k::Act::LeakyReLU, true, true, k::WinoTile::k4x4}, // 8 x 10, cin > 128
    {{10, 60, 78, 37, 3, 1}, k::Act::LeakyReLU, true, true, k::WinoTile::k4x4},  // 15 x 20: 5 blocks
    {{20, 17, 26, 200, 3, 1}, k::Act::LeakyReLU, true, true, k::WinoTile::k4x4}, // two M passes
    {{257, 9, 11, 13, 3, 1}, k::Act::LeakyReLU, true, false, k::WinoTile::k4x4}, // three K blocks
};

}  // namespace

TEST(Conv2dWinograd, AppliesToThreeByThreeStrideOne) {
  EXPECT_TRUE(k::conv_winograd_applies({4, 8, 8, 4, 3, 1}));
  EXPECT_TRUE(k::conv_winograd_applies({4, 8, 8, 4, 3, 2}));
  EXPECT_FALSE(k::conv_winograd_applies({4, 8, 8, 4, 3, 3}));
  EXPECT_FALSE(k::conv_winograd_applies({4, 8, 8, 4, 1, 1}));
  EXPECT_FALSE(k::conv_winograd_applies({4, 8, 8, 4, 1, 2}));
}

TEST(Conv2dWinograd, WeightTransformIsGgGtInTiles) {
  // One kernel, all ones: G g Gᵀ = (G 1)(G 1)ᵀ with G·[1 1 1] = [1, 1.5, 0.5, 1].
  const k::Conv2dShape s{2, 4, 4, 14, 3, 1};  // cout 14: two tiles, the second with 2 rows
  std::vector<float> w(14 * 2 * 9, 0.0f);
  for (int i = 0; i < 9; ++i) w[(13 * 2 + 1) * 9 + i] = 1.0f;  // co 13, ci 1
  ASSERT_EQ(k::conv_winograd_weight_floats(s), size_t(16 * 24 * 2));
  std::vector<float> p(k::conv_winograd_weight_floats(s), -1);
  k::pack_conv_weight_winograd(s, w.data(), p.data());
  const double gv[4] = {1, 1.5, 0.5, 1};
  for (int xi = 0; xi < 16; ++xi)
    for (int t = 0; t < 2; ++t)
      for (int ci = 0; ci < 2; ++ci)
        for (int i = 0; i < 12; ++i) {
          const int co = 12 * t + i;
          const float want = co == 13 && ci == 1 ? float(gv[xi / 4] * gv[xi % 4]) : 0.0f;
          EXPECT_EQ(p[((xi * 2 + t) * 2 + ci) * 12 + i], want) << xi << " " << co << " " << ci;
        }
}

TEST(Conv2dWinograd, StrideTwoWeightTransformIsGgGtInTiles) {
  // One kernel with distinct taps g(r, c) = 1 + 3r + c: U = G g Gᵀ with G's rows picking
  // g0, g0 + g2, g2, g1, g1 along each axis.
  const k::Conv2dShape s{2, 8, 8, 14, 3, 2};
  std::vector<float> w(14 * 2 * 9, 0.0f);
  for (int i = 0; i < 9; ++i) w[(13 * 2 + 1) * 9 + i] = float(1 + i);  // co 13, ci 1
  ASSERT_EQ(k::conv_winograd_weight_floats(s), size_t(25 * 24 * 2));
  std::vector<float> p(k::conv_winograd_weight_floats(s), -1);
  k::pack_conv_weight_winograd(s, w.data(), p.data());
  const int pick[5][2] = {{0, -1}, {0, 2}, {2, -1}, {1, -1}, {1, -1}};  // taps summed per row of G
  for (int xi = 0; xi < 25; ++xi)
    for (int t = 0; t < 2; ++t)
      for (int ci = 0; ci < 2; ++ci)
        for (int i = 0; i < 12; ++i) {
          const int co = 12 * t + i;
          float want = 0.0f;
          if (co == 13 && ci == 1)
            for (int a : pick[xi / 5])
              for (int bb : pick[xi % 5])
                if (a >= 0 && bb >= 0) want += float(1 + 3 * a + bb);
          EXPECT_EQ(p[((xi * 2 + t) * 2 + ci) * 12 + i], want) << xi << " " << co << " " << ci;
        }
}

TEST(Conv2dWinograd, FourByFourWeightTransformIsGgGtInTiles) {
  // One kernel, all ones: G g Gᵀ = (G 1)(G 1)ᵀ with G·[1 1 1] = [¼, −½, −⅙, 7⁄24, ⅛, 1].
  const k::Conv2dShape s{2, 8, 8, 14, 3, 1};
  const auto f4 = k::WinoTile::k4x4;
  std::vector<float> w(14 * 2 * 9, 0.0f);
  for (int i = 0; i < 9; ++i) w[(13 * 2 + 1) * 9 + i] = 1.0f;  // co 13, ci 1
  ASSERT_EQ(k::conv_winograd_weight_floats(s, f4), size_t(36 * 24 * 2));
  ASSERT_EQ(k::conv_winograd_patch(1, f4), 6);
  std::vector<float> p(k::conv_winograd_weight_floats(s, f4), -1);
  k::pack_conv_weight_winograd(s, w.data(), p.data(), nullptr, f4);
  const double gv[6] = {0.25, -0.5, -1.0 / 6, 7.0 / 24, 0.125, 1};
  for (int xi = 0; xi < 36; ++xi)
    for (int t = 0; t < 2; ++t)
      for (int ci = 0; ci < 2; ++ci)
        for (int i = 0; i < 12; ++i) {
          const int co = 12 * t + i;
          const float want = co == 13 && ci == 1 ? float(gv[xi / 6] * gv[xi % 6]) : 0.0f;
          EXPECT_EQ(p[((xi * 2 + t) * 2 + ci) * 12 + i], want) << xi << " " << co << " " << ci;
        }
  // F(4x4, 3x3) is a stride-1 transform only.
  EXPECT_FALSE(k::conv_winograd_applies({4, 8, 8, 4, 3, 2}, f4));
  EXPECT_TRUE(k::conv_winograd_applies({4, 8, 8, 4, 3, 1}, f4));
}

// The stored U of osmi-convert --winograd-weights is made on the build host and checked bit for
// bit by the loader on the target, so every target must compute the same U bits. Pinned: an
// FNV-1a hash of the U bits of all three transforms for fixed weights, as this x86-64 build
// computes them; the aarch64 and armhf stages run this test under qemu against the same value.
// (It catches a transform that differs by target. The FMA contraction that kernels/CMakeLists.txt
// turns off for the transform moves the double result by about an ulp, which changes the float
// only about once in 10^9 entries, so for that the build flag is the guard, not this pin.)
TEST(Conv2dWinograd, WeightTransformBitsAreTheSameOnEveryTarget) {
  const k::Conv2dShape s1{5, 8, 8, 13, 3, 1}, s2{5, 8, 8, 13, 3, 2};
  // Weights from integers and a power-of-two scale (exact on every target, unlike a float
  // distribution whose arithmetic the compiler may contract): multiples of 2^-23 in (-1, 1).
  std::vector<float> w(size_t(13) * 5 * 9);
  uint64_t state = 31;
  for (float& x : w) {
    state = state * 6364136223846793005ull + 1442695040888963407ull;
    x = static_cast<float>(static_cast<int32_t>(state >> 40) - (1 << 23)) * 0x1p-23f;
  }
  uint64_t h = 1469598103934665603ull;
  auto mix = [&h](const std::vector<float>& v) {
    for (float f : v) {
      uint32_t b;
      std::memcpy(&b, &f, 4);
      for (int i = 0; i < 4; ++i) h = (h ^ ((b >> (8 * i)) & 0xff)) * 1099511628211ull;
    }
  };
  for (const auto& [s, tile] : {std::pair{s1, k::WinoTile::k2x2}, std::pair{s2, k::WinoTile::k2x2},
                                std::pair{s1, k::WinoTile::k4x4}}) {
    std::vector<float> u(k::conv_winograd_weight_floats(s, tile));
    k::pack_conv_weight_winograd(s, w.data(), u.data(), nullptr, tile);
    mix(u);
  }
  EXPECT_EQ(h, 0x866ec1605af8072full) << std::hex << h;
}

TEST(Conv2dWinograd, EveryIsaMatchesReference) {
  for (k::Isa isa : runnable_isas()) {
    IsaGuard guard(isa);
    for (const Case& c : kCases) check(c, nullptr);
  }
}

TEST(Conv2dWinograd, EveryIsaMatchesReferenceThreaded) {
  k::ThreadPool pool({3, 20});
  for (k::Isa isa : runnable_isas()) {
    IsaGuard guard(isa);
    for (const Case& c : kCases) check(c, &pool);
  }
}

TEST(Conv2dWinograd, ResultIsBitIdenticalForAnyThreadCount) {
  // 180 tiles: 3 tile blocks, and 80 tiles: one block, each with its channels split over chunks
  // and its V transformed once by all threads together (shared), over 1 and 2 K blocks; the
  // same tile grids at stride 2 and by F(4x4, 3x3). 1 thread transforms per chunk instead.
  struct Grid {
    k::Conv2dShape s;
    k::WinoTile tile;
  };
  const auto f2 = k::WinoTile::k2x2, f4 = k::WinoTile::k4x4;
  for (const auto& [s, tile] : {Grid{{140, 23, 29, 50, 3, 1}, f2}, Grid{{300, 15, 20, 40, 3, 1}, f2},
                                Grid{{300, 23, 29, 50, 3, 1}, f2},
                                Grid{{140, 45, 57, 50, 3, 2}, f2}, Grid{{300, 30, 40, 40, 3, 2}, f2},
                                Grid{{140, 45, 57, 50, 3, 1}, f4}, Grid{{300, 30, 40, 40, 3, 1}, f4}}) {
  auto x = rnd(size_t(s.cin) * s.h * s.w, 7), w = rnd(size_t(s.cout) * s.cin * 9, 8), b = rnd(s.cout, 9);
  std::vector<float> packed(k::conv_winograd_weight_floats(s, tile));
  k::pack_conv_weight_winograd(s, w.data(), packed.data(), nullptr, tile);
  const size_t yn = size_t(s.cout) * s.out_h() * s.out_w();
  for (k::Isa isa : runnable_isas()) {
    IsaGuard guard(isa);
    std::vector<float> y0(yn), scratch0(k::conv2d_winograd_scratch_floats(s, 1, tile));
    k::conv2d_winograd(s, x.data(), packed.data(), b.data(), nullptr, k::Act::LeakyReLU, 0.1f,
                       y0.data(), scratch0.data(), nullptr, tile);
    for (int threads : {1, 2, 3}) {
      k::ThreadPool pool({threads, 20});
      std::vector<float> y(yn), scratch(k::conv2d_winograd_scratch_floats(s, threads, tile));
      k::conv2d_winograd(s, x.data(), packed.data(), b.data(), nullptr, k::Act::LeakyReLU, 0.1f,
                         y.data(), scratch.data(), &pool, tile);
      EXPECT_EQ(std::memcmp(y.data(), y0.data(), yn * sizeof(float)), 0)
          << k::isa_name(isa) << " threads " << threads << " cin " << s.cin << " stride " << s.stride
          << (tile == f4 ? " F(4x4, 3x3)" : "");
    }
  }
  }
}

TEST(Conv2dWinograd, TransformFromRowTilesEqualsFromRowMajor) {
  const k::Conv2dShape s{7, 1, 1, 29, 3, 1};  // cout 29: a partial third tile
  auto w = rnd(size_t(s.cout) * s.cin * 9, 21);
  std::vector<float> tiles(k::conv_weight_floats(s));
  k::pack_conv_weight(s, w.data(), tiles.data());
  for (k::WinoTile tile : {k::WinoTile::k2x2, k::WinoTile::k4x4}) {
    std::vector<float> a(k::conv_winograd_weight_floats(s, tile), 1.0f), b(a.size(), 2.0f);
    k::pack_conv_weight_winograd(s, w.data(), a.data(), nullptr, tile);
    k::pack_conv_weight_winograd_from_tiles(s, tiles.data(), b.data(), nullptr, tile);
    EXPECT_EQ(std::memcmp(a.data(), b.data(), a.size() * sizeof(float)), 0);
    for (int co : {0, 13, 28})
      EXPECT_TRUE(k::conv_winograd_u_matches(s, w.data(), false, a.data(), co, 6, tile)) << co;
  }
  // A U of the other tile does not pass for this one.
  std::vector<float> u2(k::conv_winograd_weight_floats(s));
  k::pack_conv_weight_winograd(s, w.data(), u2.data());
  u2.resize(k::conv_winograd_weight_floats(s, k::WinoTile::k4x4), 0.0f);
  EXPECT_FALSE(k::conv_winograd_u_matches(s, w.data(), false, u2.data(), 13, 6, k::WinoTile::k4x4));
}

// The session packs U on its pool (start-up time): any thread count and chunking must write the
// serial packer's bits, both packers, including a partial last 12-channel tile.
TEST(Conv2dWinograd, PackingOnAPoolIsBitIdentical) {
  const k::Conv2dShape s{5, 1, 1, 61, 3, 1};  // 6 tiles, the last with 1 channel
  auto w = rnd(size_t(s.cout) * s.cin * 9, 23);
  std::vector<float> tiles(k::conv_weight_floats(s));
  k::pack_conv_weight(s, w.data(), tiles.data());
  std::vector<float> serial(k::conv_winograd_weight_floats(s), 1.0f);
  k::pack_conv_weight_winograd(s, w.data(), serial.data());
  for (int threads : {2, 3, 8}) {
    k::ThreadPool pool({threads, 20});
    std::vector<float> a(serial.size(), 3.0f), b(serial.size(), 4.0f);
    k::pack_conv_weight_winograd(s, w.data(), a.data(), &pool);
    k::pack_conv_weight_winograd_from_tiles(s, tiles.data(), b.data(), &pool);
    EXPECT_EQ(std::memcmp(a.data(), serial.data(), a.size() * sizeof(float)), 0) << threads << " threads";
    EXPECT_EQ(std::memcmp(b.data(), serial.data(), b.size() * sizeof(float)), 0) << threads << " threads";
  }
}
