// osmi eval --model M.osmi --dataset DIR [--threads N] [--json]: the paper's metrics over an
// "osmi-synth-v1" dataset (tools/io/dataset.h), every sample run through the Pipeline exactly as
// `osmi run` runs a frame (tools/cli/frame_source.h). Spec §10.4 (IoU at the original size, mIoU =
// mean of per-sample IoUs, P@k strictly greater, in %), §11 (PML: Sinkhorn cost between the
// normalised predicted vertices and gt_polygon / [W, H] without its -1 padding rows, float64,
// reg = the model's pml_reg), §16.
#include <unistd.h>

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <nlohmann/json.hpp>
#include <stdexcept>

#include <opencv2/imgcodecs.hpp>

#include "cli/args.h"
#include "cli/commands.h"
#include "cli/frame_source.h"
#include "io/dataset.h"
#include "osmi/kernels/reference.h"
#include "osmi/kernels/sinkhorn.h"
#include "osmi/model.h"
#include "osmi/osmi_model_generated.h"
#include "osmi/pipeline.h"
#include "stats/percentile.h"

namespace osmi::cli {
namespace {

SourceNames sample_names(const std::string& id) {
  SourceNames n;
  n.prefix = "sample '" + id + "': ";
  n.image = "image";
  n.seg = "seg";
  n.llp = "h_llp";
  n.instruction = "instruction";
  n.vci = "h_vci";
  n.description = "description";
  n.ova = "ova_feats";
  n.points = "points";
  n.camera = "camera";
  n.refuse_unused = false;  // one dataset serves models with and without a branch
  return n;
}

FrameSource frame_source(const io::DatasetSample& s) {
  FrameSource f;
  f.image = s.image;
  f.seg = s.seg;
  f.llp = s.h_llp;
  f.instruction = s.instruction;
  f.vci = s.h_vci;
  f.description = s.description;
  f.ova = s.ova_feats;
  f.points = s.points;
  f.camera = s.camera;
  return f;
}

// The GT mask as foreground flags (> 127), which must be the image's size.
std::vector<uint8_t> read_gt_mask(const io::DatasetSample& s, int w, int h) {
  const std::string where = "sample '" + s.id + "': gt_mask " + s.gt_mask;
  cv::Mat m;
  try {
    m = cv::imread(s.gt_mask, cv::IMREAD_UNCHANGED);
  } catch (const cv::Exception&) {
    m.release();
  }
  if (m.empty()) throw ArgError(where + ": cannot read as a PNG image");
  if (m.depth() != CV_8U || m.channels() != 1)
    throw ArgError(where + ": expected an 8-bit single-channel mask, got " + std::to_string(m.channels()) +
                   " channel(s) of " + std::to_string(8 * m.elemSize1()) + " bits");
  if (m.cols != w || m.rows != h)
    throw ArgError(where + ": mask is " + std::to_string(m.cols) + "x" + std::to_string(m.rows) +
                   ", the image is " + std::to_string(w) + "x" + std::to_string(h));
  std::vector<uint8_t> fg(size_t(w) * h);
  for (int r = 0; r < h; ++r) {
    const uint8_t* row = m.ptr<uint8_t>(r);
    for (int c = 0; c < w; ++c) fg[size_t(r) * w + c] = row[c] > 127;
  }
  return fg;
}

// §10.4: |Y ∩ Ŷ| / |Y ∪ Ŷ|, 1 when both are empty.
double mask_iou(const uint8_t* pred, const std::vector<uint8_t>& gt, size_t* pred_area) {
  size_t inter = 0, uni = 0, area = 0;
  for (size_t i = 0; i < gt.size(); ++i) {
    const bool p = pred[i] != 0, g = gt[i] != 0;
    inter += p && g;
    uni += p || g;
    area += p;
  }
  *pred_area = area;
  return uni == 0 ? 1.0 : double(inter) / double(uni);
}

void progress(size_t done, size_t total) {
  constexpr int kWidth = 40;
  const int filled = static_cast<int>(kWidth * done / total);
  std::fprintf(stderr, "\r[%.*s%*s] %zu/%zu", filled, "########################################",
               kWidth - filled, "", done, total);
  if (done == total) std::fprintf(stderr, "\r%*s\r", kWidth + 30, "");
  std::fflush(stderr);
}

struct SampleResult {
  std::string id;
  double iou = 0, pml = 0, total_ms = 0;
  size_t mask_area = 0;  // predicted foreground pixels (0: the polygon enclosed nothing)
};

}  // namespace

int cmd_eval(const std::vector<std::string>& argv) {
  Args args(argv, {"--model", "--dataset", "--threads"}, {"--json", "--direct-conv"});
  if (!args.positional().empty()) throw ArgError("unexpected argument '" + args.positional()[0] + "'");
  const int threads = static_cast<int>(args.integer("--threads", 1, 1, 256));
  const std::string model_path = args.str("--model");
  const std::string dataset_dir = args.str("--dataset");

  std::unique_ptr<Model> model;
  Status st = Model::load(model_path, LoadOptions{}, &model);
  if (!st.ok()) throw std::runtime_error(st.message());
  const fb::ModelConfig& cfg = *model->graph().config();
  io::Dataset ds;
  st = io::read_dataset(dataset_dir, &ds);
  if (!st.ok()) throw std::runtime_error(st.message());

  // The dataset must be the model's kind of data: same frame size, point features and, when it
  // names one, the text encoder the model was trained with.
  const std::string& where = ds.json_path;
  if (ds.width != cfg.width() || ds.height != cfg.height())
    throw ArgError(where + ": width x height " + std::to_string(ds.width) + "x" + std::to_string(ds.height) +
                   " differs from the model's W x H " + std::to_string(cfg.width()) + "x" + std::to_string(cfg.height()));
  if (cfg.use_ova() && ds.d_os != cfg.d_os())
    throw ArgError(where + ": d_os " + std::to_string(ds.d_os) + " differs from the model's d_os " +
                   std::to_string(cfg.d_os()));
  if (!ds.text_encoder.empty() && !model->text_encoder().empty() && ds.text_encoder != model->text_encoder())
    throw ArgError(where + ": text_encoder '" + ds.text_encoder + "' differs from the model's '" +
                   std::string(model->text_encoder()) + "'");
  // Every sample's inputs are checked against the model before any work.
  for (const io::DatasetSample& s : ds.samples) check_frame_source(frame_source(s), *model, sample_names(s.id));

  const std::unique_ptr<TextEmbedder> llp_embedder = make_text_embedder(model->text_encoder(), cfg.d_llp());
  const std::unique_ptr<TextEmbedder> vci_embedder = make_text_embedder(model->text_encoder(), cfg.d_vci());
  PipelineOptions po;
  po.session.threads = threads;
  po.session.winograd_convs = !args.has("--direct-conv");
  po.max_image_width = ds.width;
  po.max_image_height = ds.height;
  po.want_mask = true;
  po.text_embedder = llp_embedder.get();
  std::unique_ptr<Pipeline> pipeline;
  st = Pipeline::create(*model, po, &pipeline);
  if (!st.ok()) throw std::runtime_error(st.message());

  const bool bar = isatty(STDERR_FILENO) != 0;
  std::vector<SampleResult> results;
  std::vector<double> pred(2 * size_t(cfg.n_q())), gt_norm;
  std::vector<double> ot_scratch;
  for (size_t i = 0; i < ds.samples.size(); ++i) {
    const io::DatasetSample& s = ds.samples[i];
    const SourceNames names = sample_names(s.id);
    LoadedFrame frame;
    load_frame(frame_source(s), *model, names, vci_embedder.get(), &frame);
    const auto size_ok = [&](const cv::Mat& m, const char* key) {
      if (m.cols != ds.width || m.rows != ds.height)
        throw ArgError(names.prefix + key + " is " + std::to_string(m.cols) + "x" + std::to_string(m.rows) +
                       ", dataset.json says " + std::to_string(ds.width) + "x" + std::to_string(ds.height));
    };
    size_ok(frame.image, "image");
    if (s.seg && cfg.use_seg()) size_ok(frame.seg, "seg");
    const std::vector<uint8_t> gt = read_gt_mask(s, frame.image.cols, frame.image.rows);

    FrameResult fr;
    st = pipeline->run(frame.inputs(), &fr);
    if (!st.ok()) throw std::runtime_error(names.prefix + st.message());

    SampleResult r;
    r.id = s.id;
    r.total_ms = fr.total_ms;
    r.iou = mask_iou(fr.mask, gt, &r.mask_area);
    // §11 PML in normalised coordinates: the network's Ŷ against gt_polygon / [W, H].
    const int n1 = fr.num_vertices, gt_rows = static_cast<int>(s.gt_polygon.size() / 2);
    pred.assign(fr.vertices_normalized, fr.vertices_normalized + 2 * n1);
    gt_norm.resize(s.gt_polygon.size());
    for (int k = 0; k < gt_rows; ++k) {
      gt_norm[2 * k] = s.gt_polygon[2 * k] / double(fr.width);
      gt_norm[2 * k + 1] = s.gt_polygon[2 * k + 1] / double(fr.height);
    }
    // §11: GT rows padded with -1 (SeqTR) are dropped; PML uses the n valid vertices.
    const int n2 = kernels::compact_valid_gt_vertices(gt_rows, gt_norm.data());
    if (n2 == 0) throw std::runtime_error(names.prefix + "gt_polygon has no valid vertex (every row has a negative coordinate, spec §11's -1 padding)");
    ot_scratch.resize(kernels::sinkhorn_points_scratch_doubles_simd(n1, n2));
    const kernels::SinkhornResult ot = kernels::sinkhorn_points(n1, pred.data(), n2, gt_norm.data(), cfg.pml_reg(),
                                                                1000, 1e-9, ot_scratch.data());
    if (!std::isfinite(ot.cost)) throw std::runtime_error(names.prefix + "PML is not finite");
    r.pml = ot.cost;
    results.push_back(r);
    if (bar) progress(i + 1, ds.samples.size());
  }

  const double n = double(results.size());
  double sum_iou = 0, sum_pml = 0;
  size_t above5 = 0, above7 = 0;
  std::vector<double> lat;
  for (const SampleResult& r : results) {
    sum_iou += r.iou;
    sum_pml += r.pml;
    above5 += r.iou > 0.5;  // strictly greater (§10.4, the paper's "exceeded")
    above7 += r.iou > 0.7;
    lat.push_back(r.total_ms);
  }
  const double miou = 100.0 * sum_iou / n, p5 = 100.0 * double(above5) / n, p7 = 100.0 * double(above7) / n;
  const double mean_pml = sum_pml / n, p50 = stats::percentile(lat, 0.50), p99 = stats::percentile(lat, 0.99);
  if (args.has("--json")) {
    nlohmann::json per = nlohmann::json::array();
    for (const SampleResult& r : results) per.push_back({{"id", r.id}, {"iou", r.iou}, {"pml", r.pml}, {"mask_area", r.mask_area}, {"total_ms", r.total_ms}});
    nlohmann::json j = {{"samples", results.size()},
                        {"miou", miou},
                        {"p_at_0_5", p5},
                        {"p_at_0_7", p7},
                        {"mean_pml", mean_pml},
                        {"latency_ms", {{"p50", p50}, {"p99", p99}}},
                        {"threads", threads},
                        {"dataset", ds.dir},
                        {"split", ds.split},
                        {"text_encoder", model->text_encoder().empty() ? nlohmann::json(nullptr)
                                                                       : nlohmann::json(std::string(model->text_encoder()))},
                        {"per_sample", per}};
    std::printf("%s\n", j.dump().c_str());
  } else {
    std::printf("osmi eval: %zu samples of %s%s\n", results.size(), ds.dir.c_str(),
                ds.split.empty() ? "" : (" (split " + ds.split + ")").c_str());
    std::printf("  %-10s %8.2f %%\n", "mIoU", miou);
    std::printf("  %-10s %8.2f %%\n", "P@0.5", p5);
    std::printf("  %-10s %8.2f %%\n", "P@0.7", p7);
    std::printf("  %-10s %8.6f\n", "mean PML", mean_pml);
    std::printf("  %-10s p50 %.2f ms  p99 %.2f ms  (pipeline per frame, %d thread%s)\n", "latency", p50, p99,
                threads, threads == 1 ? "" : "s");
  }
  return 0;
}

}  // namespace osmi::cli
