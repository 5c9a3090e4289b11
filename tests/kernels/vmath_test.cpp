// vmath.h exp/log: max error in ulp over dense sweeps of the domains the kernels use (softmax
// inputs <= 0, log-sum-exp terms and sums), on every ISA this CPU runs. The bounds here are the
// ones vmath.h documents.
//
// References: float results against double libm, double results against long-double libm.
// glibc's double exp/log err by < 1 ulp of double, 2^-29 of a float ulp, so a double reference
// measures a float kernel's error to about 1e-9 ulp: as exact as long double for this purpose,
// and on aarch64, whose long double is IEEE quad in software (slow under qemu: 35 s a test), far
// cheaper. Where long double is that software quad, the double sweeps take a quarter of the
// points (250,001 and 25,001 instead of 1,000,003 and 100,003, still thousands per binade); x86's
// 80-bit long double runs them in full. On armhf long double is double, so there the double
// kernels are measured to within the libm reference's own ~0.5 ulp (the bounds leave room).
#include <gtest/gtest.h>

#include "isa_param.h"

#include <cfloat>
#include <cmath>
#include <cstdio>
#include <limits>
#include <type_traits>
#include <vector>

#include "osmi/kernels/dispatch.h"
#include "osmi/kernels/vmath.h"

namespace k = osmi::kernels;

namespace {


// The reference type for results of type T: see the header comment.
template <typename T>
using Ref = std::conditional_t<std::is_same_v<T, float>, double, long double>;

// Points for a sweep of n: a quarter (odd, so the array tail path still runs) where the double
// reference is software quad.
constexpr bool kSoftQuad = LDBL_MANT_DIG > 64;
template <typename T>
int points(int n) {
  return std::is_same_v<T, double> && kSoftQuad ? n / 4 | 1 : n;
}

// Error of y against the exact value r, in units of the spacing of T at r.
template <typename T>
double ulp_error(T y, Ref<T> r) {
  const T rt = static_cast<T>(r);
  const T next = std::nextafter(std::fabs(rt), std::numeric_limits<T>::infinity());
  const Ref<T> ulp = static_cast<Ref<T>>(next) - std::fabs(rt);
  return static_cast<double>(std::fabs(static_cast<Ref<T>>(y) - r) / ulp);
}

template <typename T>
std::vector<T> sweep(T lo, T hi, int n) {
  n = points<T>(n);
  std::vector<T> x(n);
  for (int i = 0; i < n; ++i) x[i] = lo + (hi - lo) * static_cast<T>(i) / static_cast<T>(n - 1);
  return x;
}

template <typename T>
std::vector<T> geometric(T lo, T hi, int n) {
  n = points<T>(n);
  std::vector<T> x(n);
  for (int i = 0; i < n; ++i)
    x[i] = static_cast<T>(std::exp(std::log(static_cast<Ref<T>>(lo)) +
                                   std::log(static_cast<Ref<T>>(hi) / lo) * i / (n - 1)));
  return x;
}

template <typename T, typename F>
double max_ulp(const std::vector<T>& x, F fn, bool is_exp) {
  std::vector<T> y(x.size());
  fn(x.size(), x.data(), y.data());
  double worst = 0;
  for (size_t i = 0; i < x.size(); ++i) {
    const Ref<T> xi = x[i];
    const Ref<T> r = is_exp ? std::exp(xi) : std::log(xi);
    worst = std::max(worst, ulp_error<T>(y[i], r));
  }
  // Printed so the measured numbers behind vmath.h's documented bounds stay visible.
  std::printf("  %s%zu [%g, %g]: max %.3f ulp\n", is_exp ? "exp" : "log", sizeof(T) * 8,
              static_cast<double>(x.front()), static_cast<double>(x.back()), worst);
  return worst;
}

class Vmath : public osmi::test::IsaParamTest {};

}  // namespace

TEST_P(Vmath, ExpF32WithinOneAndHalfUlp) {
  // 1,000,003 points (odd count: the tail path of the array function runs too).
  const double neg = max_ulp(sweep<float>(-87.3f, 0.0f, 1000003), k::vexp_f32, true);
  const double pos = max_ulp(sweep<float>(0.0f, 88.0f, 100003), k::vexp_f32, true);
  const double small = max_ulp(sweep<float>(-1.0f, 1.0f, 100003), k::vexp_f32, true);
  EXPECT_LE(neg, 1.5);
  EXPECT_LE(pos, 1.5);
  EXPECT_LE(small, 1.5);
}

