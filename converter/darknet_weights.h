// Darknet .weights loader (spec §7): initialises one DarkNet encoder's ConvModules from a COCO
// file such as darknet53.conv.74 or yolov3.weights, overriding the checkpoint's values.
#pragma once
#include <cstddef>
#include <string>

#include "graph/config.h"
#include "graph/osmi3d_graph.h"
#include "osmi/status.h"

namespace osmi::convert {

// Header: int32 major, minor, revision, then `seen` as int64 if (major*10 + minor) >= 2 (and both
// < 1000), else int32; a negative or >= 1000 major/minor is an unknown version. Body: float32 up to
// EOF; per conv in §7 walk order: bn.bias, bn.weight, bn.running_mean, bn.running_var (Cout each),
// then conv.weight [Cout][Cin][k][k]. A file that ends before the backbone convs (modules 0..10)
// are complete is an error; convs after them that the file does not fully cover keep the values
// already in `weights`; trailing floats are ignored. `convs_loaded` (nullable) gets the count.
Status load_darknet_weights(const std::string& path, const graph::ModelConfig& config,
                            const std::string& encoder, graph::WeightMap* weights,
                            int* convs_loaded);
Status load_darknet_buffer(const unsigned char* data, size_t size, const std::string& label,
                           const graph::ModelConfig& config, const std::string& encoder,
                           graph::WeightMap* weights, int* convs_loaded);

}  // namespace osmi::convert
