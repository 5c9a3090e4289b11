// Parameterised kernel tests over every ISA this CPU can run: each test case forces its ISA with
// kernels::set_isa and restores the previous one afterwards (so an OSMI_ISA override stays in force).
#pragma once
#include <gtest/gtest.h>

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

}  // namespace osmi::test
