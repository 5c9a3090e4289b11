// osmi run: image (+ segmentation image) + language features + OVA features -> polygon, mask.
// Spec §2 inputs, §3 preprocessing, §10 post-processing, §16 CLI and JSON.
#include <chrono>
#include <cmath>
#include <cstdio>
#include <nlohmann/json.hpp>
#include <stdexcept>

#include "cli/args.h"
#include "cli/commands.h"
#include "cli/device_flag.h"
#include "cli/frame_source.h"
#include "io/image_io.h"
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

}  // namespace

int cmd_run(const std::vector<std::string>& argv) {
  Args args(argv,
            {"--model", "--image", "--seg", "--llp", "--instruction", "--vci", "--description", "--ova",
             "--points", "--camera", "--threads", "--budget-ms", "--mask", "--overlay", kDeviceFlag,
             kPrecisionFlag},
            {"--json", "--direct-conv"});
  if (!args.positional().empty()) throw ArgError("unexpected argument '" + args.positional()[0] + "'");
  const int threads = static_cast<int>(args.integer("--threads", 1, 1, 256));
  const double budget = args.number("--budget-ms", 0.0, 0.0, 1e7);
  const bool has_budget = args.has("--budget-ms");
  const std::string model_path = args.str("--model");
  const std::string image_path = args.str("--image");
  const Device device = parse_device(args);
  const CudaPrecision precision = parse_precision(args);

  const auto t_load = Clock::now();
  std::unique_ptr<Model> model;
  Status st = Model::load(model_path, LoadOptions{}, &model);
  if (!st.ok()) throw std::runtime_error(st.message());
  const double load_ms = ms_since(t_load);
  const fb::ModelConfig& cfg = *model->graph().config();
  const int H = cfg.height(), W = cfg.width();

  // Validate every input flag against the model before doing any work.
  FrameSource src;
  src.image = image_path;
  src.seg = args.opt("--seg");
  src.llp = args.opt("--llp");
  src.instruction = args.opt("--instruction");
  src.vci = args.opt("--vci");
  src.description = args.opt("--description");
  src.ova = args.opt("--ova");
  src.points = args.opt("--points");
  if (args.has("--camera")) {
    const std::vector<double> c = parse_triple("--camera", args.str("--camera"));
    src.camera = std::array<double, 3>{c[0], c[1], c[2]};
  }
  const SourceNames names = run_flag_names();
  check_frame_source(src, *model, names);

  // The model's own text encoder embeds the texts; the Pipeline holds one of width d_llp, and a
  // description of another width is embedded by load_frame with the second one.
  const std::unique_ptr<TextEmbedder> llp_embedder = make_text_embedder(model->text_encoder(), cfg.d_llp());
  const std::unique_ptr<TextEmbedder> vci_embedder = make_text_embedder(model->text_encoder(), cfg.d_vci());

  const auto t_pre = Clock::now();
  LoadedFrame frame;
  load_frame(src, *model, names, vci_embedder.get(), &frame);
  const double decode_ms = ms_since(t_pre);
  const cv::Mat& image = frame.image;

  PipelineOptions po;
  po.session.threads = threads;
  po.session.winograd_convs = !args.has("--direct-conv");
  po.session.device = device;
  po.session.cuda_precision = precision;
  po.max_image_width = std::max(image.cols, frame.seg.cols);
  po.max_image_height = std::max(image.rows, frame.seg.rows);
  po.want_mask = args.has("--mask") || args.has("--overlay");
  po.budget_ms = has_budget ? budget : 0.0;
  po.text_embedder = llp_embedder.get();
  std::unique_ptr<Pipeline> pipeline;
  st = Pipeline::create(*model, po, &pipeline);
  if (!st.ok()) throw std::runtime_error(st.message());
  const FrameInputs in = frame.inputs();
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
      const std::string caption = src.instruction ? *src.instruction : "h_llp: " + *src.llp;
      io::write_overlay(args.str("--overlay"), image, mask, xy, caption);
    }
  }
  const double write_ms = ms_since(t_out);
  const double pre_ms = decode_ms + fr.preprocess_ms, post_ms = fr.postprocess_ms + write_ms;
  const double total_ms = pre_ms + fr.inference.total_ms + post_ms;
  const bool met = !has_budget || total_ms <= budget;
  const float* y = fr.vertices_normalized;
  RunStats& rs = fr.inference;
  // Which text encoder embedded a text this run ("unused" when every vector came from a file).
  const bool texts = src.instruction || (cfg.use_vci() && src.description);
  const std::string text_provider = texts ? std::string(model->text_encoder()) : "unused";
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
                        {"device", pipeline->session().device_note()},
                        {"budget_ms", has_budget ? nlohmann::json(budget) : nlohmann::json(nullptr)},
                        {"deadline_met", met},
                        {"providers", {{"seg", frame.seg_provider},
                                       {"llp", frame.llp_provider},
                                       {"vci", frame.vci_provider},
                                       {"ova", frame.ova_provider},
                                       {"text", text_provider}}}};
    if (frame.cloud_points) j["point_cloud_points"] = frame.cloud_points;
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
