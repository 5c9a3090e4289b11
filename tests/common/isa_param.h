// Parameterised kernel tests over every ISA this CPU can run: each test case forces its ISA with
// kernels::set_isa and restores the previous one afterwards (so an OSMI_ISA override stays in force).
#pragma once
#include <gtest/gtest.h>

#include <ostream>
#include <string>
#include <vector>

#include "osmi/kernels/dispatch.h"

namespace osmi::test {

inline std::vector<kernels::Isa> supported_isas() {
  std::vector<kernels::Isa> out;
  for (kernels::Isa i : {kernels::Isa::Scalar, kernels::Isa::Avx2, kernels::Isa::Avx512, kernels::Isa::Neon})
    if (kernels::isa_supported(i)) out.push_back(i);
  return out;
}

// Forces `isa` for a scope (a test body looping over supported_isas()), restoring the previous one.
struct IsaGuard {
  explicit IsaGuard(kernels::Isa isa) : saved(kernels::active_isa()) { EXPECT_TRUE(kernels::set_isa(isa)); }
  ~IsaGuard() { kernels::set_isa(saved); }
  IsaGuard(const IsaGuard&) = delete;
  IsaGuard& operator=(const IsaGuard&) = delete;
  kernels::Isa saved;
};

inline std::string isa_param_name(const ::testing::TestParamInfo<kernels::Isa>& info) {
  return kernels::isa_name(info.param);
}

class IsaParamTest : public ::testing::TestWithParam<kernels::Isa> {
 protected:
  void SetUp() override {
    prev_ = kernels::active_isa();
    ASSERT_TRUE(kernels::set_isa(GetParam()));
  }
  void TearDown() override { kernels::set_isa(prev_); }
  kernels::Isa prev_ = kernels::Isa::Scalar;
};

// An ISA plus a set of optional aarch64 extensions (dispatch.h: kArmDotProd, ...), for kernels
// with extension-specific paths. Every supported ISA with no extension, and on an ARM CPU that
// reports some, Neon with all of them: so a qemu run with -cpu max covers SDOT and its NEON
// fallback, and -cpu cortex-a53 only the fallback.
struct IsaVariant {
  kernels::Isa isa;
  unsigned arm = 0;
};

// gtest prints a parameter into the ctest name; without this it would be a byte dump.
inline void PrintTo(const IsaVariant& v, std::ostream* os) {
  char buf[32];
  kernels::format_arm_features(v.arm, buf, sizeof buf);
  *os << kernels::isa_name(v.isa) << " arm " << buf;
}

inline std::vector<IsaVariant> supported_isa_variants() {
  std::vector<IsaVariant> out;
  for (kernels::Isa i : supported_isas()) out.push_back({i, 0});
  if (kernels::isa_supported(kernels::Isa::Neon) && kernels::arm_features_detected())
    out.push_back({kernels::Isa::Neon, kernels::arm_features_detected()});
  return out;
}

inline std::string isa_variant_name(const ::testing::TestParamInfo<IsaVariant>& info) {
  std::string s = kernels::isa_name(info.param.isa);
  if (info.param.arm) {
    char buf[32];
    kernels::format_arm_features(info.param.arm, buf, sizeof buf);
    for (char* c = buf; *c; ++c)
      if (*c == ',') *c = '_';
    s += std::string("_") + buf;
  }
  return s;
}

class IsaVariantTest : public ::testing::TestWithParam<IsaVariant> {
 protected:
  void SetUp() override {
    prev_ = kernels::active_isa();
    prev_arm_ = kernels::arm_features_active();
    ASSERT_TRUE(kernels::set_isa(GetParam().isa));
    ASSERT_TRUE(kernels::set_arm_features(GetParam().arm));
  }
  void TearDown() override {
    kernels::set_isa(prev_);
    kernels::set_arm_features(prev_arm_);
  }
  kernels::Isa prev_ = kernels::Isa::Scalar;
  unsigned prev_arm_ = 0;
};

}  // namespace osmi::test
