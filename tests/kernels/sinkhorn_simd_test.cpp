// Vectorised Sinkhorn (sinkhorn.h) against sinkhorn_log_ref on every ISA this CPU runs.
// Tolerances: float64 |dL| <= 1e-12 * L (the only differences are vmath's <= 2.5 ulp exp/log and
// lane-order sums, and the fixed-point iteration does not amplify them: measured ~1e-14), the
// same iteration count, and the marginal error to 1e-6 relative (it is a difference of O(1)
// sums, so its own relative error is larger) plus 1e-13 absolute (see expect_match). The 10x10
// problems at reg >= 0.01 run the scaling (Sinkhorn-Knopp) form, so these tests also show it
// equals the log-domain reference to rounding. float32: |dL| <= 1e-4 (spec §11).
#include <gtest/gtest.h>

#include "isa_param.h"

#include <cmath>
#include <limits>
#include <random>
#include <vector>

#include "osmi/kernels/dispatch.h"
#include "osmi/kernels/reference.h"
#include "osmi/kernels/sinkhorn.h"

namespace k = osmi::kernels;

namespace {

struct Problem {
  int n1, n2;
  std::vector<double> a, b, cost;
};

// Uniform weights and Euclidean cost between random points, as the PML loss forms them; with
// `dup` > 0 the first dup targets copy sources, which makes some problems converge early.
Problem random_problem(int n1, int n2, uint32_t seed, int dup = 0) {
  std::mt19937 rng(seed);
  std::uniform_real_distribution<double> u(0.0, 1.0);
  std::vector<double> src(2 * n1), dst(2 * n2);
  for (auto& v : src) v = u(rng);
  for (auto& v : dst) v = u(rng);
  for (int j = 0; j < std::min({dup, n1, n2}); ++j) dst[2 * j] = src[2 * j], dst[2 * j + 1] = src[2 * j + 1];
  Problem p{n1, n2, std::vector<double>(n1, 1.0 / n1), std::vector<double>(n2, 1.0 / n2),
            std::vector<double>(static_cast<size_t>(n1) * n2)};
  for (int i = 0; i < n1; ++i)
    for (int j = 0; j < n2; ++j)
      p.cost[static_cast<size_t>(i) * n2 + j] =
          std::hypot(src[2 * i] - dst[2 * j], src[2 * i + 1] - dst[2 * j + 1]);
  return p;
}

k::SinkhornResult ref(const Problem& p, double reg, int max_iter = 1000, double tol = 1e-9) {
  std::vector<double> s(k::sinkhorn_scratch_doubles(p.n1, p.n2));
  return k::sinkhorn_log_ref(p.n1, p.n2, p.a.data(), p.b.data(), p.cost.data(), reg, max_iter,
                             tol, s.data());
}

k::SinkhornResult simd(const Problem& p, double reg, int max_iter = 1000, double tol = 1e-9) {
  std::vector<double> s(k::sinkhorn_log_scratch_doubles(p.n1, p.n2));
  return k::sinkhorn_log(p.n1, p.n2, p.a.data(), p.b.data(), p.cost.data(), reg, max_iter, tol,
                         s.data());
}

void expect_match(const k::SinkhornResult& r, const k::SinkhornResult& s) {
  EXPECT_NEAR(s.cost, r.cost, 1e-12 * std::fabs(r.cost) + 1e-300);
  EXPECT_EQ(s.iterations, r.iterations);
  // The absolute term is the reference's own rounding floor: it rounds each exp argument
  // M~ + f + g at magnitude |M~| <= 600, i.e. up to 600 * 2^-53 ~ 7e-14 relative per plan entry,
  // so an exact marginal error of 0 can come out as ~1e-14 there (1xn and nx1 problems).
  EXPECT_NEAR(s.marginal_error, r.marginal_error, 1e-6 * r.marginal_error + 1e-13);
}


class SinkhornSimd : public osmi::test::IsaParamTest {};

}  // namespace

