#include "convert.h"

#include <cstdio>

#include "checkpoint.h"
#include "darknet_weights.h"
#include "graph/osmi3d_graph.h"
#include "graph/weight_spec.h"
#include "model_writer.h"
#include "osmi/container_writer.h"
#include "osmi/format.h"
#include "safetensors.h"
#include "weight_packing.h"

namespace osmi::convert {
namespace {

std::string grouped(uint64_t v) {
  std::string s = std::to_string(v), out;
  for (size_t i = 0; i < s.size(); ++i) {
    if (i && (s.size() - i) % 3 == 0) out += ',';
    out += s[i];
  }
  return out;
}

}  // namespace

Status plan_graph(const graph::Graph& g, GraphLifetimes* lifetimes, ArenaPlan* plan,
                  bool concurrent_branches) {
  *lifetimes = graph_lifetimes(g, concurrent_branches);
  *plan = plan_arena(lifetimes->lifetimes, format::kArenaAlignment);
  return check_plan(lifetimes->lifetimes, *plan);
}

Status convert(const ConvertOptions& o, ConvertSummary* summary) {
  graph::ModelConfig config;
  graph::WeightMap weights;
  graph::Graph g;
  if (o.plan_only) {
    if (o.config.empty() && o.weights.empty())
      return Status(StatusCode::kInvalidArgument, "--plan-only needs --config or --weights");
  } else if (o.weights.empty()) {
    return Status(StatusCode::kInvalidArgument, "--weights is required");
  } else if (o.output.empty()) {
    return Status(StatusCode::kInvalidArgument, "-o is required");
  }

  // With --weights the checkpoint is always fully checked, even for --plan-only.
  const bool read_weights = !o.weights.empty();
  std::string text_encoder;
  int darknet_img_convs = 0, darknet_img_convs_total = 0, darknet_seg_convs = 0, darknet_seg_convs_total = 0;
  if (read_weights) {
    st::File file;
    Status s = st::File::open(o.weights, &file);
    if (!s.ok()) return s;
    if (!(s = resolve_config(file, o.config, &config)).ok()) return s;
    if (!(s = resolve_text_encoder(file, &text_encoder)).ok()) return Status(s.code(), o.weights + ": " + s.message());
    if (!(s = read_checkpoint(file, config, &weights)).ok())
      return Status(s.code(), o.weights + ": " + s.message());
  } else {
    Status s = graph::load_config_file(o.config, &config);
    if (!s.ok()) return s;
  }

  if (!o.darknet_img.empty() || !o.darknet_seg.empty()) {
    if (!read_weights)
      return Status(StatusCode::kInvalidArgument, "--darknet-img/--darknet-seg need --weights");
    if (!o.darknet_seg.empty() && !config.use_seg)
      return Status(StatusCode::kInvalidArgument,
                    "--darknet-seg given but the config has use_seg = false (no sbae.vis_enc_seg)");
    // A file that ends early is allowed (§7); the summary line says how many convs each covered.
    const int total = static_cast<int>(graph::darknet_convs(config, "sbae.vis_enc_img").size());
    if (!o.darknet_img.empty()) {
      Status s = load_darknet_weights(o.darknet_img, config, "sbae.vis_enc_img", &weights, &darknet_img_convs);
      if (!s.ok()) return s;
      darknet_img_convs_total = total;
    }
    if (!o.darknet_seg.empty()) {
      Status s = load_darknet_weights(o.darknet_seg, config, "sbae.vis_enc_seg", &weights, &darknet_seg_convs);
      if (!s.ok()) return s;
      darknet_seg_convs_total = total;
    }
  }

  Status s = graph::build_osmi3d_graph(config, read_weights ? &weights : nullptr, &g);
  if (!s.ok()) return s;
  weights.clear();  // the graph holds its own (folded) copies
  int winograd_added = 0;
  if (o.winograd_weights && !(s = add_winograd_weights(&g, &winograd_added)).ok()) return s;
  if (!(s = pack_weights(&g)).ok()) return s;

  GraphLifetimes lifetimes;
  ArenaPlan plan;
  if (!(s = plan_graph(g, &lifetimes, &plan, !o.sequential_plan)).ok()) return s;

  ConvertSummary sum;
  sum.params = g.param_count;
  sum.macs = graph::graph_macs(g);
  sum.arena_bytes = plan.arena_bytes;
  sum.lower_bound_bytes = plan.lower_bound_bytes;
  sum.ops = g.ops.size();
  sum.tensors = g.tensors.size();
  sum.text_encoder = text_encoder;
  sum.concurrent_branches = lifetimes.branches;
  sum.winograd_weights = winograd_added;
  sum.darknet_img_convs = darknet_img_convs;
  sum.darknet_img_convs_total = darknet_img_convs_total;
  sum.darknet_seg_convs = darknet_seg_convs;
  sum.darknet_seg_convs_total = darknet_seg_convs_total;
  for (const graph::Tensor& t : g.tensors)
    if (t.kind == graph::TensorKind::Weight)
      sum.weights_bytes = format::align_up(sum.weights_bytes, format::kDataAlignment) + t.bytes();
  sum.weights_bytes = format::align_up(sum.weights_bytes, format::kDataAlignment);  // as written

  if (!o.plan_only) {
    SerializedModel model;
    if (!(s = serialize_model(g, lifetimes, plan, &model, text_encoder)).ok()) return s;
    if (!(s = write_container(o.output, model.flatbuffer.data(), model.flatbuffer.size(),
                              model.data.data(), model.data.size())).ok())
      return s;
    sum.weights_bytes = model.data.size();
    sum.file_bytes = format::align_up(format::kHeaderSize + model.flatbuffer.size(),
                                      format::kDataAlignment) + model.data.size();
  }
  *summary = sum;
  return Status::Ok();
}

// ", Darknet img 52/58 convs (the rest from the checkpoint)": what a --darknet-* file covered.
static std::string darknet_note(const char* which, int loaded, int total) {
  if (total == 0) return "";
  return std::string(", Darknet ") + which + " " + std::to_string(loaded) + "/" + std::to_string(total) + " convs" +
         (loaded < total ? " (the rest from the checkpoint)" : "");
}

std::string summary_line(const ConvertOptions& o, const ConvertSummary& s) {
  char ratio[32];
  std::snprintf(ratio, sizeof(ratio), "%.3f",
                s.lower_bound_bytes ? static_cast<double>(s.arena_bytes) / s.lower_bound_bytes : 0.0);
  std::string head = o.plan_only ? "plan only" : "wrote " + o.output;
  return "osmi-convert: " + head + ": " + grouped(s.params) + " params, " + grouped(s.macs) +
         " MACs, " + std::to_string(s.ops) + " ops, arena " + grouped(s.arena_bytes) +
         " B vs lower bound " + grouped(s.lower_bound_bytes) + " B (" + ratio + "x), weights " +
         grouped(s.weights_bytes) + " B" +
         (s.concurrent_branches ? ", DarkNets planned to run side by side" : "") +
         (s.winograd_weights ? ", Winograd weights of " + std::to_string(s.winograd_weights) + " convs stored" : "") +
         (s.text_encoder.empty() ? "" : ", text encoder " + s.text_encoder) +
         darknet_note("img", s.darknet_img_convs, s.darknet_img_convs_total) +
         darknet_note("seg", s.darknet_seg_convs, s.darknet_seg_convs_total);
}

}  // namespace osmi::convert
