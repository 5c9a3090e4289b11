// Reader for the "osmi-synth-v1" evaluation dataset (models/synth_data.py writes it; `osmi eval`
// reads it; spec §16). DIR/dataset.json:
//   {"format": "osmi-synth-v1", "split": "test", "width": W, "height": H, "d_os": D,
//    "text_encoder": "osmi-hash-v1" | null, "samples": [sample, ...]}
// sample: {"id": "test_00000", "image": PATH, "seg": PATH, "gt_mask": PATH,
//          "gt_polygon": [[x, y], ...] (pixels of the W x H image),
//          "instruction": TEXT | "h_llp": NPY, "description": TEXT | "h_vci": NPY,
//          "points": PLY + "camera": [x, y, z] | "ova_feats": NPY, ...other keys ignored}
// PATHs are relative to DIR (absolute ones are taken as they are). A null value counts as absent.
// Which alternatives a sample must give depends on the model (tools/cli/frame_source.h checks);
// this reader checks the JSON's structure, every type and that every named file exists, and
// reports the first problem as one line naming the sample id and the key.
#pragma once
#include <array>
#include <optional>
#include <string>
#include <vector>

#include "osmi/status.h"

namespace osmi::io {

inline constexpr const char* kDatasetFormat = "osmi-synth-v1";

struct DatasetSample {
  std::string id;
  std::string image, gt_mask;  // paths joined with the dataset directory
  std::optional<std::string> seg, h_llp, instruction, h_vci, description, ova_feats, points;
  std::optional<std::array<double, 3>> camera;
  std::vector<double> gt_polygon;  // [n][2] in pixels, n >= 3
};

struct Dataset {
  std::string dir, json_path;
  std::string split;         // "" when absent
  std::string text_encoder;  // "" when absent or null
  int width = 0, height = 0, d_os = 0;
  std::vector<DatasetSample> samples;
};

Status read_dataset(const std::string& dir, Dataset* out);

}  // namespace osmi::io
