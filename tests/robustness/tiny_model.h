// The committed tiny checkpoint (tests/data/e2e_tiny) converted once per test binary into a temp
// .osmi file, for the robustness tests that need a real converted model.
#pragma once
#include <gtest/gtest.h>
#include <unistd.h>

#include <string>

#include "convert.h"

namespace osmi::test {

inline const std::string& tiny_model_path() {
  static const std::string path = [] {
    const std::string out =
        ::testing::TempDir() + "/osmi_robustness_" + std::to_string(getpid()) + ".osmi";
    osmi::convert::ConvertOptions co;
    co.weights = OSMI_TEST_DATA "/e2e_tiny/checkpoint.safetensors";
    co.output = out;
    osmi::convert::ConvertSummary sum;
    const Status s = osmi::convert::convert(co, &sum);
    if (!s.ok()) ADD_FAILURE() << "converting the tiny checkpoint: " << s.message();
    return out;
  }();
  return path;
}

}  // namespace osmi::test