TEST_P(SinkhornSimd, F64MatchesReferenceOnRandomTenByTen) {
  double worst = 0;
  for (uint32_t seed = 0; seed < 40; ++seed) {
    const Problem p = random_problem(10, 10, seed);
    const auto r = ref(p, 0.01), s = simd(p, 0.01);
    expect_match(r, s);
    worst = std::max(worst, std::fabs(s.cost - r.cost) / r.cost);
  }
  std::printf("  max |dL|/L over 40 problems: %.3g\n", worst);
}

TEST_P(SinkhornSimd, F64MatchesReferenceOnOtherShapesAndEarlyStops) {
  const int shapes[][2] = {{1, 7}, {7, 1}, {3, 17}, {17, 3}, {33, 20}, {10, 5}, {16, 16}, {2, 2}};
  for (const auto& sh : shapes)
    // reg 0.002: min M~ < -600, so the per-element log-domain form runs instead of the Gibbs one.
    for (double reg : {0.002, 0.01, 0.1, 1.0}) {
      const Problem p = random_problem(sh[0], sh[1], 100 + sh[0] * 7 + sh[1], 1);
      SCOPED_TRACE(testing::Message() << sh[0] << "x" << sh[1] << " reg " << reg);
      expect_match(ref(p, reg), simd(p, reg));
    }
  // reg 1: converges in a few checks, so the it % 10 schedule and `iterations` are exercised.
  const Problem p = random_problem(10, 10, 5);
  EXPECT_LT(ref(p, 1.0).iterations, 1000);
  EXPECT_EQ(simd(p, 1.0).iterations, ref(p, 1.0).iterations);
}

TEST_P(SinkhornSimd, F64EdgeCases) {
  const Problem p = random_problem(4, 6, 9);
  expect_match(ref(p, 0.01, 0), simd(p, 0.01, 0));  // max_iter 0: no check, initial plan
  expect_match(ref(p, 0.01, 1), simd(p, 0.01, 1));
  EXPECT_TRUE(std::isnan(simd(p, 0.0).cost));
  EXPECT_TRUE(std::isnan(simd(p, 0.01, -1).cost));
  // A NaN cost makes the loss NaN (never a finite number): the scaling form's range guard does
  // not see NaNs, but they reach every scaling and the returned cost.
  Problem bad = random_problem(10, 10, 11);
  bad.cost[37] = std::numeric_limits<double>::quiet_NaN();
  EXPECT_TRUE(std::isnan(ref(bad, 0.01).cost));
  EXPECT_TRUE(std::isnan(simd(bad, 0.01).cost));
  std::vector<double> bs(k::sinkhorn_log_batch_scratch_doubles(10, 10));
  k::SinkhornResult br;
  k::sinkhorn_log_batch(1, 10, 10, bad.a.data(), bad.b.data(), bad.cost.data(), 0.01, 1000, 1e-9,
                        &br, bs.data());
  EXPECT_TRUE(std::isnan(br.cost));
  // Point-set form against sinkhorn_points_ref.
  std::vector<double> src = {0.1, 0.2, 0.5, 0.5, 0.9, 0.3}, dst = {0.2, 0.2, 0.4, 0.6};
  std::vector<double> s1(k::sinkhorn_points_scratch_doubles(3, 2));
  std::vector<double> s2(k::sinkhorn_points_scratch_doubles_simd(3, 2));
  expect_match(k::sinkhorn_points_ref(3, src.data(), 2, dst.data(), 0.01, 1000, 1e-9, s1.data()),
               k::sinkhorn_points(3, src.data(), 2, dst.data(), 0.01, 1000, 1e-9, s2.data()));
}

