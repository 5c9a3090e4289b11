// The canonical checkpoint contents for a config (spec §6): every key with its shape, in module
// order, plus the ConvModule structure shared by the graph builder and the Darknet loader (§7).
#pragma once
#include <cstdint>
#include <string>
#include <vector>

#include "graph/config.h"

namespace osmi::graph {

struct WeightSpec {
  std::string name;
  std::vector<int64_t> shape;
  bool trainable = true;  // false: BN running statistics (counted apart from §8 params)
  int64_t numel() const {
    int64_t n = 1;
    for (int64_t s : shape) n *= s;
    return n;
  }
};

// One ConvModule (Conv2d no bias -> BatchNorm2d -> LeakyReLU 0.1) at `path`.
struct ConvModuleSpec {
  std::string path;  // e.g. "sbae.vis_enc_img.darknet.2.module_list.0.1"
  int cin = 0, cout = 0, k = 0, stride = 1;
  int module = -1;         // darknet module index 0..13 (-1 for fusion convs)
  int block = -1;          // DarknetBlock repeat b, -1 outside blocks
  int sub = -1;            // 0 (1x1 reduce) or 1 (3x3 expand) inside a block
  bool residual = false;   // second conv of a residual block: adds the block input
};

// The DarkNet convs of one encoder in §7 walk order (58 for the paper config).
std::vector<ConvModuleSpec> darknet_convs(const ModelConfig& c, const std::string& encoder);
// Number of those convs in modules 0..10 (Darknet-53 proper: 52 for the paper config).
int darknet_backbone_conv_count(const ModelConfig& c);
// The four ConvModules of one fusion branch (§4.2), in execution order.
std::vector<ConvModuleSpec> fusion_convs(const ModelConfig& c, const std::string& fusion);

// Keys of a ConvModule group (§6.1), num_batches_tracked excluded.
std::vector<WeightSpec> conv_module_weights(const ConvModuleSpec& m);

// Every expected key for the config, ablations applied (dropped modules have no keys).
// `*.bn.num_batches_tracked` keys are not listed: they are optional (see is_optional_key).
std::vector<WeightSpec> expected_weights(const ModelConfig& c);
// True for keys a checkpoint may carry beyond expected_weights (BN num_batches_tracked).
bool is_optional_key(const ModelConfig& c, const std::string& name);

// Sum of trainable scalars (spec §8 params).
uint64_t trainable_params(const std::vector<WeightSpec>& w);

// §8 table rows, in table order. module_row("sbae.cross_attn.layers.0.linear1.weight")
// = "sbae.cross_attn"; "" when no row matches.
const std::vector<std::string>& count_rows();
std::string module_row(const std::string& name);

}  // namespace osmi::graph
