#include "darknet_weights.h"

#include <cmath>
#include <cstdint>
#include <cstring>
#include <fstream>
#include <iterator>
#include <vector>

#include "graph/weight_spec.h"

namespace osmi::convert {
namespace {

int32_t read_i32(const unsigned char* p) {
  int32_t v;
  std::memcpy(&v, p, sizeof(v));
  return v;
}

}  // namespace

Status load_darknet_buffer(const unsigned char* data, size_t size, const std::string& label,
                           const graph::ModelConfig& config, const std::string& encoder,
                           graph::WeightMap* weights, int* convs_loaded) {
  auto bad = [&](const std::string& m) {
    return Status(StatusCode::kInvalidArgument, label + ": " + m);
  };
  if (size < 12) return bad("too short for a Darknet header (" + std::to_string(size) + " bytes)");
  // Spec §7, darknet's own rule (parser.c load_weights_upto), for every version triple: `seen`
  // is int64 for (major·10 + minor) >= 2 with major, minor < 1000, else int32. Computed in 64 bits
  // so that no header value overflows.
  const int64_t major = read_i32(data), minor = read_i32(data + 4);
  const size_t header = (major * 10 + minor) >= 2 && major < 1000 && minor < 1000 ? 20 : 16;
  if (size < header) return bad("too short for a Darknet header (" + std::to_string(size) + " bytes)");
  const size_t available = (size - header) / sizeof(float);
  const unsigned char* body = data + header;

  const std::vector<graph::ConvModuleSpec> convs = graph::darknet_convs(config, encoder);
  size_t pos = 0;  // in floats
  int loaded = 0;
  for (const graph::ConvModuleSpec& m : convs) {
    const size_t co = static_cast<size_t>(m.cout);
    const size_t need = 4 * co + co * m.cin * m.k * m.k;
    // Spec §7: "if the file ends early, the remaining convs keep their init" (the checkpoint's
    // values here). A conv the file covers only in part is one of them: darknet would read its
    // first floats and leave the rest, which makes no BN/conv pair anyone trained.
    // convert.cpp reports how many convs each file covered.
    if (pos + need > available) break;
    std::vector<float> v(need);
    std::memcpy(v.data(), body + pos * sizeof(float), need * sizeof(float));
    for (size_t i = 0; i < need; ++i)
      if (!std::isfinite(v[i]))
        return bad("non-finite value in conv " + std::to_string(loaded) + " (" + m.path + ")");
    for (size_t i = 3 * co; i < 4 * co; ++i)  // a variance: a wrong file's bytes often are not one
      if (v[i] < 0)
        return bad("negative running_var in conv " + std::to_string(loaded) + " (" + m.path +
                   "): not a Darknet weights file for this config?");
    const float* p = v.data();
    const char* bn_keys[] = {".bn.bias", ".bn.weight", ".bn.running_mean", ".bn.running_var"};
    for (const char* key : bn_keys) {
      (*weights)[m.path + key].assign(p, p + co);
      p += co;
    }
    (*weights)[m.path + ".conv.weight"].assign(p, p + (need - 4 * co));
    pos += need;
    ++loaded;
  }
  // Allowed by §7's "ends early" rule, but a file that covers nothing is almost surely not the
  // file that was meant (an HTML error page saved by wget, a safetensors file, ...).
  if (loaded == 0)
    return bad("covers no conv of " + encoder + " (" + std::to_string(size) + " bytes): not a Darknet weights file for this config?");
  if (convs_loaded) *convs_loaded = loaded;
  return Status::Ok();
}

Status load_darknet_weights(const std::string& path, const graph::ModelConfig& config,
                            const std::string& encoder, graph::WeightMap* weights,
                            int* convs_loaded) {
  std::ifstream in(path, std::ios::binary);
  if (!in) return Status(StatusCode::kIoError, path + ": cannot open Darknet weights file");
  std::vector<unsigned char> bytes((std::istreambuf_iterator<char>(in)),
                                   std::istreambuf_iterator<char>());
  if (in.bad()) return Status(StatusCode::kIoError, path + ": read error");
  return load_darknet_buffer(bytes.data(), bytes.size(), path, config, encoder, weights,
                             convs_loaded);
}

}  // namespace osmi::convert