// A cost pattern of -3, 0 and 3 (M~ spans 600 at reg 0.01, so K is usable and the scaling form
// is tried) with weights 1..6 and 6..1: the plain scalings overflow (a plain Knopp loop returns
// NaN here; POT's sinkhorn_log gives -2.00002), and the range guard must hand the problem to
// the log-domain form, single and batched.
TEST_P(SinkhornSimd, F64ScalingFormFallsBackWhenScalingsLeaveTheRange) {
  const double pattern[36] = {-3, 0, 0,  -3, 0,  3,  3,  0,  3,  3, 3, -3, -3, -3, -3, 3,  3,  -3,
                              0,  3, 0,  0,  3,  3,  -3, -3, 3,  0, -3, 3, 3,  -3, 3,  0, 0, -3};
  Problem p{6, 6, {}, {}, {}};
  for (int i = 0; i < 6; ++i) p.a.push_back((i + 1) / 21.0), p.b.push_back((6 - i) / 21.0);
  for (double c : pattern) p.cost.push_back(std::min(c, 2.999));
  const auto r = ref(p, 0.01);
  ASSERT_TRUE(std::isfinite(r.cost));
  EXPECT_NEAR(r.cost, -2.00002, 1e-5);
  expect_match(r, simd(p, 0.01));
  // Rows of cost -5.9 and +5.9: M~ spans 1180, beyond the Gibbs form's range bound, so the
  // per-element form must run (a bound on min M~ alone let the Gibbs form drop e^-20 terms).
  Problem w = random_problem(6, 6, 77);
  for (int j = 0; j < 6; ++j) w.cost[j] = -5.9, w.cost[6 + j] = 5.9;
  expect_match(ref(w, 0.01), simd(w, 0.01));
  // A zero weight (log a = -inf in the reference) also leaves the range.
  Problem z = random_problem(5, 7, 78);
  z.a = {0.0, 0.25, 0.25, 0.25, 0.25};
  expect_match(ref(z, 0.01), simd(z, 0.01));
  // Batched: the overflowing problem shares a group with ordinary ones.
  std::vector<Problem> ps = {random_problem(6, 6, 79), p, random_problem(6, 6, 80)};
  std::vector<double> a, b, c;
  for (const auto& q : ps) {
    a.insert(a.end(), q.a.begin(), q.a.end());
    b.insert(b.end(), q.b.begin(), q.b.end());
    c.insert(c.end(), q.cost.begin(), q.cost.end());
  }
  std::vector<double> s(k::sinkhorn_log_batch_scratch_doubles(6, 6));
  std::vector<k::SinkhornResult> out(3);
  k::sinkhorn_log_batch(3, 6, 6, a.data(), b.data(), c.data(), 0.01, 1000, 1e-9, out.data(), s.data());
  for (int q = 0; q < 3; ++q) {
    SCOPED_TRACE(testing::Message() << "batched problem " << q);
    expect_match(ref(ps[q], 0.01), out[q]);
  }
}

TEST_P(SinkhornSimd, F32WithinSpecToleranceOfF64Reference) {
  double worst = 0;
  for (uint32_t seed = 0; seed < 20; ++seed)
    for (int n : {3, 10, 21}) {
      const Problem p = random_problem(n, 10, seed * 31 + n);
      std::vector<float> a(p.a.begin(), p.a.end()), b(p.b.begin(), p.b.end()),
          c(p.cost.begin(), p.cost.end());
      std::vector<float> s(k::sinkhorn_log_f32_scratch_floats(n, 10));
      const auto r = ref(p, 0.01);
      const auto f = k::sinkhorn_log_f32(n, 10, a.data(), b.data(), c.data(), 0.01f, 1000, 1e-9f,
                                         s.data());
      EXPECT_NEAR(f.cost, r.cost, 1e-4);
      worst = std::max(worst, std::fabs(f.cost - r.cost));
    }
  std::printf("  float32: max |dL| = %.3g\n", worst);
}

