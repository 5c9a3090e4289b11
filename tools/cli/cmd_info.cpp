// osmi info M.osmi [--json]: what a converted model contains and what it costs to run.
#include <cstdio>
#include <nlohmann/json.hpp>
#include <stdexcept>

#include "cli/args.h"
#include "cli/commands.h"
#include "cli/graph_stats.h"
#include "osmi/format.h"
#include "osmi/model.h"
#include "osmi/osmi_model_generated.h"
#include "osmi/session.h"

namespace osmi::cli {

int cmd_info(const std::vector<std::string>& argv) {
  Args args(argv, {"--model"}, {"--json", "--no-verify-checksum"});
  std::string path;
  if (args.opt("--model")) path = *args.opt("--model");
  if (args.positional().size() == 1 && path.empty()) path = args.positional()[0];
  else if (!args.positional().empty()) throw ArgError("expected one model file, got extra argument '" + args.positional().back() + "'");
  if (path.empty()) throw ArgError("usage: osmi info M.osmi [--json]");

  LoadOptions lo;
  lo.verify_checksum = !args.has("--no-verify-checksum");
  std::unique_ptr<Model> model;
  Status s = Model::load(path, lo, &model);
  if (!s.ok()) throw std::runtime_error(s.message());
  const fb::Model& g = model->graph();
  const fb::ModelConfig* c = g.config();
  const uint64_t macs = graph_macs(g);

  nlohmann::json ops = nlohmann::json::array();
  std::map<std::string, uint64_t> stage_macs;
  for (const fb::Op* op : *g.ops()) {
    const uint64_t om = op_macs(g, *op);
    const char* stage = stage_name(static_cast<int>(op->stage()));
    stage_macs[stage] += om;
    ops.push_back({{"name", op->name() ? op->name()->str() : ""},
                   {"type", fb::EnumNameOpOptions(op->options_type())},
                   {"stage", stage},
                   {"macs", om}});
  }
  nlohmann::json io_in = nlohmann::json::array(), io_out = nlohmann::json::array();
  auto shape_of = [&](int t) {
    std::vector<int64_t> sh;
    for (int64_t d : *g.tensors()->Get(static_cast<flatbuffers::uoffset_t>(t))->shape()) sh.push_back(d);
    return sh;
  };
  for (int t : *g.inputs()) io_in.push_back({{"name", g.tensors()->Get(t)->name()->str()}, {"shape", shape_of(t)}});
  for (int t : *g.outputs()) io_out.push_back({{"name", g.tensors()->Get(t)->name()->str()}, {"shape", shape_of(t)}});

  const uint64_t arena = g.plan()->arena_bytes(), lower = g.plan()->lower_bound_bytes();
  int wino_tensors = 0;
  const uint64_t wino_bytes = winograd_weight_bytes(g, &wino_tensors);
  nlohmann::json j = {
      {"file", path},
      {"file_bytes", model->file_size()},
      {"schema_version", g.schema_version()},
      {"producer", g.producer() ? g.producer()->str() : ""},
      // null when the model has no text encoder (it then takes h_llp/h_vci vectors only)
      {"text_encoder", model->text_encoder().empty() ? nlohmann::json(nullptr)
                                                     : nlohmann::json(std::string(model->text_encoder()))},
      {"config", {{"H", c->height()}, {"W", c->width()}, {"w0", c->w0()}, {"d_sbae", c->d_sbae()},
                  {"d", c->d()}, {"N_q", c->n_q()}, {"use_vci", c->use_vci()},
                  {"use_ova", c->use_ova()}, {"use_seg", c->use_seg()},
                  {"pixel_scale", c->pixel_scale()}}},
      {"num_ops", g.ops()->size()},
      {"num_tensors", g.tensors()->size()},
      {"param_count", g.param_count()},
      {"weight_scalars", weight_scalars(g)},
      {"macs", macs},
      {"macs_recorded", g.macs()},
      {"macs_by_stage", stage_macs},
      {"arena_bytes", arena},
      {"arena_lower_bound_bytes", lower},
      {"arena_over_lower_bound", lower ? double(arena) / double(lower) : 0.0},
      {"session_arena_bytes", model->arena_bytes()},
      {"weights_bytes", model->data_size()},
      {"winograd_weight_bytes", wino_bytes},
      {"winograd_weight_tensors", wino_tensors},
      {"inputs", io_in},
      {"outputs", io_out},
      {"ops", ops},
  };
  if (args.has("--json")) {
    std::printf("%s\n", j.dump().c_str());
    return 0;
  }
  std::printf("%s: %s, schema v%u\n", path.c_str(), j["producer"].get<std::string>().c_str(), g.schema_version());
  std::printf("config       %dx%d  w0=%d  d_sbae=%d  d=%d  N_q=%d  vci=%d ova=%d seg=%d\n", c->width(),
              c->height(), c->w0(), c->d_sbae(), c->d(), c->n_q(), c->use_vci(), c->use_ova(), c->use_seg());
  std::printf("text encoder %s\n", model->text_encoder().empty() ? "none (needs h_llp/h_vci vectors)"
                                                               : std::string(model->text_encoder()).c_str());
  std::printf("ops          %u   tensors %u\n", g.ops()->size(), g.tensors()->size());
  std::printf("parameters   %llu (checkpoint), %llu weight scalars after BN folding\n",
              (unsigned long long)g.param_count(), (unsigned long long)weight_scalars(g));
  std::printf("MACs         %llu (%.3f G)\n", (unsigned long long)macs, macs / 1e9);
  for (const auto& [st, v] : stage_macs) std::printf("  %-12s %llu\n", st.c_str(), (unsigned long long)v);
  std::printf("arena        %llu bytes (lower bound %llu, ratio %.3f); session needs %zu\n",
              (unsigned long long)arena, (unsigned long long)lower, lower ? double(arena) / lower : 0.0,
              model->arena_bytes());
  std::printf("weights      %zu bytes", model->data_size());
  if (wino_tensors)
    std::printf(" (%llu of them the stored Winograd transforms of %d convs)", (unsigned long long)wino_bytes,
                wino_tensors);
  std::printf("\n");
  for (const auto& x : io_in) std::printf("input        %s %s\n", x["name"].get<std::string>().c_str(), x["shape"].dump().c_str());
  for (const auto& x : io_out) std::printf("output       %s %s\n", x["name"].get<std::string>().c_str(), x["shape"].dump().c_str());
  return 0;
}

}  // namespace osmi::cli
