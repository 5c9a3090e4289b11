// End to end: osmi-convert output loads in the runtime (Model::load verifies checksum, schema and
// semantics) and runs; against the committed tiny golden and, when PyTorch is available, against
// a demo-config checkpoint + golden generated live. Tolerance: spec §13, vertices max|d| <= 1e-4.
#include <gtest/gtest.h>

#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <filesystem>
#include <fstream>

#include <map>
#include <nlohmann/json.hpp>

#include "checkpoint.h"
#include "convert.h"
#include "graph/osmi3d_graph.h"
#include "graph/weight_spec.h"
#include "osmi/model.h"
#include "osmi/osmi_model_generated.h"
#include "osmi/kernels/dispatch.h"
#include "osmi/session.h"
#include "safetensors.h"
#include "for_each_backend.h"
#include "test_util.h"

namespace osmi::convert {
namespace {

namespace fs = std::filesystem;

Status convert_file(const std::string& weights, const std::string& out, ConvertSummary* sum,
                    const std::string& config = "") {
  ConvertOptions o;
  o.weights = weights;
  o.output = out;
  o.config = config;
  return convert(o, sum);
}

// Runs the model on the golden's inputs and returns max |vertices - golden vertices|; the
// runtime's vertices go to `ours` when given.
double max_vertex_error(const std::string& model_path, const std::string& golden_path,
                        std::vector<float>* ours = nullptr, const SessionOptions& so = {}) {
  std::unique_ptr<Model> model;
  Status s = Model::load(model_path, LoadOptions{}, &model);
  EXPECT_TRUE(s.ok()) << s.message();
  if (!s.ok()) return INFINITY;
  std::unique_ptr<Session> session;
  s = Session::create(*model, so, &session);
  EXPECT_TRUE(s.ok()) << s.message();
  if (!s.ok()) return INFINITY;
  st::File golden;
  s = st::File::open(golden_path, &golden);
  EXPECT_TRUE(s.ok()) << s.message();
  if (!s.ok()) return INFINITY;
  for (const char* name : {"img", "seg", "h_llp", "h_vci", "ova_feats"}) {
    const st::TensorView* t = golden.find(name);
    if (model->find_tensor(name) < 0) {
      EXPECT_EQ(t, nullptr) << name << " is in the golden but not an input of the model";
      continue;
    }
    EXPECT_NE(t, nullptr) << name;
    if (!t) return INFINITY;
    const std::vector<float> v = st::to_f32(*t);  // batch dim 1 dropped: same element order
    s = session->set_input(name, v.data(), v.size());
    EXPECT_TRUE(s.ok()) << s.message();
  }
  s = session->run();
  EXPECT_TRUE(s.ok()) << s.message();
  if (!s.ok()) return INFINITY;
  size_t n = 0;
  const float* y = session->output_data("vertices", &n);
  const std::vector<float> want = st::to_f32(*golden.find("vertices"));
  EXPECT_EQ(n, want.size());
  if (!y || n != want.size()) return INFINITY;
  if (ours) ours->assign(y, y + n);
  double err = 0;
  for (size_t i = 0; i < n; ++i) err = std::max(err, std::abs(double(y[i]) - want[i]));
  return err;
}

TEST(ConvertE2E, RandomTinyCheckpointConvertsLoadsAndRuns) {
  const graph::ModelConfig c = testing::load_named_config("tiny");
  const std::string dir = testing::temp_dir("e2e");
  const std::string ck = dir + "/tiny.safetensors", out = dir + "/tiny.osmi";
  ASSERT_TRUE(st::write_file(ck, testing::random_checkpoint(c, 11, true), testing::config_metadata(c)).ok());
  ConvertSummary sum;
  Status s = convert_file(ck, out, &sum);
  ASSERT_TRUE(s.ok()) << s.message();
  EXPECT_EQ(sum.params, 243828u);
  EXPECT_EQ(fs::file_size(out), sum.file_bytes);

  std::unique_ptr<Model> model;
  s = Model::load(out, LoadOptions{}, &model);
  ASSERT_TRUE(s.ok()) << s.message();
  const fb::Model& g = model->graph();
  EXPECT_EQ(g.producer()->str(), "osmi-convert 0.1.0");
  EXPECT_EQ(g.param_count(), 243828u);
  EXPECT_EQ(g.macs(), sum.macs);
  EXPECT_EQ(g.plan()->arena_bytes(), sum.arena_bytes);
  EXPECT_EQ(g.plan()->lower_bound_bytes(), sum.lower_bound_bytes);
  EXPECT_EQ(g.config()->width(), 64);
  EXPECT_EQ(g.outputs()->size(), 1u);
  for (const fb::Tensor* t : *g.tensors()) {
    if (t->kind() == fb::TensorKind::Weight) {
      EXPECT_EQ(t->offset() % 64, 0u) << t->name()->str();
    }
  }

  std::unique_ptr<Session> session;
  ASSERT_TRUE(Session::create(*model, SessionOptions{}, &session).ok());
  for (int i : *g.inputs()) {
    const fb::Tensor* t = g.tensors()->Get(i);
    std::vector<float> v(t->size() / 4);
    for (size_t k = 0; k < v.size(); ++k) v[k] = 0.5f * std::sin(0.37f * k);
    ASSERT_TRUE(session->set_input(t->name()->str(), v.data(), v.size()).ok());
  }
  s = session->run();
  ASSERT_TRUE(s.ok()) << s.message();
  size_t n = 0;
  const float* y = session->output_data("vertices", &n);
  ASSERT_EQ(n, 20u);
  for (size_t i = 0; i < n; ++i) {
    EXPECT_GT(y[i], 0.f);
    EXPECT_LT(y[i], 1.f);
  }
}

TEST(ConvertE2E, CommittedTinyGolden) {
  const std::string dir = testing::repo_path("tests/data/e2e_tiny");
  if (!fs::exists(dir + "/checkpoint.safetensors") || !fs::exists(dir + "/golden.safetensors"))
    GTEST_SKIP() << "tests/data/e2e_tiny/{checkpoint,golden}.safetensors not committed yet";
  const std::string out = testing::temp_dir("golden") + "/tiny.osmi";
  ConvertSummary sum;
  Status s = convert_file(dir + "/checkpoint.safetensors", out, &sum);
  ASSERT_TRUE(s.ok()) << s.message();
  const double err = max_vertex_error(out, dir + "/golden.safetensors");
  std::printf("[e2e] tiny golden: max |vertices - golden| = %.3g\n", err);
  EXPECT_LE(err, 1e-4);
  // Every backend path meets spec §13 against the golden: the reference kernels (packed file
  // unpacked at create) and the optimized kernels on every ISA at 1, 2 and 3 threads, which
  // must agree bit for bit across thread counts (the kernels' guarantee).
  testing::for_each_backend([&](const SessionOptions& so, const std::string& what, std::vector<float>* v) {
    const double e = max_vertex_error(out, dir + "/golden.safetensors", v, so);
    std::printf("[e2e] tiny golden, %s: %.3g\n", what.c_str(), e);
    EXPECT_LE(e, 1e-4) << what;
  });
}

#ifdef OSMI_HAVE_TORCH
// Runs tests/converter/live_reference.py for `config` (checkpoint seed 5 in `dtype`, golden seed
// 6, a float64 run of the same model, models/count.py's counts), converts the checkpoint and checks:
//  * params, MACs and every §8 row equal the PyTorch counter's, and the state_dict entry count;
//  * runtime vs float64 PyTorch <= 1e-4 (spec §13), and runtime vs the float32 golden <= 1e-4
//    plus the golden's own deviation from float64. Why both: the float32 golden of a deep random
//    model carries its own rounding error (MEASURED ~1.1e-4 at the demo config with an earlier
//    checkpoint generator, while the runtime, accumulating in double, stayed ~1.4e-5 from float64).
void live_round_trip(const std::string& config, const std::string& tag,
                     const std::string& dtype = "f32", bool every_backend = false) {
  const std::string dir = testing::temp_dir("live_" + tag);
  const std::string cmd = std::string(OSMI_PYTHON) + " " +
                          testing::repo_path("tests/converter/live_reference.py") + " " + config +
                          " " + dir + " --dtype " + dtype;
  ASSERT_EQ(std::system(cmd.c_str()), 0) << cmd;
  const std::string ck = dir + "/ck.safetensors", golden = dir + "/golden.safetensors";

  std::ifstream count_file(dir + "/counts.json");
  const nlohmann::json ref = nlohmann::json::parse(count_file, nullptr, false);
  ASSERT_FALSE(ref.is_discarded()) << dir << "/counts.json";
  graph::ModelConfig c;
  {
    st::File f;
    ASSERT_TRUE(st::File::open(ck, &f).ok());
    ASSERT_TRUE(resolve_config(f, "", &c).ok());
  }
  graph::Graph shapes;
  ASSERT_TRUE(graph::build_osmi3d_graph(c, nullptr, &shapes).ok());
  std::map<std::string, std::pair<uint64_t, uint64_t>> rows;
  const std::vector<graph::WeightSpec> expected = graph::expected_weights(c);
  size_t buffers = 0;
  for (const graph::WeightSpec& w : expected) {
    if (w.trainable) rows[graph::module_row(w.name)].first += static_cast<uint64_t>(w.numel());
    if (!w.trainable) ++buffers;
  }
  for (const graph::Op& op : shapes.ops)
    rows[graph::module_row(op.name)].second += graph::op_macs(shapes, op);
  for (const auto& row : ref.at("rows")) {
    const std::string m = row.at("module").get<std::string>();
    EXPECT_EQ(rows[m].first, row.at("params").get<uint64_t>()) << tag << " " << m;
    EXPECT_EQ(rows[m].second, row.at("macs").get<uint64_t>()) << tag << " " << m;
  }
  // state_dict entries = expected keys + one num_batches_tracked per BN (2 running buffers each).
  EXPECT_EQ(expected.size() + buffers / 2, ref.at("state_dict_entries").get<size_t>()) << tag;

  const std::string out = dir + "/m.osmi";
  ConvertSummary sum;
  Status s = convert_file(ck, out, &sum);
  ASSERT_TRUE(s.ok()) << s.message();
  EXPECT_EQ(sum.params, ref.at("params").get<uint64_t>());
  EXPECT_EQ(sum.macs, ref.at("macs").get<uint64_t>());
  std::vector<float> ours;
  const double err32 = max_vertex_error(out, golden, &ours);
  st::File g;
  ASSERT_TRUE(st::File::open(golden, &g).ok());
  const std::vector<float> f32 = st::to_f32(*g.find("vertices"));
  ASSERT_EQ(ours.size(), f32.size());
  std::vector<double> f64(f32.size());
  std::ifstream in(dir + "/vertices_f64.bin", std::ios::binary);
  in.read(reinterpret_cast<char*>(f64.data()), static_cast<std::streamsize>(f64.size() * sizeof(double)));
  ASSERT_TRUE(in.good()) << dir << "/vertices_f64.bin";
  double err64 = 0, golden_err = 0;
  for (size_t i = 0; i < f64.size(); ++i) {
    err64 = std::max(err64, std::abs(ours[i] - f64[i]));
    golden_err = std::max(golden_err, std::abs(f32[i] - f64[i]));
  }
  std::printf("[e2e] %s live: runtime vs f64 %.3g, runtime vs f32 golden %.3g, f32 golden vs f64 %.3g\n",
              tag.c_str(), err64, err32, golden_err);
  EXPECT_LE(err64, 1e-4);
  EXPECT_LE(err32, 1e-4 + golden_err);
  if (!every_backend) return;
  testing::for_each_backend(
      [&](const SessionOptions& so, const std::string& what, std::vector<float>* v) {
        max_vertex_error(out, golden, v, so);
        double e64 = 0;
        for (size_t i = 0; i < f64.size() && i < v->size(); ++i)
          e64 = std::max(e64, std::abs((*v)[i] - f64[i]));
        std::printf("[e2e] %s live, %s: runtime vs f64 %.3g\n", tag.c_str(), what.c_str(), e64);
        EXPECT_LE(e64, 1e-4) << what;
      },
      {1, 2});
}
#endif

// Demo config (spec §13 weight round trip), generated live by the PyTorch reference.
TEST(ConvertE2E, LiveDemoCheckpointMatchesPyTorch) {
#ifndef OSMI_HAVE_TORCH
  GTEST_SKIP() << "no PyTorch: live demo parity skipped";
#else
  live_round_trip(testing::repo_path("models/configs/demo.json"), "demo", "f32", true);
#endif
}

// §15 ablations at the tiny config, and a BF16 checkpoint: the PyTorch reference's key lists,
// counts and outputs agree with the converter's graph for every switch.
TEST(ConvertE2E, LiveAblationsAndBf16MatchPyTorch) {
#ifndef OSMI_HAVE_TORCH
  GTEST_SKIP() << "no PyTorch: live ablation parity skipped";
#else
  live_round_trip(testing::repo_path("models/configs/tiny.json"), "tiny_bf16", "bf16");
  const graph::ModelConfig tiny = testing::load_named_config("tiny");
  struct Case { const char* tag; bool vci, ova, seg; };
  for (const Case& k : {Case{"no_vci", false, true, true}, Case{"no_ova", true, false, true},
                        Case{"no_seg", true, true, false}, Case{"none", false, false, false}}) {
    graph::ModelConfig c = tiny;
    c.use_vci = k.vci;
    c.use_ova = k.ova;
    c.use_seg = k.seg;
    c.d_sbae = c.c3() * c.branches();
    const std::string path = testing::temp_dir(std::string("cfg_") + k.tag) + "/config.json";
    std::ofstream(path) << graph::config_to_json(c);
    live_round_trip(path, k.tag);
  }
#endif
}

// The CLI: one-line errors and a non-zero exit for bad input, one summary line on success.
struct CliResult { int rc; std::string out, err; };
CliResult run_cli(const std::string& args) {
  const std::string dir = testing::temp_dir("cli");
  const std::string cmd = std::string(OSMI_CONVERT_BIN) + " " + args + " >" + dir + "/out 2>" + dir + "/err";
  const int status = std::system(cmd.c_str());
  auto slurp = [](const std::string& p) {
    std::ifstream in(p);
    return std::string((std::istreambuf_iterator<char>(in)), std::istreambuf_iterator<char>());
  };
  return {WIFEXITED(status) ? WEXITSTATUS(status) : -1, slurp(dir + "/out"), slurp(dir + "/err")};
}

int lines(const std::string& s) { return static_cast<int>(std::count(s.begin(), s.end(), '\n')); }

TEST(ConvertCli, BadInputsAreOneLineErrors) {
  const graph::ModelConfig c = testing::load_named_config("tiny");
  const std::string dir = testing::temp_dir("cli_in");
  const std::string ck = dir + "/ok.safetensors";
  auto tensors = testing::random_checkpoint(c, 3, false);
  ASSERT_TRUE(st::write_file(ck, tensors, testing::config_metadata(c)).ok());
  tensors.erase("otvp.vertex_head.bias");
  const std::string missing = dir + "/missing.safetensors";
  ASSERT_TRUE(st::write_file(missing, tensors, testing::config_metadata(c)).ok());
  std::ofstream(dir + "/garbage.safetensors") << "not a safetensors file at all";
  std::ofstream(dir + "/short.weights") << "abc";

  const std::vector<std::pair<std::string, std::string>> cases = {
      {"", "--weights is required"},
      {"--frobnicate", "unknown flag '--frobnicate'"},
      {"--weights", "--weights needs a value"},
      {"--weights " + ck, "-o is required"},
      {"--weights " + ck + " -o x.osmi extra", "unexpected argument 'extra'"},
      {"--weights " + ck + " --weights " + ck + " -o x.osmi", "--weights given twice"},
      {"--weights /nonexistent.safetensors -o " + dir + "/x.osmi", "/nonexistent.safetensors"},
      {"--weights " + dir + "/garbage.safetensors -o " + dir + "/x.osmi", "garbage.safetensors"},
      {"--weights " + missing + " -o " + dir + "/x.osmi", "missing otvp.vertex_head.bias"},
      {"--weights " + ck + " --config /nonexistent.json -o " + dir + "/x.osmi", "/nonexistent.json"},
      {"--weights " + ck + " --darknet-img " + dir + "/short.weights -o " + dir + "/x.osmi",
       "too short for a Darknet header"},
      {"--weights " + ck + " -o /nonexistent/dir/x.osmi", "/nonexistent/dir/x.osmi"},
      {"--plan-only", "--plan-only needs --config or --weights"},
      {"--plan-only --weights " + ck + " -o " + dir + "/x.osmi", "--plan-only writes no file"},
      {"--plan-only --weights " + missing, "missing otvp.vertex_head.bias"},
  };
  for (const auto& [args, needle] : cases) {
    const CliResult r = run_cli(args);
    EXPECT_NE(r.rc, 0) << args;
    EXPECT_EQ(lines(r.err), 1) << args << "\n" << r.err;
    EXPECT_NE(r.err.find(needle), std::string::npos) << args << "\n" << r.err;
    EXPECT_EQ(r.err.rfind("osmi-convert: ", 0), 0u) << r.err;
    EXPECT_TRUE(r.out.empty()) << args;
  }
  EXPECT_FALSE(fs::exists(dir + "/x.osmi"));

  const CliResult ok = run_cli("--weights " + ck + " -o " + dir + "/ok.osmi");
  EXPECT_EQ(ok.rc, 0) << ok.err;
  EXPECT_EQ(lines(ok.out), 1);
  EXPECT_NE(ok.out.find("243,828 params"), std::string::npos) << ok.out;
  EXPECT_NE(ok.out.find("lower bound"), std::string::npos) << ok.out;
  EXPECT_TRUE(fs::exists(dir + "/ok.osmi"));

  const CliResult plan = run_cli("--plan-only --config " + testing::repo_path("models/configs/paper.json"));
  EXPECT_EQ(plan.rc, 0) << plan.err;
  EXPECT_NE(plan.out.find("278,169,794 params, 139,065,400,320 MACs"), std::string::npos) << plan.out;
}

}  // namespace
}  // namespace osmi::convert

