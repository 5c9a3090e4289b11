// osmi run: image (+ segmentation image) + language features + OVA features -> polygon, mask.
// Spec §2 inputs, §3 preprocessing, §10 post-processing, §16 CLI and JSON.
#include <chrono>
#include <opencv2/imgproc.hpp>
#include <cmath>
#include <cstdio>
#include <nlohmann/json.hpp>
#include <stdexcept>

#include "cli/args.h"
#include "cli/commands.h"
#include "io/image_io.h"
#include "io/npy.h"
#include "io/ply.h"
#include "io/seg_provider.h"
#include "osmi/model.h"
#include "osmi/osmi_model_generated.h"
#include "osmi/pipeline.h"
#include "osmi/session.h"

namespace osmi::cli {
namespace {

using Clock = std::chrono::steady_clock;
double ms_since(Clock::time_point t0) {
  return std::chrono::duration<double, std::milli>(Clock::now() - t0).count();
}

// A [d] or [1,d] vector (llp/vci) or an [rows, cols] matrix (ova), checked against the model.
std::vector<float> load_features(const std::string& flag, const std::string& path, int64_t rows,
                                 int64_t cols) {
  io::NpyArray a;
  Status s = io::read_npy(path, &a);
  if (!s.ok()) throw ArgError(flag + " " + s.message());
  bool ok;
  if (rows == 1)
    ok = (a.shape.size() == 1 && a.shape[0] == cols) ||
         (a.shape.size() == 2 && a.shape[0] == 1 && a.shape[1] == cols);
  else
    ok = a.shape.size() == 2 && a.shape[0] == rows && a.shape[1] == cols;
  if (!ok) {
    std::string got = "[";
    for (size_t i = 0; i < a.shape.size(); ++i) got += (i ? "," : "") + std::to_string(a.shape[i]);
    got += "]";
    const std::string want = rows == 1 ? "[" + std::to_string(cols) + "] or [1," + std::to_string(cols) + "]"
                                       : "[" + std::to_string(rows) + "," + std::to_string(cols) + "]";
    throw ArgError(flag + " " + path + ": shape " + got + " does not match the model's " + want);
  }
  std::vector<float> v(a.data.size());
  for (size_t i = 0; i < v.size(); ++i) {
    if (!std::isfinite(a.data[i]) || std::fabs(a.data[i]) > 3.0e38)
      throw ArgError(flag + " " + path + ": non-finite value at index " + std::to_string(i));
    v[i] = static_cast<float>(a.data[i]);
  }
  return v;
}


}  // namespace

int cmd_run(const std::vector<std::string>& argv) {
  Args args(argv,
            {"--model", "--image", "--seg", "--llp", "--instruction", "--vci", "--description", "--ova",
             "--points", "--camera", "--threads", "--budget-ms", "--mask", "--overlay"},
            {"--json"});
  if (!args.positional().empty()) throw ArgError("unexpected argument '" + args.positional()[0] + "'");
  const int threads = static_cast<int>(args.integer("--threads", 1, 1, 256));
  const double budget = args.number("--budget-ms", 0.0, 0.0, 1e7);
  const bool has_budget = args.has("--budget-ms");
  const std::string model_path = args.str("--model");
  const std::string image_path = args.str("--image");

  const auto t_load = Clock::now();
  std::unique_ptr<Model> model;
  Status st = Model::load(model_path, LoadOptions{}, &model);
  if (!st.ok()) throw std::runtime_error(st.message());
  const double load_ms = ms_since(t_load);
  const fb::ModelConfig& cfg = *model->graph().config();
  const int H = cfg.height(), W = cfg.width();

  // Validate every input flag against the model before doing any work.
  if (args.has("--llp") && args.has("--instruction")) throw ArgError("give --llp or --instruction, not both");
  if (args.has("--vci") && args.has("--description")) throw ArgError("give --vci or --description, not both");
  if (args.has("--ova") && args.has("--points")) throw ArgError("give --ova or --points, not both");
  if (args.has("--instruction"))
    throw ArgError("--instruction: this model has no text encoder; pass the instruction's embedding as --llp H.npy ([" +
                   std::to_string(cfg.d_llp()) + "] float32)");
  if (!args.has("--llp")) throw ArgError("--llp H.npy is required (instruction embedding, [" + std::to_string(cfg.d_llp()) + "])");
  if (cfg.use_vci()) {
    if (args.has("--description"))
      throw ArgError("--description: this model has no text encoder; pass the description's embedding as --vci H.npy ([" +
                     std::to_string(cfg.d_vci()) + "] float32)");
    if (!args.has("--vci")) throw ArgError("--vci H.npy is required by this model (description embedding, [" + std::to_string(cfg.d_vci()) + "])");
  } else if (args.has("--vci") || args.has("--description")) {
    throw ArgError("this model was built with use_vci=false and takes no --vci/--description");
  }
  if (cfg.use_ova()) {
    if (args.has("--points") != args.has("--camera")) throw ArgError("--points and --camera go together");
    if (args.has("--camera")) parse_triple("--camera", args.str("--camera"));  // fail before any work
    if (!args.has("--ova") && !args.has("--points"))
      throw ArgError("this model needs OVA features: --ova FEATS.npy ([" + std::to_string(cfg.n_near()) + "," +
                     std::to_string(cfg.d_os()) + "]) or --points CLOUD.ply --camera X,Y,Z");
  } else if (args.has("--ova") || args.has("--points")) {
    throw ArgError("this model was built with use_ova=false and takes no --ova/--points");
  }
  if (!cfg.use_seg() && args.has("--seg")) throw ArgError("this model was built with use_seg=false and takes no --seg");

  const auto t_pre = Clock::now();
  cv::Mat image = io::read_rgb_image("--image", image_path);
  cv::Mat seg_image;
  std::string seg_provider = "unused";
  if (cfg.use_seg()) {
    if (args.has("--seg")) {
      seg_image = io::read_rgb_image("--seg", args.str("--seg"));
      seg_provider = "file";
    } else {
      // No --seg: the built-in graph segmentation stands in for SAM (seg_provider.h), run on the
      // frame at the model's input size so segment scales match what the model saw in training.
      cv::Mat small;
      cv::resize(image, small, cv::Size(W, H), 0, 0, cv::INTER_AREA);
      seg_image = io::builtin_segmentation(small);
      seg_provider = "builtin_graph_segmentation";
    }
  }
  std::vector<float> llp = load_features("--llp", args.str("--llp"), 1, cfg.d_llp());
  std::vector<float> vci, ova;
  if (cfg.use_vci()) vci = load_features("--vci", args.str("--vci"), 1, cfg.d_vci());
  std::string ova_provider = "unused";
  size_t cloud_points = 0;
  if (cfg.use_ova() && args.has("--ova")) {
    ova = load_features("--ova", args.str("--ova"), cfg.n_near(), cfg.d_os());
    ova_provider = "npy";
  } else if (cfg.use_ova()) {
    // The PLY reader selects the nearest points itself so that only their features are decoded.
    const std::vector<double> cam = parse_triple("--camera", args.str("--camera"));
    io::PlyNearest near;
    Status ps = io::read_ply_nearest(args.str("--points"), cam.data(), static_cast<size_t>(cfg.n_near()),
                                     static_cast<size_t>(cfg.d_os()), &near);
    if (!ps.ok()) throw ArgError("--points " + ps.message());
    ova = std::move(near.features);
    cloud_points = near.num_points;
    ova_provider = "ply_nearest";
  }
  const double decode_ms = ms_since(t_pre);

  auto view = [](const cv::Mat& m) {
    ImageView v;
    v.data = m.data;
    v.width = m.cols;
    v.height = m.rows;
    v.channels = 3;
    v.stride = m.step[0];
    return v;
  };
  PipelineOptions po;
  po.session.threads = threads;
  po.max_image_width = std::max(image.cols, seg_image.cols);
  po.max_image_height = std::max(image.rows, seg_image.rows);
  po.want_mask = args.has("--mask") || args.has("--overlay");
  po.budget_ms = has_budget ? budget : 0.0;
  std::unique_ptr<Pipeline> pipeline;
  st = Pipeline::create(*model, po, &pipeline);
  if (!st.ok()) throw std::runtime_error(st.message());
  FrameInputs in;
  in.image = view(image);
  ImageView seg_view;
  if (cfg.use_seg()) {
    seg_view = view(seg_image);
    in.seg = &seg_view;
  }
  in.h_llp = llp.data();
  if (cfg.use_vci()) in.h_vci = vci.data();
  if (cfg.use_ova()) in.ova_feats = ova.data();
  FrameResult fr;
  st = pipeline->run(in, &fr);
  if (!st.ok()) throw std::runtime_error(st.message());

  const auto t_out = Clock::now();
  const int n = fr.num_vertices;
  const int ow = fr.width, oh = fr.height;
  std::vector<double> xy(fr.vertices_px, fr.vertices_px + 2 * n);
  std::vector<uint8_t> mask;
  if (po.want_mask) {
    mask.assign(fr.mask, fr.mask + size_t(ow) * oh);
    if (args.has("--mask")) io::write_mask_png(args.str("--mask"), mask, ow, oh);
    if (args.has("--overlay")) {
      // The caption says what was asked: the instruction text when given, else its vector's file.
      const std::string caption = args.has("--instruction") ? args.str("--instruction") : "h_llp: " + args.str("--llp");
      io::write_overlay(args.str("--overlay"), image, mask, xy, caption);
    }
  }
  const double write_ms = ms_since(t_out);
  const double pre_ms = decode_ms + fr.preprocess_ms, post_ms = fr.postprocess_ms + write_ms;
  const double total_ms = pre_ms + fr.inference.total_ms + post_ms;
  const bool met = !has_budget || total_ms <= budget;
  const float* y = fr.vertices_normalized;
  RunStats& rs = fr.inference;
  if (args.has("--json")) {
    nlohmann::json verts = nlohmann::json::array(), norm = nlohmann::json::array();
    for (int i = 0; i < n; ++i) {
      verts.push_back({xy[2 * i], xy[2 * i + 1]});
      norm.push_back({double(y[2 * i]), double(y[2 * i + 1])});
    }
    nlohmann::json timing = {{"total", total_ms}, {"preprocess", pre_ms}, {"decode_inputs", decode_ms},
                             {"inference", rs.total_ms}, {"postprocess", post_ms}, {"model_load", load_ms}};
    for (int s = 0; s < kNumStages; ++s)
      if (rs.stage_ms[s] > 0) timing[stage_name(s)] = rs.stage_ms[s];
    nlohmann::json j = {{"vertices", verts},
                        {"vertices_normalized", norm},
                        {"image_size", {ow, oh}},
                        {"model_input_size", {W, H}},
                        {"timing_ms", timing},
                        {"arena_bytes", pipeline->session().arena_bytes()},
                        {"threads", threads},
                        {"budget_ms", has_budget ? nlohmann::json(budget) : nlohmann::json(nullptr)},
                        {"deadline_met", met},
                        {"providers", {{"seg", seg_provider},
                                       {"llp", "npy"},
                                       {"vci", cfg.use_vci() ? "npy" : "unused"},
                                       {"ova", ova_provider}}}};
    if (cloud_points) j["point_cloud_points"] = cloud_points;
    if (po.want_mask) {
      size_t area = 0;
      for (uint8_t m : mask) area += m != 0;
      j["mask_area_pixels"] = area;
    }
    std::printf("%s\n", j.dump().c_str());
  } else {
    std::printf("vertices (pixels of the %dx%d image):", ow, oh);
    for (int i = 0; i < n; ++i) std::printf(" (%.1f,%.1f)", xy[2 * i], xy[2 * i + 1]);
    std::printf("\ntotal %.2f ms (preprocess %.2f, inference %.2f, postprocess %.2f)%s\n", total_ms, pre_ms,
                rs.total_ms, post_ms, has_budget ? (met ? ", deadline met" : ", DEADLINE MISSED") : "");
  }
  return 0;
}

}  // namespace osmi::cli
