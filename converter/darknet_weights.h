// Darknet .weights loader (spec §7): initialises one DarkNet encoder's ConvModules from a COCO
// file such as darknet53.conv.74 or yolov3.weights, overriding the checkpoint's values.
#pragma once
#include <cstddef>
#include <string>

#include "graph/config.h"
#include "graph/osmi3d_graph.h"
#include "osmi/status.h"

namespace osmi::convert {

// Header: int32 major, minor, revision, then `seen` as int64 if (major*10 + minor) >= 2 and
// major, minor < 1000, else int32 (darknet's rule, for every version triple). Body: float32 up to
// EOF; per conv in §7 walk order: bn.bias, bn.weight, bn.running_mean, bn.running_var (Cout each),
// then conv.weight [Cout][Cin][k][k]. A file that ends early loads the convs it holds in full; the
// conv it ends inside and all later ones keep the values already in `weights` (§7); trailing
// floats are ignored. Errors: a file too short for its header, one that covers no conv at all,
// a non-finite value, a negative running_var (neither is a Darknet file for this config).
// `convs_loaded` (nullable) gets the count.
Status load_darknet_weights(const std::string& path, const graph::ModelConfig& config,
                            const std::string& encoder, graph::WeightMap* weights,
                            int* convs_loaded);
Status load_darknet_buffer(const unsigned char* data, size_t size, const std::string& label,
                           const graph::ModelConfig& config, const std::string& encoder,
                           graph::WeightMap* weights, int* convs_loaded);

}  // namespace osmi::convert
