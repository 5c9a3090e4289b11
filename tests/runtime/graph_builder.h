// Test helper: builds small .osmi images in memory with FlatBufferBuilder + build_container.
// Tensors and ops are kept as plain structs until finish(), so a test can corrupt any field
// (shape, offset, index, version) before serialising and check the loader's message.
#pragma once
#include <cstdint>
#include <functional>
#include <memory>
#include <random>
#include <string>
#include <vector>

#include "osmi/model.h"
#include "osmi/osmi_model_generated.h"
#include "osmi/format.h"
#include "osmi/kernels/conv_winograd.h"
#include "osmi/status.h"

namespace osmi::test {

struct TensorSpec {
  TensorSpec(std::string n, fb::TensorKind k, std::vector<int64_t> s)
      : name(std::move(n)), kind(k), shape(std::move(s)) {}
  std::string name;
  fb::TensorKind kind = fb::TensorKind::Activation;
  std::vector<int64_t> shape;
  fb::DType dtype = fb::DType::F32;
  uint32_t packing = 0;
  uint64_t offset = 0;  // assigned by plan()
  int64_t size_override = -1;  // >= 0: written instead of the size the shape implies
  std::vector<float> values;   // Weight contents
  size_t elements() const;
};

using OptionsFn = std::function<flatbuffers::Offset<void>(flatbuffers::FlatBufferBuilder&)>;

struct OpSpec {
  OpSpec(std::string n, fb::OpOptions t, OptionsFn o)
      : name(std::move(n)), type(t), options(std::move(o)) {}
  std::string name;
  fb::OpOptions type = fb::OpOptions::NONE;
  OptionsFn options;
  std::vector<int32_t> inputs, outputs, weights;
  int32_t scratch = -1;
  fb::Stage stage = fb::Stage::Other;
  int heads = 0;   // MHA / transformer layers: for pack_weights' scratch sizing
  int stride = 1;  // Conv2d: likewise
};

class GraphBuilder {
 public:
  explicit GraphBuilder(uint32_t seed = 1) : rng_(seed) {}

  int input(const std::string& name, std::vector<int64_t> shape);
  int activation(const std::string& name, std::vector<int64_t> shape);
  int scratch(const std::string& name, size_t bytes);
  // Weight with uniform random values in [-scale, scale].
  int weight(const std::string& name, std::vector<int64_t> shape, float scale = 0.5f);
  int weight_values(const std::string& name, std::vector<int64_t> shape, std::vector<float> v);
  // Marks an activation as a model output (kind Output).
  void mark_output(int tensor);
  int add_op(OpSpec op);

  // Op helpers: create the op's weights (random), its output activation and, where the kernel
  // needs one, its scratch tensor; return the output tensor index.
  int conv2d(const std::string& name, int x, int cout, int k, int stride, fb::Activation act,
             int residual = -1);
  int avgpool(const std::string& name, int x);
  int to_tokens(const std::string& name, int x);
  int linear(const std::string& name, int x, int n, fb::Activation act = fb::Activation::None,
             bool bias = true, int residual = -1);
  int layernorm(const std::string& name, int x, int residual = -1);
  int groupnorm_tokens(const std::string& name, int x, int groups);
  int mha(const std::string& name, int q, int kv, int heads, int q_pos = -1, int k_pos = -1);
  int encoder(const std::string& name, int x, int heads, int ff, int pos = -1);
  int decoder(const std::string& name, int tgt, int mem, int heads, int ff, int qpos = -1,
              int mpos = -1);
  int concat(const std::string& name, std::vector<int> xs, int axis);
  int sigmoid(const std::string& name, int x);
  int posenc(const std::string& name, int h, int w, int feats);
  int max_over_axis(const std::string& name, int x, int axis);
  int sinkhorn(const std::string& name, int src, int dst, double reg);

  // Rewrites the GEMM operands into the packed kernels' layouts as osmi-convert does (Conv2d
  // weight 0 -> ConvRowTile12, Linear weight 0 and the MHA / layer projections and FFN weights
  // -> GemmPanel16 when the width is a multiple of 16), with the packed sizes, and grows or adds
  // scratch to the packed kernels' one-thread need. Call before plan()/finish().
  void pack_weights();
  // Gives conv `op_name` a third weight `<op_name>.u`: the Winograd U of its weight 0 (row-major
  // as the builder makes it, or tiled after pack_weights) in the kernels' layout, as osmi-convert
  // --winograd-weights writes it. Returns the tensor; throws std::invalid_argument if no such op.
  // The transform of that stride and tile (tile k4x4: stride 1 only).
  int add_winograd_u(const std::string& op_name, int stride = 1, kernels::WinoTile tile = kernels::WinoTile::k2x2);

  // Offsets: weights packed at 64-byte multiples; arena tensors each get their own region (no
  // reuse), which is always a valid plan. Tests may edit offsets afterwards.
  void plan();
  // Serialises (calls plan() first unless already planned).
  std::vector<uint8_t> finish();

  std::vector<TensorSpec> tensors;
  std::vector<OpSpec> ops;
  std::vector<int32_t> model_inputs, model_outputs;
  uint32_t schema_version = format::kSchemaVersion;
  uint64_t arena_bytes = 0;
  uint64_t data_bytes = 0;  // weights section size, fixed by plan()
  uint32_t alignment = 64;

  const std::vector<int64_t>& shape(int t) const { return tensors[t].shape; }
  const float* values(int t) const { return tensors[t].values.data(); }

 private:
  int add_tensor(TensorSpec t);
  std::mt19937 rng_;
  bool planned_ = false;
};

// A verified model over a 64-byte aligned copy of an image (from_buffer needs both).
struct LoadedImage {
  std::shared_ptr<unsigned char> buffer;
  std::unique_ptr<Model> model;
  Status status;
};
LoadedImage load_image(const std::vector<uint8_t>& image, bool verify_checksum = true);

// Re-seal: recompute the checksum of a (modified) image so only the structural checks run.
void reseal(std::vector<uint8_t>* image);

}  // namespace osmi::test
