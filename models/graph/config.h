// OSMI-3D model config (spec §15): strict JSON parsing and the derived-width rules.
// Unknown fields, wrong types and rule violations are one-line errors naming the field, so a bad
// config fails here instead of deep inside a shape mismatch.
#pragma once
#include <array>
#include <cstdint>
#include <string>
#include <string_view>

#include "osmi/status.h"

namespace osmi::graph {

struct ModelConfig {
  // Architecture fields of the §9 table (all required in JSON).
  int H = 0, W = 0, w0 = 0;
  std::array<int, 5> blocks{};
  int neck_blocks = 0;
  int d_sbae = 0, h_sbae = 0, ff_sbae = 0, n_crs = 0;
  int d_llp = 0, d_vci = 0, d_os = 0, d_ova = 0, N_near = 0;
  int d = 0, h = 0, ff = 0, n_enc = 0, n_dec = 0, N_q = 0;
  // Optional fields; defaults are the §15 paper config.
  double pixel_scale = 1.0 / 255.0;
  double bn_eps = 1e-5;
  double ln_eps = 1e-5;
  int gn_groups = 32;
  double pml_reg = 0.01;
  bool use_vci = true, use_ova = true, use_seg = true;

  // Derived widths (§15).
  int c1() const { return 8 * w0; }   // V1 (stride 8)
  int c2() const { return 16 * w0; }  // V2 (stride 16)
  int c3() const { return 32 * w0; }  // V3 (stride 32)
  int branches() const { return use_seg ? 2 : 1; }
  // Input width of sbae.lang_proj: the enabled language-side providers.
  int lang_in() const { return d_llp + (use_vci ? d_vci : 0) + (use_ova ? d_ova : 0); }
  int grid_h() const { return H / 32; }
  int grid_w() const { return W / 32; }
  int tokens() const { return grid_h() * grid_w(); }
};

// Parses and validates a §15 config JSON object.
Status parse_config(std::string_view json_text, ModelConfig* out);
// Reads `path` and parses it; the error names the file.
Status load_config_file(const std::string& path, ModelConfig* out);
// Validates the derived-width rules (called by parse_config; exposed for configs built in code).
Status validate_config(const ModelConfig& c);
// Canonical JSON with every field (round-trips through parse_config).
std::string config_to_json(const ModelConfig& c);
// The first field (in §15 order) whose values differ, as "H = 64 vs 128"; empty when a == b.
std::string config_difference(const ModelConfig& a, const ModelConfig& b);

}  // namespace osmi::graph