TEST_P(SinkhornSimd, BatchMatchesReferencePerProblem) {
  // 13 problems: one full group of 8 and a partial one on AVX-512 (3 x 4 + 1 on AVX2). Every
  // third problem has coincident points and reg 0.05 lets some stop before max_iter, so lanes of
  // one group stop at different checks.
  for (double reg : {0.002, 0.01, 0.05}) {
    const int count = 13, n1 = 10, n2 = 10;
    std::vector<double> a, b, c;
    std::vector<Problem> ps;
    for (int q = 0; q < count; ++q) {
      ps.push_back(random_problem(n1, n2, 1000 + q, q % 3 == 0 ? 10 : 0));
      a.insert(a.end(), ps.back().a.begin(), ps.back().a.end());
      b.insert(b.end(), ps.back().b.begin(), ps.back().b.end());
      c.insert(c.end(), ps.back().cost.begin(), ps.back().cost.end());
    }
    std::vector<double> s(k::sinkhorn_log_batch_scratch_doubles(n1, n2));
    std::vector<k::SinkhornResult> out(count);
    k::sinkhorn_log_batch(count, n1, n2, a.data(), b.data(), c.data(), reg, 1000, 1e-9,
                          out.data(), s.data());
    std::vector<int> iters;
    for (int q = 0; q < count; ++q) {
      SCOPED_TRACE(testing::Message() << "problem " << q << " reg " << reg);
      const auto r = ref(ps[q], reg);
      expect_match(r, out[q]);
      iters.push_back(r.iterations);
    }
    if (reg == 0.05) {  // the schedule test is only meaningful if stops differ within a group
      EXPECT_NE(*std::min_element(iters.begin(), iters.end()),
                *std::max_element(iters.begin(), iters.end()));
    }
  }
}

INSTANTIATE_TEST_SUITE_P(Isa, SinkhornSimd, ::testing::ValuesIn(osmi::test::supported_isas()),
                         osmi::test::isa_param_name);

// Spec §11: GT rows padded with -1 are dropped before PML; the rest keep their order, and the
// cost is then that of the valid rows alone (independent of where the padding sat).
TEST(SinkhornPadding, CompactsValidGtVerticesInOrderAndDropsNegativeRows) {
  std::vector<double> xy = {0.1, 0.2, -1, -1, 0.0, 1.0, 0.5, -0.25, -1, -1, 0.7, 0.3,
                            std::numeric_limits<double>::quiet_NaN(), 0.4};
  EXPECT_EQ(k::compact_valid_gt_vertices(7, xy.data()), 3);
  const std::vector<double> want = {0.1, 0.2, 0.0, 1.0, 0.7, 0.3};
  EXPECT_EQ(std::vector<double>(xy.begin(), xy.begin() + 6), want);
  std::vector<double> all_pad = {-1, -1, -1, -1};
  EXPECT_EQ(k::compact_valid_gt_vertices(2, all_pad.data()), 0);

  std::mt19937 rng(11);
  std::uniform_real_distribution<double> u(0.0, 1.0);
  std::vector<double> src(20), valid(12);
  for (double& v : src) v = u(rng);
  for (double& v : valid) v = u(rng);
  std::vector<double> padded = {-1, -1};
  padded.insert(padded.end(), valid.begin(), valid.begin() + 6);
  padded.insert(padded.end(), {-1, -1, -1, -1});
  padded.insert(padded.end(), valid.begin() + 6, valid.end());
  const int n = k::compact_valid_gt_vertices(static_cast<int>(padded.size() / 2), padded.data());
  ASSERT_EQ(n, 6);
  std::vector<double> s1(k::sinkhorn_points_scratch_doubles_simd(10, 6)), s2(s1.size());
  const auto a = k::sinkhorn_points(10, src.data(), 6, valid.data(), 0.01, 1000, 1e-9, s1.data());
  const auto b = k::sinkhorn_points(10, src.data(), n, padded.data(), 0.01, 1000, 1e-9, s2.data());
  EXPECT_EQ(a.cost, b.cost);
  EXPECT_EQ(a.iterations, b.iterations);
}
