// The osmi-convert pipeline (spec §16): checkpoint -> checks -> optional Darknet init -> graph
// with folded BN -> memory plan -> .osmi file.
#pragma once
#include <cstdint>
#include <string>

#include "arena_planner.h"
#include "graph/ir.h"
#include "osmi/status.h"

namespace osmi::convert {

struct ConvertOptions {
  std::string weights;      // safetensors checkpoint (required unless plan_only)
  std::string config;       // config JSON; wins over the checkpoint metadata
  std::string darknet_img;  // optional Darknet .weights for sbae.vis_enc_img
  std::string darknet_seg;  // optional Darknet .weights for sbae.vis_enc_seg
  std::string output;       // .osmi path (required unless plan_only)
  // Build and plan, write nothing. Needs --config or --weights; a checkpoint, when given, is
  // still fully checked. Plans the paper config from its JSON alone.
  bool plan_only = false;
  // Arena plan for sequential execution only: the two DarkNets may share bytes, so the runtime
  // runs them one after the other (smaller arena: 71 vs 118 MB for the paper config). Default:
  // their buffers are kept apart so that a session with 2 threads runs them side by side.
  bool sequential_plan = false;
  // Also store each Winograd conv's transformed weights (weight_packing.h add_winograd_weights):
  // a bigger file, no conversion and no converted copy at Session create.
  bool winograd_weights = false;
};

struct ConvertSummary {
  uint64_t params = 0;
  uint64_t macs = 0;
  uint64_t arena_bytes = 0;
  uint64_t lower_bound_bytes = 0;
  uint64_t weights_bytes = 0;
  uint64_t file_bytes = 0;
  size_t ops = 0;
  size_t tensors = 0;
  std::string text_encoder;  // recorded offline text encoder; empty = none
  bool concurrent_branches = false;  // the plan keeps the two DarkNets' buffers apart
  int winograd_weights = 0;  // Conv2d ops given a stored Winograd transform
  // Convs taken from --darknet-img / --darknet-seg, of how many (total 0: no such file).
  int darknet_img_convs = 0, darknet_img_convs_total = 0;
  int darknet_seg_convs = 0, darknet_seg_convs_total = 0;
};

// Plans the graph's arena and checks the plan with the independent overlap checker.
Status plan_graph(const graph::Graph& g, GraphLifetimes* lifetimes, ArenaPlan* plan,
                  bool concurrent_branches = true);

Status convert(const ConvertOptions& options, ConvertSummary* summary);

// One-line human summary of a conversion.
std::string summary_line(const ConvertOptions& options, const ConvertSummary& s);

}  // namespace osmi::convert
