#include "graph/config.h"

#include <cmath>
#include <fstream>
#include <nlohmann/json.hpp>
#include <sstream>
#include <variant>
#include <vector>

#include "graph/json_strict.h"

namespace osmi::graph {
namespace {

using json = nlohmann::json;

Status bad(const std::string& what) {
  return Status(StatusCode::kInvalidArgument, "config: " + what);
}

// One row per §15 field: its JSON name, where it lives and whether JSON must carry it.
struct Field {
  const char* name;
  std::variant<int ModelConfig::*, double ModelConfig::*, bool ModelConfig::*,
               std::array<int, 5> ModelConfig::*>
      member;
  bool required;
};

const std::vector<Field>& fields() {
  static const std::vector<Field> kFields = {
      {"H", &ModelConfig::H, true},
      {"W", &ModelConfig::W, true},
      {"w0", &ModelConfig::w0, true},
      {"blocks", &ModelConfig::blocks, true},
      {"neck_blocks", &ModelConfig::neck_blocks, true},
      {"d_sbae", &ModelConfig::d_sbae, true},
      {"h_sbae", &ModelConfig::h_sbae, true},
      {"ff_sbae", &ModelConfig::ff_sbae, true},
      {"n_crs", &ModelConfig::n_crs, true},
      {"d_llp", &ModelConfig::d_llp, true},
      {"d_vci", &ModelConfig::d_vci, true},
      {"d_os", &ModelConfig::d_os, true},
      {"d_ova", &ModelConfig::d_ova, true},
      {"N_near", &ModelConfig::N_near, true},
      {"d", &ModelConfig::d, true},
      {"h", &ModelConfig::h, true},
      {"ff", &ModelConfig::ff, true},
      {"n_enc", &ModelConfig::n_enc, true},
      {"n_dec", &ModelConfig::n_dec, true},
      {"N_q", &ModelConfig::N_q, true},
      {"pixel_scale", &ModelConfig::pixel_scale, false},
      {"bn_eps", &ModelConfig::bn_eps, false},
      {"ln_eps", &ModelConfig::ln_eps, false},
      {"gn_groups", &ModelConfig::gn_groups, false},
      {"pml_reg", &ModelConfig::pml_reg, false},
      {"use_vci", &ModelConfig::use_vci, false},
      {"use_ova", &ModelConfig::use_ova, false},
      {"use_seg", &ModelConfig::use_seg, false},
  };
  return kFields;
}

// Widths multiply into tensor sizes held in int64 and kernel arguments held in int; this cap keeps
// every product far from overflow while allowing configs far beyond the paper's.
constexpr int64_t kMaxDim = 1 << 16;

Status read_int(const json& v, const std::string& name, int* out) {
  if (!v.is_number_integer()) return bad("field '" + name + "' must be an integer");
  // Above INT64_MAX nlohmann stores an unsigned value, which get<int64_t> would wrap negative.
  if (v.is_number_unsigned() && v.get<uint64_t>() > uint64_t(kMaxDim))
    return bad("field '" + name + "' = " + std::to_string(v.get<uint64_t>()) + ", expected <= " +
               std::to_string(kMaxDim));
  const int64_t x = v.get<int64_t>();
  if (x <= 0) return bad("field '" + name + "' = " + std::to_string(x) + ", expected > 0");
  if (x > kMaxDim)
    return bad("field '" + name + "' = " + std::to_string(x) + ", expected <= " +
               std::to_string(kMaxDim));
  *out = static_cast<int>(x);
  return Status::Ok();
}

Status read_field(const Field& f, const json& v, ModelConfig* c) {
  const std::string name = f.name;
  if (auto p = std::get_if<int ModelConfig::*>(&f.member)) return read_int(v, name, &(c->**p));
  if (auto p = std::get_if<double ModelConfig::*>(&f.member)) {
    if (!v.is_number()) return bad("field '" + name + "' must be a number");
    const double x = v.get<double>();
    if (!std::isfinite(x) || x <= 0) return bad("field '" + name + "' must be finite and > 0");
    c->**p = x;
    return Status::Ok();
  }
  if (auto p = std::get_if<bool ModelConfig::*>(&f.member)) {
    if (!v.is_boolean()) return bad("field '" + name + "' must be a boolean");
    c->**p = v.get<bool>();
    return Status::Ok();
  }
  auto p = std::get<std::array<int, 5> ModelConfig::*>(f.member);
  if (!v.is_array() || v.size() != 5)
    return bad("field '" + name + "' must be an array of 5 integers");
  for (size_t i = 0; i < 5; ++i) {
    Status s = read_int(v[i], name + "[" + std::to_string(i) + "]", &(c->*p)[i]);
    if (!s.ok()) return s;
  }
  return Status::Ok();
}

std::string num(int v) { return std::to_string(v); }

}  // namespace

Status validate_config(const ModelConfig& c) {
  // Positivity first, so the divisibility rules below never divide by zero.
  for (const Field& f : fields()) {
    if (auto p = std::get_if<int ModelConfig::*>(&f.member)) {
      if (c.**p <= 0 || c.**p > kMaxDim)
        return bad("field '" + std::string(f.name) + "' = " + num(c.**p) + ", expected 1.." +
                   std::to_string(kMaxDim));
    } else if (auto p = std::get_if<double ModelConfig::*>(&f.member)) {
      if (!std::isfinite(c.**p) || c.**p <= 0)
        return bad("field '" + std::string(f.name) + "' must be finite and > 0");
    }
  }
  for (size_t i = 0; i < 5; ++i)
    if (c.blocks[i] <= 0 || c.blocks[i] > kMaxDim)
      return bad("field 'blocks[" + std::to_string(i) + "]' = " + num(c.blocks[i]) +
                 ", expected >= 1");
  if (c.H % 32 != 0) return bad("H = " + num(c.H) + " must be a multiple of 32");
  if (c.W % 32 != 0) return bad("W = " + num(c.W) + " must be a multiple of 32");
  const int expected_sbae = c.c3() * c.branches();
  if (c.d_sbae != expected_sbae)
    return bad("d_sbae = " + num(c.d_sbae) + ", expected " + num(expected_sbae) +
               " (C3 = 32*w0 = " + num(c.c3()) + " x " + num(c.branches()) +
               " visual branch(es))");
  if (c.d_sbae % c.h_sbae != 0)
    return bad("d_sbae = " + num(c.d_sbae) + " must be a multiple of h_sbae = " + num(c.h_sbae));
  if (c.d % c.h != 0) return bad("d = " + num(c.d) + " must be a multiple of h = " + num(c.h));
  if (c.d % c.gn_groups != 0)
    return bad("d = " + num(c.d) + " must be a multiple of gn_groups = " + num(c.gn_groups));
  if (c.d % 2 != 0)
    return bad("d = " + num(c.d) + " must be even (the 2-D sine encoding has d/2 features per axis)");
  return Status::Ok();
}

Status parse_config(std::string_view json_text, ModelConfig* out) {
  std::string why;
  json j = parse_json_strict(json_text.data(), json_text.data() + json_text.size(), &why);
  if (j.is_discarded()) return bad(why == "is not valid JSON" ? "not valid JSON" : "JSON " + why);
  if (!j.is_object()) return bad("top level must be a JSON object");
  for (auto it = j.begin(); it != j.end(); ++it) {
    bool known = false;
    for (const Field& f : fields()) known = known || it.key() == f.name;
    if (!known) return bad("unknown field '" + it.key() + "'");
  }
  ModelConfig c;
  for (const Field& f : fields()) {
    auto it = j.find(f.name);
    if (it == j.end()) {
      if (f.required) return bad("missing required field '" + std::string(f.name) + "'");
      continue;
    }
    Status s = read_field(f, *it, &c);
    if (!s.ok()) return s;
  }
  Status s = validate_config(c);
  if (!s.ok()) return s;
  *out = c;
  return Status::Ok();
}

Status load_config_file(const std::string& path, ModelConfig* out) {
  std::ifstream in(path, std::ios::binary);
  if (!in) return Status(StatusCode::kIoError, "config: cannot open '" + path + "'");
  std::stringstream ss;
  ss << in.rdbuf();
  Status s = parse_config(ss.str(), out);
  if (!s.ok()) return Status(s.code(), path + ": " + s.message());
  return Status::Ok();
}

std::string config_to_json(const ModelConfig& c) {
  json j = json::object();
  for (const Field& f : fields()) {
    if (auto p = std::get_if<int ModelConfig::*>(&f.member)) j[f.name] = c.**p;
    else if (auto p = std::get_if<double ModelConfig::*>(&f.member)) j[f.name] = c.**p;
    else if (auto p = std::get_if<bool ModelConfig::*>(&f.member)) j[f.name] = c.**p;
    else j[f.name] = c.*std::get<std::array<int, 5> ModelConfig::*>(f.member);
  }
  return j.dump();
}

std::string config_difference(const ModelConfig& a, const ModelConfig& b) {
  const json ja = json::parse(config_to_json(a)), jb = json::parse(config_to_json(b));
  for (const Field& f : fields())
    if (ja[f.name] != jb[f.name]) return std::string(f.name) + " = " + ja[f.name].dump() + " vs " + jb[f.name].dump();
  return "";
}

}  // namespace osmi::graph
