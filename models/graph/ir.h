// In-memory graph IR produced by the OSMI-3D graph builder and consumed by the memory planner and
// the .osmi writer. It mirrors runtime/schema/osmi_model.fbs one to one (op tensor order and
// semantics as in the schema comments) but stays free of FlatBuffers, so the builder and the
// §8 counts are testable on their own. Batch 1: feature maps [C,H,W], tokens [L,C].
#pragma once
#include <cstdint>
#include <string>
#include <variant>
#include <vector>

#include "graph/config.h"

namespace osmi::graph {

enum class TensorKind : uint8_t { Weight = 0, Input = 1, Output = 2, Activation = 3, Scratch = 4 };
enum class Stage : uint8_t { DarknetImg = 0, DarknetSeg = 1, Fusion = 2, Language = 3, Sbae = 4,
                             Otvp = 5, Other = 6 };
enum class Act : uint8_t { None = 0, ReLU = 1, LeakyReLU = 2, Sigmoid = 3 };
enum class Layout : uint8_t { NCHW = 0, Tokens = 1 };

struct Tensor {
  std::string name;
  TensorKind kind = TensorKind::Activation;
  std::vector<int64_t> shape;
  // Weight values (float32, PyTorch row-major, BN folded). Empty for arena tensors and for
  // weights of a shapes-only graph (plan-only conversion).
  std::vector<float> data;
  // Weight layout id (runtime/include/osmi/format.h kPacking*), set by the converter's packing
  // pass (converter/weight_packing.h); `data` is then in that layout. `shape` stays logical.
  uint32_t packing = 0;
  int64_t numel() const {
    int64_t n = 1;
    for (int64_t s : shape) n *= s;
    return n;
  }
  // Floats as stored (the packed layout's size for packed weights, numel() otherwise).
  uint64_t stored_floats() const;
  uint64_t bytes() const { return stored_floats() * sizeof(float); }
};

struct Conv2dOpts { int kernel = 3; int stride = 1; Act act = Act::LeakyReLU; float slope = 0.1f;
                    bool has_residual = false; };
struct AvgPool2dOpts { int kernel = 2; int stride = 2; };
struct ConcatOpts { int axis = 0; };
struct ToTokensOpts {};
struct LinearOpts { Act act = Act::None; float slope = 0.1f; bool has_residual = false;
                    bool has_bias = true; };
struct LayerNormOpts { float eps = 1e-5f; bool has_residual = false; };
struct GroupNormOpts { int groups = 32; float eps = 1e-5f; Layout layout = Layout::Tokens; };
struct EncoderLayerOpts { int d_model = 0; int nhead = 0; int dim_ff = 0; float eps = 1e-5f;
                          bool has_pos = false; };
struct DecoderLayerOpts { int d_model = 0; int nhead = 0; int dim_ff = 0; float eps = 1e-5f;
                          bool has_query_pos = false; bool has_memory_pos = false; };
struct SinePosEnc2DOpts { int h = 0; int w = 0; int num_feats = 128; float temperature = 10000.f;
                          float scale = 6.283185307179586f; float eps = 1e-6f; };
struct SigmoidOpts {};
struct MaxOverAxisOpts { int axis = 0; };
struct FillOpts { float value = 0.f; };

using OpOptions = std::variant<Conv2dOpts, AvgPool2dOpts, ConcatOpts, ToTokensOpts, LinearOpts,
                               LayerNormOpts, GroupNormOpts, EncoderLayerOpts, DecoderLayerOpts,
                               SinePosEnc2DOpts, SigmoidOpts, MaxOverAxisOpts, FillOpts>;

struct Op {
  std::string name;  // module path, e.g. "sbae.vis_enc_img.darknet.0"
  OpOptions options;
  std::vector<int> inputs;   // arena tensors or Weight constants (schema order)
  std::vector<int> outputs;  // arena tensors
  std::vector<int> weights;  // Weight tensors (schema order)
  int scratch = -1;          // Scratch tensor live during this op only
  Stage stage = Stage::Other;
};

struct Graph {
  ModelConfig config;
  std::vector<Tensor> tensors;
  std::vector<Op> ops;       // execution order
  std::vector<int> inputs;   // img, seg, h_llp, h_vci, ova_feats (enabled ones)
  std::vector<int> outputs;  // vertices
  uint64_t param_count = 0;  // trainable scalars of the checkpoint (spec §8)
  bool has_weight_data = false;
};

// Spec §1 MAC count of one op (conv/linear weight uses plus the QK^T and AV matmuls).
uint64_t op_macs(const Graph& g, const Op& op);
uint64_t graph_macs(const Graph& g);
const char* op_type_name(const OpOptions& o);

}  // namespace osmi::graph
