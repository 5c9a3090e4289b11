// Damaged inputs never crash the converter: random truncations and byte flips of a checkpoint,
// and random edits of a config, each end in a Status (an error names the problem in one line).
#include <gtest/gtest.h>

#include <cstring>
#include <fstream>
#include <random>

#include "convert.h"
#include "graph/config.h"
#include "test_util.h"

namespace osmi::convert {
namespace {

TEST(Robustness, DamagedCheckpointsAreCleanErrors) {
  const graph::ModelConfig c = testing::load_named_config("tiny");
  const std::string dir = testing::temp_dir("fuzz");
  const std::string good = dir + "/good.safetensors";
  ASSERT_TRUE(st::write_file(good, testing::random_checkpoint(c, 4, true), testing::config_metadata(c)).ok());
  std::ifstream in(good, std::ios::binary);
  const std::vector<char> bytes((std::istreambuf_iterator<char>(in)), std::istreambuf_iterator<char>());
  uint64_t header_len = 0;
  std::memcpy(&header_len, bytes.data(), 8);
  std::mt19937 rng(77);
  int errors = 0;
  for (int trial = 0; trial < 60; ++trial) {
    std::vector<char> b = bytes;
    if (trial % 3 == 0) {
      b.resize(rng() % b.size());  // truncation anywhere
    } else {
      // Flip bytes in the header (JSON structure, offsets, shapes, the metadata config) or in data.
      const size_t span = trial % 3 == 1 ? 8 + header_len : b.size();
      for (int k = 0; k < 4; ++k) b[rng() % span] ^= static_cast<char>(1 + rng() % 255);
    }
    const std::string path = dir + "/damaged.safetensors";
    std::ofstream(path, std::ios::binary).write(b.data(), static_cast<std::streamsize>(b.size()));
    ConvertOptions o;
    o.weights = path;
    o.output = dir + "/out.osmi";
    ConvertSummary sum;
    Status s = convert(o, &sum);
    if (!s.ok()) {
      ++errors;
      EXPECT_FALSE(s.message().empty());
      EXPECT_EQ(s.message().find('\n'), std::string::npos) << s.message();
    }
  }
  EXPECT_GT(errors, 20);  // every truncation at least must fail
}

TEST(Robustness, MutatedConfigsNeverCrash) {
  std::ifstream in(testing::repo_path("models/configs/demo.json"));
  const std::string text((std::istreambuf_iterator<char>(in)), std::istreambuf_iterator<char>());
  std::mt19937 rng(5);
  const std::string alphabet = "{}[]:,\"0123456789.-eE truefalsn";
  for (int trial = 0; trial < 500; ++trial) {
    std::string t = text;
    for (int k = 0; k < 3; ++k) t[rng() % t.size()] = alphabet[rng() % alphabet.size()];
    graph::ModelConfig c;
    Status s = graph::parse_config(t, &c);
    if (s.ok()) {
      EXPECT_TRUE(graph::validate_config(c).ok());
    } else {
      EXPECT_EQ(s.message().rfind("config: ", 0), 0u) << s.message();
    }
  }
}

}  // namespace
}  // namespace osmi::convert
