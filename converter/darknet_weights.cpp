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
  const int32_t major = read_i32(data), minor = read_i32(data + 4), revision = read_i32(data + 8);
  if (major < 0 || minor < 0 || revision < 0 || major >= 1000 || minor >= 1000)
    return bad("unknown Darknet weights version " + std::to_string(major) + "." +
               std::to_string(minor) + "." + std::to_string(revision));
  const size_t header = (major * 10 + minor) >= 2 ? 20 : 16;  // seen: int64 or int32
  if (size < header) return bad("too short for a Darknet header (" + std::to_string(size) + " bytes)");
  const size_t available = (size - header) / sizeof(float);
  const unsigned char* body = data + header;

  const std::vector<graph::ConvModuleSpec> convs = graph::darknet_convs(config, encoder);
  const int backbone = graph::darknet_backbone_conv_count(config);
  size_t pos = 0;  // in floats
  int loaded = 0;
  for (const graph::ConvModuleSpec& m : convs) {
    const size_t co = static_cast<size_t>(m.cout);
    const size_t need = 4 * co + co * m.cin * m.k * m.k;
    if (pos + need > available) {
      if (loaded < backbone)
        return bad("ends inside conv " + std::to_string(loaded) + " (" + m.path + ") of the " +
                   std::to_string(backbone) + " backbone convs: needs " +
                   std::to_string(header + 4 * (pos + need)) + " bytes, file has " +
                   std::to_string(size));
      break;  // head convs the file does not cover keep the checkpoint's values
    }
    std::vector<float> v(need);
    std::memcpy(v.data(), body + pos * sizeof(float), need * sizeof(float));
    for (size_t i = 0; i < need; ++i)
      if (!std::isfinite(v[i]))
        return bad("non-finite value in conv " + std::to_string(loaded) + " (" + m.path + ")");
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
