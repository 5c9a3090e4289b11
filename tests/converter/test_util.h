// Helpers for the converter tests: configs from models/configs and checkpoints written in C++
// from the canonical key list (so the tests need no Python).
#pragma once
#include <cmath>
#include <cstdint>
#include <filesystem>
#include <map>
#include <random>
#include <string>
#include <system_error>
#include <vector>

#include <unistd.h>

#include "graph/config.h"
#include "graph/weight_spec.h"
#include "safetensors.h"

namespace osmi::testing {

inline std::string repo_path(const std::string& rel) { return std::string(OSMI_SOURCE_DIR) + "/" + rel; }

inline graph::ModelConfig load_named_config(const std::string& name) {
  graph::ModelConfig c;
  Status s = graph::load_config_file(repo_path("models/configs/" + name + ".json"), &c);
  if (!s.ok()) throw std::runtime_error(s.message());
  return c;
}

// Directories made by temp_dir, removed when the test process exits.
struct TempDirRegistry {
  std::vector<std::filesystem::path> dirs;
  ~TempDirRegistry() {
    std::error_code ec;
    for (const auto& d : dirs) std::filesystem::remove_all(d, ec);
  }
};
inline TempDirRegistry& temp_dirs() {
  static TempDirRegistry registry;
  return registry;
}

// A fresh directory under the system temp area, unique per process and tag.
inline std::string temp_dir(const std::string& tag) {
  auto p = std::filesystem::temp_directory_path() / ("osmi_converter_" + tag + "_" +
                                                      std::to_string(::getpid()));
  std::filesystem::create_directories(p);
  temp_dirs().dirs.push_back(p);
  return p.string();
}

// Plausible random values per key: BN statistics positive, norms near 1, weights ~ 1/sqrt(fan_in).
inline std::vector<float> random_values(const graph::WeightSpec& w, std::mt19937& rng) {
  const std::string& n = w.name;
  auto ends = [&](const std::string& s) {
    return n.size() >= s.size() && n.compare(n.size() - s.size(), s.size(), s) == 0;
  };
  std::vector<float> v(static_cast<size_t>(w.numel()));
  float lo = -1.f, hi = 1.f;
  if (ends(".running_var")) { lo = 0.5f; hi = 1.5f; }
  else if (ends(".running_mean")) { lo = -0.2f; hi = 0.2f; }
  else if (ends("bn.weight") || ends("gn.weight") ||
           (n.find(".norm") != std::string::npos && ends(".weight"))) { lo = 0.8f; hi = 1.2f; }
  else if (w.shape.size() >= 2) {
    int64_t fan_in = 1;
    for (size_t i = 1; i < w.shape.size(); ++i) fan_in *= w.shape[i];
    hi = 1.f / std::sqrt(static_cast<float>(fan_in));
    lo = -hi;
  } else { lo = -0.1f; hi = 0.1f; }
  std::uniform_real_distribution<float> dist(lo, hi);
  for (float& x : v) x = dist(rng);
  return v;
}

// All expected tensors (plus num_batches_tracked when asked) with random values.
inline std::map<std::string, st::TensorOut> random_checkpoint(const graph::ModelConfig& c,
                                                              uint32_t seed, bool with_nbt) {
  std::mt19937 rng(seed);
  std::map<std::string, st::TensorOut> out;
  for (const graph::WeightSpec& w : graph::expected_weights(c)) {
    out[w.name] = st::make_f32(w.shape, random_values(w, rng));
    static const std::string kVar = ".bn.running_var";
    if (with_nbt && w.name.size() > kVar.size() &&
        w.name.compare(w.name.size() - kVar.size(), kVar.size(), kVar) == 0) {
      st::TensorOut nbt;
      nbt.dtype = st::DType::I64;
      nbt.bytes.assign(8, 0);
      out[w.name.substr(0, w.name.size() - kVar.size()) + ".bn.num_batches_tracked"] = nbt;
    }
  }
  return out;
}

inline std::map<std::string, std::string> config_metadata(const graph::ModelConfig& c) {
  return {{"config", graph::config_to_json(c)}};
}

}  // namespace osmi::testing
