// Point-cloud input for OVA (spec §2 row 5, issue 3): reads a PLY file (ascii 1.0 or
// binary_little_endian 1.0) whose `vertex` element carries x, y, z and a per-point feature vector
// f0 .. f{d-1} (any scalar PLY type; OpenScene features are float), selects the k points nearest
// to the camera centre (ties by lower index) and returns only their features. The file is mmapped
// and only the selected points' features are decoded, so a 1M-point, 768-d cloud (3 GB) costs one
// scan of the coordinates. Other elements (faces, ...) may appear before or after `vertex`.
#pragma once
#include <cstdint>
#include <string>
#include <vector>

#include "osmi/status.h"

namespace osmi::io {

struct PlyNearest {
  size_t num_points = 0;
  std::vector<uint32_t> indices;  // k point indices, ascending (distance, index)
  std::vector<float> features;    // [k][d], row i = features of indices[i]
};

Status read_ply_nearest(const std::string& path, const double camera[3], size_t k, size_t d,
                        PlyNearest* out);

}  // namespace osmi::io
