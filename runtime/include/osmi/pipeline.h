// The whole OSMI-3D frame pipeline as a library, for a robot process that never touches files:
// load a Model once, create a Pipeline, then per frame hand over memory (camera image, SAM label
// image, language vectors or texts, OVA features or a point cloud) and get the polygon in the
// original image's pixels plus its mask. Spec §2 (inputs), §3 (preprocessing), §10 (polygon,
// even-odd mask). All buffers are sized at create(); Pipeline::run performs no heap allocation.
//
// Threads: a Pipeline is one frame at a time (its Session and buffers are its own). run() from a
// second thread while one is in progress returns kInvalidArgument ("... in progress") instead of
// mixing two frames; use one Pipeline per thread (they may share a Model). Lifetime: the Model
// must outlive the Pipeline (model.h).
#pragma once
#include <cstddef>
#include <cstdint>
#include <memory>
#include <string_view>

#include "osmi/model.h"
#include "osmi/session.h"
#include "osmi/status.h"
#include "osmi/text_embedder.h"

namespace osmi {

struct ImageView {
  const uint8_t* data = nullptr;  // RGB or RGBA (alpha ignored), 8-bit, row-major
  int width = 0, height = 0;
  int channels = 3;               // 3 or 4
  size_t stride = 0;              // bytes per row; 0 = width * channels
};

struct PointCloudView {
  const float* xyz = nullptr;       // point i at xyz[i * xyz_stride + {0,1,2}]
  size_t count = 0;
  size_t xyz_stride = 3;
  const float* features = nullptr;  // point i's d_os features at features[i * feature_stride]
  size_t feature_stride = 0;        // 0 = d_os
};

struct FrameInputs {
  ImageView image;
  const ImageView* seg = nullptr;   // required when the model uses the segmentation branch
  // Language side: a vector of the model's width, or a text for the pipeline's TextEmbedder.
  const float* h_llp = nullptr;
  std::string_view instruction;
  const float* h_vci = nullptr;
  std::string_view description;
  // OVA: [N_near][d_os] features, or a cloud + camera centre (the N_near nearest points are used).
  const float* ova_feats = nullptr;
  const PointCloudView* cloud = nullptr;
  double camera[3] = {0, 0, 0};
};

struct PipelineOptions {
  SessionOptions session;
  // Largest frame (width x height) the pipeline will be given; sizes the resize and mask buffers.
  int max_image_width = 0, max_image_height = 0;  // 0: the model's W x H
  bool want_mask = true;
  double budget_ms = 0;          // > 0: FrameResult::deadline_met compares the total against it
  bool deadline_is_error = false;  // with budget_ms: a missed deadline returns kDeadlineExceeded
  // Text provider for instruction/description texts; not owned. Null: texts are refused. It must
  // match the model: the encoder the model records (Model::text_encoder()) by name; a model that
  // records none takes only a caller's own embedder (a name that is not a built-in encoder, e.g. a
  // client of the ada-002 service it was trained with). Its vectors are checked to be finite.
  const TextEmbedder* text_embedder = nullptr;
};

// The model's input contract in plain types (no FlatBuffers headers needed by callers).
struct ModelInputs {
  int width = 0, height = 0;         // network input W x H (spec "W", "H")
  int d_llp = 0, d_vci = 0, d_os = 0, n_near = 0, n_vertices = 0;
  bool use_seg = true, use_vci = true, use_ova = true;
  double pixel_scale = 1.0;
};
ModelInputs model_inputs(const Model& model);

struct FrameResult {
  int num_vertices = 0;
  const float* vertices_normalized = nullptr;  // [n][2] (u, v) exactly as the network output them
  const double* vertices_px = nullptr;         // [n][2] in pixels of the original image
  const uint8_t* mask = nullptr;               // [height][width] 0/255 at the original size
  int width = 0, height = 0;
  double preprocess_ms = 0, postprocess_ms = 0, total_ms = 0;
  RunStats inference;
  bool deadline_met = true;                    // the frame's budget and the inference's (both)
  size_t cloud_points = 0;                     // points scanned for OVA (0: features given)
};

class Pipeline {
 public:
  static Status create(const Model& model, const PipelineOptions& options,
                       std::unique_ptr<Pipeline>* out);
  ~Pipeline();
  Pipeline(const Pipeline&) = delete;
  Pipeline& operator=(const Pipeline&) = delete;

  // `out` and `result` must not be null (a null one is kInvalidArgument). Views in `result` stay
  // valid until the next run. Give each language input as a vector or a text, not both. On
  // kDeadlineExceeded (either budget, see deadline_met) `result` is complete; on any other error
  // it is unspecified. A non-finite network output (inputs far outside any trained range) is an
  // error, never a result.
  Status run(const FrameInputs& inputs, FrameResult* result);
  const Session& session() const;

 private:
  Pipeline();
  struct Impl;
  std::unique_ptr<Impl> impl_;
};

}  // namespace osmi
