// Log-domain Sinkhorn (spec §11) on problems with closed-form answers and on the schedule rules
// (check on every 10th iteration from it = 0; `iterations` counts iterations run).
#include <gtest/gtest.h>

#include <cmath>
#include <random>
#include <vector>

#include "osmi/kernels/reference.h"

namespace k = osmi::kernels;

namespace {

k::SinkhornResult solve_points(const std::vector<double>& src, const std::vector<double>& dst,
                               double reg, int max_iter, double tol) {
  const int n1 = static_cast<int>(src.size() / 2), n2 = static_cast<int>(dst.size() / 2);
  std::vector<double> scratch(k::sinkhorn_points_scratch_doubles(n1, n2));
  return k::sinkhorn_points_ref(n1, src.data(), n2, dst.data(), reg, max_iter, tol,
                                scratch.data());
}

std::vector<double> random_points(int n, uint32_t seed) {
  std::mt19937 rng(seed);
  std::uniform_real_distribution<double> d(0.0, 1.0);
  std::vector<double> p(2 * n);
  for (auto& v : p) v = d(rng);
  return p;
}

}  // namespace

TEST(SinkhornRef, IdenticalWellSeparatedPointSetsCostNearlyZero) {
  // Points >= 0.3 apart: off-diagonal plan mass ~ exp(-0.3 / 0.01) ~ 1e-13.
  const std::vector<double> pts = {0.1, 0.1, 0.5, 0.1, 0.9, 0.1, 0.1, 0.6, 0.6, 0.7};
  const auto r = solve_points(pts, pts, 0.01, 1000, 1e-9);
  EXPECT_LT(r.cost, 1e-10);
  EXPECT_GE(r.cost, 0.0);
  EXPECT_LT(r.marginal_error, 1e-9);
  EXPECT_EQ(r.iterations % 10, 1);  // it stopped at a check (it % 10 == 0), counting it + 1
}

TEST(SinkhornRef, OneSourcePointSendsMassToEveryTargetByItsWeight) {
  // a = [1]: the only feasible plan is P_1j = b_j, so L = mean_j C_1j, reached at it = 0.
  const std::vector<double> src = {0.2, 0.3};
  const auto dst = random_points(7, 3);
  double expected = 0;
  for (int j = 0; j < 7; ++j) expected += std::hypot(dst[2 * j] - 0.2, dst[2 * j + 1] - 0.3) / 7;
  const auto r = solve_points(src, dst, 0.01, 1000, 1e-9);
  EXPECT_NEAR(r.cost, expected, 1e-14);
  EXPECT_EQ(r.iterations, 1);
  const auto t = solve_points(dst, src, 0.01, 1000, 1e-9);  // N x 1: P_i1 = a_i
  EXPECT_NEAR(t.cost, expected, 1e-14);
  EXPECT_EQ(t.iterations, 1);
}

TEST(SinkhornRef, TwoByTwoSymmetricProblemMatchesTheGibbsKernelClosedForm) {
  // C = [[0,1],[1,0]], uniform marginals: P = K / sum(K) with K = exp(-C/eps), so
  // L = exp(-1/eps) / (1 + exp(-1/eps)).
  const std::vector<double> pts = {0.0, 0.0, 1.0, 0.0};
  for (double eps : {0.25, 0.5, 2.0}) {
    const auto r = solve_points(pts, pts, eps, 1000, 1e-12);
    const double z = std::exp(-1.0 / eps);
    EXPECT_NEAR(r.cost, z / (1 + z), 1e-14) << "eps " << eps;
  }
}

TEST(SinkhornRef, GeneralCostMatrixAndWeightsMatchTheMarginals) {
  const int n1 = 4, n2 = 3;
  const std::vector<double> a = {0.1, 0.2, 0.3, 0.4}, b = {0.5, 0.25, 0.25};
  const std::vector<double> cost = {0.1, 0.5, 0.9, 0.3, 0.2, 0.7, 0.8, 0.6, 0.1, 0.4, 0.4, 0.4};
  std::vector<double> scratch(k::sinkhorn_scratch_doubles(n1, n2));
  const auto r = k::sinkhorn_log_ref(n1, n2, a.data(), b.data(), cost.data(), 0.1, 5000, 1e-13,
                                     scratch.data());
  EXPECT_LT(r.marginal_error, 1e-13);
  EXPECT_LT(r.iterations, 5000);
  // Rows are exact after each row update; the final column marginal is within tol, so the cost
  // is a convex combination of the cost entries.
  EXPECT_GT(r.cost, 0.1);
  EXPECT_LT(r.cost, 0.9);
}

TEST(SinkhornRef, ChecksOnlyEveryTenthIterationStartingAtZero) {
  const auto src = random_points(10, 21), dst = random_points(10, 22);
  // tol 0 never stops: all max_iter iterations run.
  const auto full = solve_points(src, dst, 0.01, 25, 0.0);
  EXPECT_EQ(full.iterations, 25);
  // The last check of a 25-iteration run is at it = 20; a 21-iteration run checks there too.
  const auto at20 = solve_points(src, dst, 0.01, 21, 0.0);
  EXPECT_EQ(full.marginal_error, at20.marginal_error);
  EXPECT_NE(full.cost, at20.cost);  // but four more iterations changed the plan
  // A huge tolerance stops at the very first check.
  const auto first = solve_points(src, dst, 0.01, 1000, 10.0);
  EXPECT_EQ(first.iterations, 1);
  // A tolerance between the errors at it = 0 and it = 10 stops at it = 10.
  const auto one = solve_points(src, dst, 0.01, 1, 0.0);
  const auto eleven = solve_points(src, dst, 0.01, 11, 0.0);
  ASSERT_LT(eleven.marginal_error, one.marginal_error);
  const auto mid = solve_points(src, dst, 0.01, 1000,
                                0.5 * (one.marginal_error + eleven.marginal_error));
  EXPECT_EQ(mid.iterations, 11);
  EXPECT_EQ(mid.cost, eleven.cost);
}

TEST(SinkhornRef, MalformedProblemsGiveNanNotACrash) {
  const std::vector<double> pts = {0, 0};
  std::vector<double> scratch(16);
  EXPECT_TRUE(std::isnan(k::sinkhorn_points_ref(0, pts.data(), 1, pts.data(), 0.01, 10, 1e-9,
                                                scratch.data()).cost));
  EXPECT_TRUE(std::isnan(k::sinkhorn_points_ref(1, pts.data(), 1, pts.data(), 0.0, 10, 1e-9,
                                                scratch.data()).cost));
  EXPECT_TRUE(std::isnan(k::sinkhorn_points_ref(1, pts.data(), 1, pts.data(), 0.01, -1, 1e-9,
                                                scratch.data()).cost));
}
