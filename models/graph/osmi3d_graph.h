// Builds the OSMI-3D inference graph (spec §4) for a config as the IR of graph/ir.h.
#pragma once
#include <map>
#include <string>
#include <vector>

#include "graph/config.h"
#include "graph/ir.h"
#include "osmi/status.h"

namespace osmi::graph {

// Checkpoint tensors by canonical key (spec §6), float32, shapes as expected_weights() says
// (the checkpoint check guarantees that before the builder runs).
using WeightMap = std::map<std::string, std::vector<float>>;

// Builds the graph. With `weights` null the graph carries shapes only (no weight data), which is
// enough for the §8 counts and the memory plan of any config, the paper's included. With weights,
// every BatchNorm is folded into its conv in double (w' = w*g/sqrt(var+eps),
// b' = beta - mean*g/sqrt(var+eps), eps = config bn_eps); the folded tensors are named
// "<path>.conv.weight" and "<path>.conv.bias".
Status build_osmi3d_graph(const ModelConfig& config, const WeightMap* weights, Graph* out);

// BN folding of one ConvModule, exposed for tests. weight [cout][cin*k*k].
void fold_batchnorm(int cout, size_t per_out, const float* weight, const float* gamma,
                    const float* beta, const float* mean, const float* var, double eps,
                    std::vector<float>* folded_weight, std::vector<float>* folded_bias);

}  // namespace osmi::graph
