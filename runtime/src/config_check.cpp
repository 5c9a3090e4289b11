// Load-time check of the model's config table against itself and against the graph's inputs and
// output (model_checks.h). The Pipeline sizes its buffers and checks callers' inputs by the
// config, so a file whose config disagrees with its tensors (a damaged or hand-edited file with a
// valid checksum) would otherwise pass load and then fail in create or run with a misleading
// message, or size a buffer from a negative height.
#include <cmath>
#include <string>
#include <vector>

#include "model_checks.h"

namespace osmi::detail {
namespace {

constexpr int64_t kMaxDim = 1 << 16;  // the converter's bound on every config integer (§15)

Status bad(const std::string& what) { return Status(StatusCode::kInvalidModel, "config: " + what); }

const fb::Tensor* find_io(const fb::Model& m, const flatbuffers::Vector<int32_t>* list, const char* name) {
  if (!list) return nullptr;
  for (int32_t i : *list) {
    const fb::Tensor* t = m.tensors()->Get(static_cast<uint32_t>(i));
    if (t->name()->string_view() == name) return t;
  }
  return nullptr;
}

// The graph input or output `name` must exist (when `required`) with exactly `want` as its shape.
Status expect_io(const fb::Model& m, bool output, const char* name, bool required,
                 const std::vector<int64_t>& want) {
  const fb::Tensor* t = find_io(m, output ? m.outputs() : m.inputs(), name);
  if (!t) return required ? bad(std::string("the graph has no ") + (output ? "output" : "input") + " '" + name + "'")
                          : Status::Ok();
  std::vector<int64_t> got;
  if (t->shape()) got.assign(t->shape()->begin(), t->shape()->end());
  if (got != want)
    return bad(std::string(output ? "output" : "input") + " '" + name + "' has shape " + shape_text(got) +
               ", the config says " + shape_text(want));
  return Status::Ok();
}

}  // namespace

Status check_config(const fb::Model& m) {
  const fb::ModelConfig* c = m.config();
  // A graph without a config is a plain Session graph (tests build such); Pipeline::create
  // refuses it. osmi-convert always writes one.
  if (!c) return Status::Ok();
  const std::pair<const char*, int> ints[] = {
      {"H", c->height()},       {"W", c->width()},   {"w0", c->w0()},       {"neck_blocks", c->neck_blocks()},
      {"d_sbae", c->d_sbae()},  {"h_sbae", c->h_sbae()}, {"ff_sbae", c->ff_sbae()}, {"n_crs", c->n_crs()},
      {"d_llp", c->d_llp()},    {"d_vci", c->d_vci()}, {"d_os", c->d_os()},   {"d_ova", c->d_ova()},
      {"N_near", c->n_near()},  {"d", c->d()},       {"h", c->h()},         {"ff", c->ff()},
      {"n_enc", c->n_enc()},    {"n_dec", c->n_dec()}, {"N_q", c->n_q()},     {"gn_groups", c->gn_groups()}};
  for (const auto& [name, v] : ints)
    if (v < 1 || v > kMaxDim)
      return bad(std::string(name) + " = " + std::to_string(v) + ", expected 1.." + std::to_string(kMaxDim));
  if (!c->blocks() || c->blocks()->size() != 5) return bad("blocks must have 5 entries");
  for (int32_t v : *c->blocks())
    if (v < 1 || v > kMaxDim) return bad("blocks entry " + std::to_string(v) + ", expected 1.." + std::to_string(kMaxDim));
  if (c->height() % 32 || c->width() % 32)
    return bad("H x W = " + std::to_string(c->height()) + "x" + std::to_string(c->width()) +
               " must be multiples of 32");
  const std::pair<const char*, double> reals[] = {{"pixel_scale", c->pixel_scale()}, {"bn_eps", c->bn_eps()},
                                                  {"ln_eps", c->ln_eps()}, {"pml_reg", c->pml_reg()}};
  for (const auto& [name, v] : reals)
    if (!std::isfinite(v) || v <= 0) return bad(std::string(name) + " = " + std::to_string(v) + ", expected finite > 0");

  // What the Pipeline feeds and reads, by the config (models/graph/osmi3d_graph.cpp builds these).
  const int64_t H = c->height(), W = c->width();
  OSMI_RETURN_IF_ERROR(expect_io(m, false, "img", true, {3, H, W}));
  OSMI_RETURN_IF_ERROR(expect_io(m, false, "seg", c->use_seg(), {3, H, W}));
  OSMI_RETURN_IF_ERROR(expect_io(m, false, "h_llp", true, {c->d_llp()}));
  OSMI_RETURN_IF_ERROR(expect_io(m, false, "h_vci", c->use_vci(), {c->d_vci()}));
  OSMI_RETURN_IF_ERROR(expect_io(m, false, "ova_feats", c->use_ova(), {c->n_near(), c->d_os()}));
  OSMI_RETURN_IF_ERROR(expect_io(m, true, "vertices", true, {c->n_q(), 2}));
  // An input the config switches off must not be there either (the Pipeline would never feed it).
  const std::pair<const char*, bool> switched[] = {{"seg", c->use_seg()}, {"h_vci", c->use_vci()},
                                                   {"ova_feats", c->use_ova()}};
  for (const auto& [name, used] : switched)
    if (!used && find_io(m, m.inputs(), name))
      return bad(std::string("input '") + name + "' is present but the config switches it off");
  return Status::Ok();
}

}  // namespace osmi::detail
