// One frame's inputs as the user names them (files and texts), shared by `osmi run` (flags) and
// `osmi eval` (dataset samples): checked against the model, then decoded into owned buffers that a
// Pipeline can view. Spec §2 inputs, §16 alternatives (--llp | --instruction, --vci |
// --description, --ova | --points + --camera).
#pragma once
#include <array>
#include <memory>
#include <optional>
#include <string>
#include <vector>

#include <opencv2/core.hpp>

#include "osmi/model.h"
#include "osmi/pipeline.h"
#include "osmi/text_embedder.h"

namespace osmi::cli {

struct FrameSource {
  std::string image;
  std::optional<std::string> seg;  // absent: the built-in segmentation stands in for SAM
  std::optional<std::string> llp, instruction;
  std::optional<std::string> vci, description;
  std::optional<std::string> ova, points;
  std::optional<std::array<double, 3>> camera;  // with points
};

// How error messages name each input: "--llp" for osmi run, "h_llp" after the prefix
// "sample 'test_00003': " for eval.
struct SourceNames {
  std::string prefix;
  std::string image, seg, llp, instruction, vci, description, ova, points, camera;
  // Whether inputs the model does not take are an error (run) or ignored (eval: one dataset
  // serves models with and without a branch).
  bool refuse_unused = true;
};
SourceNames run_flag_names();

// The embedder for the model's recorded text encoder at width `dim`, or null when it has none.
std::unique_ptr<TextEmbedder> make_text_embedder(std::string_view text_encoder, int dim);

// Which alternatives are given, against the model: exactly one of each pair the model uses,
// texts only when it records a text encoder (else the refusal names the vector it needs), no
// empty or wordless text. Throws ArgError naming the input. Reads no file.
void check_frame_source(const FrameSource& src, const Model& model, const SourceNames& names);

struct LoadedFrame {
  cv::Mat image, seg;
  std::vector<float> llp, vci, ova;
  std::string instruction, description;  // embedded by the Pipeline's text embedder
  const char* seg_provider = "unused";   // file | builtin_graph_segmentation | unused
  const char* llp_provider = "npy";      // npy | <text encoder name>
  const char* vci_provider = "unused";
  const char* ova_provider = "unused";   // npy | ply_nearest | unused
  size_t cloud_points = 0;
  ImageView image_view, seg_view;
  // Views into this frame (valid while it lives and is not moved).
  FrameInputs inputs();
};

// Decodes a checked source. `vci_embedder` embeds the description here when the model's d_vci
// differs from d_llp (the Pipeline holds one embedder, of width d_llp). Throws ArgError naming
// the input (missing file, bad PNG, wrong .npy shape, non-finite value, ...).
void load_frame(const FrameSource& src, const Model& model, const SourceNames& names,
                const TextEmbedder* vci_embedder, LoadedFrame* out);

}  // namespace osmi::cli