TEST_P(Vmath, ExpF64WithinOneAndHalfUlp) {
  const double neg = max_ulp(sweep<double>(-708.0, 0.0, 1000003), k::vexp_f64, true);
  const double pos = max_ulp(sweep<double>(0.0, 709.0, 100003), k::vexp_f64, true);
  const double small = max_ulp(sweep<double>(-1.0, 1.0, 100003), k::vexp_f64, true);
  EXPECT_LE(neg, 1.5);
  EXPECT_LE(pos, 1.5);
  EXPECT_LE(small, 1.5);
}

TEST_P(Vmath, LogF32WithinTwoAndHalfUlp) {
  EXPECT_LE(max_ulp(geometric<float>(9.5367e-7f, 1048576.0f, 1000003), k::vlog_f32, false), 2.5);
  EXPECT_LE(max_ulp(sweep<float>(1.0f, 1e4f, 1000003), k::vlog_f32, false), 2.5);
  EXPECT_LE(max_ulp(sweep<float>(0.5f, 2.0f, 100003), k::vlog_f32, false), 2.5);
}

TEST_P(Vmath, LogF64WithinTwoAndHalfUlp) {
  EXPECT_LE(max_ulp(geometric<double>(9.5367431640625e-7, 1048576.0, 1000003), k::vlog_f64, false),
            2.5);
  EXPECT_LE(max_ulp(sweep<double>(1.0, 1e4, 1000003), k::vlog_f64, false), 2.5);
  EXPECT_LE(max_ulp(sweep<double>(0.5, 2.0, 100003), k::vlog_f64, false), 2.5);
}

TEST_P(Vmath, EdgeValues) {
  const float inf = std::numeric_limits<float>::infinity(), nan = std::nanf("");
  std::vector<float> x = {-inf, -1000.0f, -87.5f, 0.0f, 100.0f, inf, nan, -0.0f,
                          1e-40f /* subnormal */, -1.0f, 1.0f, 0.0f, 0.0f, 0.0f, 0.0f, 0.0f, 0.0f};
  std::vector<float> y(x.size());
  k::vexp_f32(x.size(), x.data(), y.data());
  EXPECT_EQ(y[0], 0.0f);
  EXPECT_EQ(y[1], 0.0f);
  EXPECT_EQ(y[2], 0.0f);  // true value 1e-38 is subnormal: flushed, as documented
  EXPECT_EQ(y[3], 1.0f);
  EXPECT_EQ(y[4], inf);
  EXPECT_EQ(y[5], inf);
  EXPECT_TRUE(std::isnan(y[6]));
  k::vlog_f32(x.size(), x.data(), y.data());
  EXPECT_TRUE(std::isnan(y[0]));
  EXPECT_EQ(y[3], -inf);
  EXPECT_EQ(y[5], inf);
  EXPECT_TRUE(std::isnan(y[6]));
  EXPECT_EQ(y[7], -inf);
  EXPECT_NEAR(y[8], std::log(1e-40), 1e-5);
  EXPECT_TRUE(std::isnan(y[9]));
  EXPECT_EQ(y[10], 0.0f);
  const double dinf = std::numeric_limits<double>::infinity();
  std::vector<double> xd = {-dinf, -800.0, 0.0, 800.0, dinf, std::nan(""), 1e-310, 1.0, -2.0};
  std::vector<double> yd(xd.size());
  k::vexp_f64(xd.size(), xd.data(), yd.data());
  EXPECT_EQ(yd[0], 0.0);
  EXPECT_EQ(yd[1], 0.0);
  EXPECT_EQ(yd[2], 1.0);
  EXPECT_EQ(yd[3], dinf);
  EXPECT_EQ(yd[4], dinf);
  EXPECT_TRUE(std::isnan(yd[5]));
  k::vlog_f64(xd.size(), xd.data(), yd.data());
  EXPECT_TRUE(std::isnan(yd[0]));
  EXPECT_EQ(yd[2], -dinf);
  EXPECT_EQ(yd[4], dinf);
  EXPECT_TRUE(std::isnan(yd[5]));
  EXPECT_NEAR(yd[6], std::log(1e-310), 1e-12);
  EXPECT_EQ(yd[7], 0.0);
  EXPECT_TRUE(std::isnan(yd[8]));
}

INSTANTIATE_TEST_SUITE_P(Isa, Vmath, ::testing::ValuesIn(osmi::test::supported_isas()),
                         osmi::test::isa_param_name);