namespace osmi::convert {
namespace {

// Full paper size (1.1 GB of random weights written from C++): conversion, Model::load with the
// checksum, Session::create. Slow and memory hungry (about 5 GB), so not in the default suite:
//   osmi_convert_e2e_tests --gtest_also_run_disabled_tests --gtest_filter='*PaperSize*'
TEST(ConvertE2E, DISABLED_PaperSizeConvertsAndLoads) {
  const graph::ModelConfig c = testing::load_named_config("paper");
  const std::string dir = testing::temp_dir("paper");
  const std::string ck = dir + "/paper.safetensors", out = dir + "/paper.osmi";
  ASSERT_TRUE(st::write_file(ck, testing::random_checkpoint(c, 1, true), testing::config_metadata(c)).ok());
  ConvertSummary sum;
  Status s = convert_file(ck, out, &sum);
  ASSERT_TRUE(s.ok()) << s.message();
  EXPECT_EQ(sum.params, 278169794u);
  EXPECT_EQ(sum.macs, 139065400320u);
  std::unique_ptr<Model> model;
  s = Model::load(out, LoadOptions{}, &model);
  ASSERT_TRUE(s.ok()) << s.message();
  std::unique_ptr<Session> session;
  s = Session::create(*model, SessionOptions{}, &session);
  ASSERT_TRUE(s.ok()) << s.message();
  std::printf("[paper] file %llu B, weights %llu B, arena %llu B (lower bound %llu B)\n",
              static_cast<unsigned long long>(sum.file_bytes),
              static_cast<unsigned long long>(sum.weights_bytes),
              static_cast<unsigned long long>(sum.arena_bytes),
              static_cast<unsigned long long>(sum.lower_bound_bytes));
}

}  // namespace
}  // namespace osmi::convert
