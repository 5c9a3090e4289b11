#include "checkpoint.h"

#include <cmath>
#include <map>
#include <vector>

#include "graph/weight_spec.h"
#include "osmi/model.h"

namespace osmi::convert {
namespace {

std::string shape_str(const std::vector<int64_t>& s) {
  std::string out = "[";
  for (size_t i = 0; i < s.size(); ++i) out += (i ? "," : "") + std::to_string(s[i]);
  return out + "]";
}

bool is_float_dtype(st::DType d) {
  return d == st::DType::F32 || d == st::DType::F16 || d == st::DType::BF16;
}

std::string join(const std::vector<std::string>& parts) {
  std::string out;
  for (size_t i = 0; i < parts.size(); ++i) out += (i ? "; " : "") + parts[i];
  return out;
}

}  // namespace

Status resolve_config(const st::File& file, const std::string& config_path,
                      graph::ModelConfig* out) {
  auto it = file.metadata().find("config");
  if (!config_path.empty()) {
    // Both sources: they must agree. Letting --config win would silently drop what the
    // checkpoint declares, e.g. a SeqTR-style pixel_scale = 1.0 that §3 says must be honoured.
    Status s = graph::load_config_file(config_path, out);
    if (!s.ok() || it == file.metadata().end()) return s;
    graph::ModelConfig embedded;
    s = graph::parse_config(it->second, &embedded);
    if (!s.ok()) return Status(s.code(), "checkpoint __metadata__ " + s.message() + " (and --config was given)");
    const std::string diff = graph::config_difference(*out, embedded);
    if (!diff.empty())
      return Status(StatusCode::kInvalidArgument, "--config " + config_path +
                    " disagrees with the checkpoint's __metadata__ config: " + diff +
                    " (give one of them, or make them equal)");
    return Status::Ok();
  }
  if (it == file.metadata().end())
    return Status(StatusCode::kInvalidArgument,
                  "no model config: the checkpoint has no __metadata__[\"config\"] and no "
                  "--config was given");
  Status s = graph::parse_config(it->second, out);
  if (!s.ok()) return Status(s.code(), "checkpoint __metadata__ " + s.message());
  return Status::Ok();
}

Status resolve_text_encoder(const st::File& file, std::string* out) {
  out->clear();
  auto it = file.metadata().find("text_encoder");
  if (it == file.metadata().end()) return Status::Ok();
  if (!is_known_text_encoder(it->second))
    return Status(StatusCode::kInvalidArgument, "checkpoint __metadata__ text_encoder '" + it->second +
                                                    "' is not a text encoder this runtime knows (known: " +
                                                    known_text_encoders() + ")");
  *out = it->second;
  return Status::Ok();
}

Status read_checkpoint(const st::File& file, const graph::ModelConfig& config,
                       graph::WeightMap* out) {
  const std::vector<graph::WeightSpec> expected = graph::expected_weights(config);
  std::map<std::string, const graph::WeightSpec*> by_name;
  for (const graph::WeightSpec& w : expected) by_name[w.name] = &w;

  std::vector<std::string> missing, unexpected, mismatched;
  for (const graph::WeightSpec& w : expected)
    if (!file.find(w.name)) missing.push_back("missing " + w.name);
  for (const auto& [name, view] : file.tensors()) {
    auto it = by_name.find(name);
    if (it == by_name.end()) {
      // Spec §6.3: unknown keys are rejected "except *.num_batches_tracked, which is optional".
      // On a ConvModule's BN it must be §6.1's int64 scalar; elsewhere it is ignored whatever it is.
      static const std::string kNbt = ".num_batches_tracked";
      const bool nbt = name.size() > kNbt.size() && name.ends_with(kNbt);
      if (!graph::is_optional_key(config, name)) {
        if (!nbt) unexpected.push_back("unexpected " + name);
      } else if (view.dtype != st::DType::I64 || view.numel() != 1 || view.shape.size() > 1) {
        mismatched.push_back(name + " has dtype " + st::dtype_name(view.dtype) + " shape " +
                             shape_str(view.shape) + ", expected an I64 scalar");
      }
      continue;
    }
    if (view.shape != it->second->shape)
      mismatched.push_back(name + " has shape " + shape_str(view.shape) + ", expected " +
                           shape_str(it->second->shape));
    if (!is_float_dtype(view.dtype))
      mismatched.push_back(name + " has dtype " + std::string(st::dtype_name(view.dtype)) +
                           ", expected F32, F16 or BF16");
  }
  std::vector<std::string> problems = missing;
  problems.insert(problems.end(), unexpected.begin(), unexpected.end());
  problems.insert(problems.end(), mismatched.begin(), mismatched.end());
  if (!problems.empty())
    return Status(StatusCode::kInvalidArgument, "checkpoint: " + join(problems));

  graph::WeightMap weights;
  std::vector<std::string> non_finite;
  for (const graph::WeightSpec& w : expected) {
    std::vector<float> values = st::to_f32(*file.find(w.name));
    for (size_t i = 0; i < values.size(); ++i) {
      if (!std::isfinite(values[i])) {
        non_finite.push_back(w.name + " has a non-finite value at index " + std::to_string(i));
        break;
      }
    }
    weights[w.name] = std::move(values);
  }
  if (!non_finite.empty())
    return Status(StatusCode::kInvalidArgument, "checkpoint: " + join(non_finite));
  *out = std::move(weights);
  return Status::Ok();
}

}  // namespace osmi::convert
