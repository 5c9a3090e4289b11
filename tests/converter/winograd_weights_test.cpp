// osmi-convert --winograd-weights (converter/weight_packing.h add_winograd_weights): which convs
// get a stored Winograd transform, that it is the kernels' own transform bit for bit, and that a
// Session over such a file computes exactly what a Session over the plain file computes, on
// every path (Winograd reading the stored U, the direct convolution, the reference kernels),
// while converting nothing at create.
#include <gtest/gtest.h>

#include <cstring>
#include <filesystem>
#include <vector>

#include "convert.h"
#include "graph/osmi3d_graph.h"
#include "osmi/format.h"
#include "osmi/kernels/conv.h"
#include "osmi/kernels/conv_winograd.h"
#include "osmi/kernels/dispatch.h"
#include "osmi/model.h"
#include "osmi/osmi_model_generated.h"
#include "osmi/session.h"
#include "safetensors.h"
#include "for_each_backend.h"
#include "test_util.h"
#include "weight_packing.h"
#include "../common/random_floats.h"

namespace osmi::convert {
namespace {

namespace fs = std::filesystem;

TEST(WinogradWeights, StoredExactlyWhereTheRuntimeRunsWinograd) {
  for (const char* config : {"tiny", "paper"}) {
  const graph::ModelConfig c = testing::load_named_config(config);
  graph::Graph g;
  ASSERT_TRUE(graph::build_osmi3d_graph(c, nullptr, &g).ok());  // shapes only
  const size_t tensors_before = g.tensors.size();
  int added = 0;
  ASSERT_TRUE(add_winograd_weights(&g, &added).ok());
  ASSERT_TRUE(pack_weights(&g).ok());
  int want = 0, stride2 = 0, thin = 0, wide_stride2 = 0, f4 = 0;
  for (const graph::Op& op : g.ops) {
    if (!std::holds_alternative<graph::Conv2dOpts>(op.options)) continue;
    const kernels::Conv2dShape s = conv_shape(g, op);
    if (!kernels::conv_winograd_pays(s)) {
      EXPECT_EQ(op.weights.size(), 2u) << op.name;
      stride2 += s.stride != 1;
      thin += s.k == 3 && s.stride == 1 && s.cin < 16;
      continue;
    }
    ++want;
    ASSERT_EQ(op.weights.size(), 3u) << op.name;
    const graph::Tensor& u = g.tensors[op.weights[2]];
    EXPECT_EQ(u.name, g.tensors[op.weights[0]].name + ".winograd_u");
    EXPECT_EQ(u.kind, graph::TensorKind::Weight);
    // F(4x4, 3x3) on stride-1 maps of >= 64 4x4 tiles (conv_winograd_tile), else F(2x2, 3x3).
    const bool four = s.stride == 1 && ((s.h + 3) / 4) * ((s.w + 3) / 4) >= 64;
    EXPECT_EQ(kernels::conv_winograd_tile(s) == kernels::WinoTile::k4x4, four) << op.name;
    const int64_t patch = s.stride == 2 ? 5 : four ? 6 : 4;
    EXPECT_EQ(u.shape, (std::vector<int64_t>{s.cout, s.cin, patch, patch})) << op.name;
    EXPECT_EQ(u.packing, s.stride == 2 ? format::kPackingWinogradF2x3S2
                         : four        ? format::kPackingWinogradF4x3
                                       : format::kPackingWinogradF2x3)
        << op.name;
    wide_stride2 += s.stride == 2;
    f4 += four;
    EXPECT_EQ(u.stored_floats(), kernels::conv_winograd_weight_floats(s, kernels::conv_winograd_tile(s))) << op.name;
    EXPECT_EQ(g.tensors[op.weights[0]].packing, format::kPackingConvRowTile12) << op.name;
  }
  EXPECT_EQ(added, want);
  EXPECT_EQ(g.tensors.size(), tensors_before + static_cast<size_t>(want));
  EXPECT_GE(want, 8);     // the tiny DarkNets' and fusions' deeper 3x3 convs
  EXPECT_GE(stride2, 2);  // the narrow down-sampling convs keep two weights (dn1 of each DarkNet)
  EXPECT_GE(thin, 1);     // and so do 3x3 convs on fewer than 16 channels (direct is faster)
  if (std::string(config) == "paper") {
    // Per DarkNet, 1 + 2 + 8 + 8 residual 3x3 convs from 240x320 to 30x40, and the fusion's
    // 30x40 conv(s); the 15x20 stage keeps F(2x2, 3x3).
    EXPECT_GE(f4, 2 * 19) << config;
    EXPECT_GE(wide_stride2, 8) << config;  // dn3, dn5, dn7, dn9 of both DarkNets
  }
  }
}

// Stride 1 on 17 input channels (a 6x5 map: F(2x2, 3x3); 32x33: F(4x4, 3x3)), and stride 2 on
// 130 (>= 64: where it pays), each with cout 26: not a multiple of 12, so the last tile has
// zero rows.
TEST(WinogradWeights, DataIsTheKernelsTransformBitForBit) {
  struct Case {
    int stride, cin, h, wd;
  };
  for (const auto& [stride, cin, h, wd] : {Case{1, 17, 6, 5}, Case{2, 130, 11, 9}, Case{1, 17, 32, 33}}) {
  const kernels::Conv2dShape cs{cin, h, wd, 26, 3, stride};
  const kernels::WinoTile tile = kernels::conv_winograd_tile(cs);
  EXPECT_EQ(tile == kernels::WinoTile::k4x4, h == 32);
  graph::Graph g;
  g.has_weight_data = true;
  auto add = [&](std::string n, graph::TensorKind k, std::vector<int64_t> s, uint32_t seed) {
    graph::Tensor t{std::move(n), k, std::move(s), {}};
    if (k == graph::TensorKind::Weight) t.data = osmi::test::random_floats(static_cast<size_t>(t.numel()), seed);
    g.tensors.push_back(std::move(t));
    return static_cast<int>(g.tensors.size()) - 1;
  };
  const int x = add("x", graph::TensorKind::Input, {cin, h, wd}, 0);
  const int w = add("conv.weight", graph::TensorKind::Weight, {26, cin, 3, 3}, 1);
  const int b = add("conv.bias", graph::TensorKind::Weight, {26}, 2);
  const int y = add("conv", graph::TensorKind::Output, {26, cs.out_h(), cs.out_w()}, 0);
  graph::Conv2dOpts o;
  o.stride = stride;
  g.ops.push_back({"conv", o, {x}, {y}, {w, b}, -1, graph::Stage::Other});
  const std::vector<float> raw = g.tensors[w].data;
  int added = 0;
  ASSERT_TRUE(add_winograd_weights(&g, &added).ok());
  ASSERT_EQ(added, 1) << "stride " << stride;
  std::vector<float> want(kernels::conv_winograd_weight_floats(cs, tile), -1.0f);
  kernels::pack_conv_weight_winograd(cs, raw.data(), want.data(), nullptr, tile);
  const graph::Tensor& u = g.tensors[g.ops[0].weights[2]];
  ASSERT_EQ(u.data.size(), want.size());
  EXPECT_EQ(std::memcmp(u.data.data(), want.data(), want.size() * sizeof(float)), 0);
  // What the runtime's load check samples holds for every pair, from either weight layout.
  ASSERT_TRUE(pack_weights(&g).ok());
  for (int co = 0; co < 26; ++co)
    for (int ci = 0; ci < cin; ++ci) {
      EXPECT_TRUE(kernels::conv_winograd_u_matches(cs, raw.data(), false, u.data.data(), co, ci, tile));
      EXPECT_TRUE(kernels::conv_winograd_u_matches(cs, g.tensors[w].data.data(), true, u.data.data(), co, ci, tile));
    }
  std::vector<float> bad = u.data;
  bad[5 * (3 * cin * 12) + (1 * cin + 4) * 12 + 2] += 1e-3f;  // plane ξ = 5, tile 1, ci 4, row 2
  EXPECT_FALSE(kernels::conv_winograd_u_matches(cs, raw.data(), false, bad.data(), 14, 4, tile));
  EXPECT_TRUE(kernels::conv_winograd_u_matches(cs, raw.data(), false, bad.data(), 14, 5, tile));
  EXPECT_FALSE(kernels::conv_winograd_u_matches(cs, raw.data(), false, u.data.data(), 26, 0, tile));  // out of range
  // A second pass adds nothing: every Winograd conv already has its U.
  ASSERT_TRUE(add_winograd_weights(&g, &added).ok());
  EXPECT_EQ(added, 0);
  }
}

struct Converted {
  std::unique_ptr<Model> model;
  ConvertSummary sum;
};
Converted convert_tiny(const std::string& ck, const std::string& out, bool winograd) {
  Converted c;
  ConvertOptions o;
  o.weights = ck;
  o.output = out;
  o.winograd_weights = winograd;
  Status s = convert(o, &c.sum);
  EXPECT_TRUE(s.ok()) << s.message();
  s = Model::load(out, LoadOptions{}, &c.model);
  EXPECT_TRUE(s.ok()) << s.message();
  return c;
}

std::vector<float> run(const Model& model, const SessionOptions& so, size_t* converted) {
  std::unique_ptr<Session> session;
  Status s = Session::create(model, so, &session);
  EXPECT_TRUE(s.ok()) << s.message();
  if (!s.ok()) return {};
  *converted = session->converted_weight_bytes();
  const fb::Model& g = model.graph();
  for (int i : *g.inputs()) {
    const fb::Tensor* t = g.tensors()->Get(i);
    std::vector<float> v(t->size() / 4);
    for (size_t k = 0; k < v.size(); ++k) v[k] = 0.5f * std::sin(0.37f * k + i);
    EXPECT_TRUE(session->set_input(t->name()->str(), v.data(), v.size()).ok());
  }
  s = session->run();
  EXPECT_TRUE(s.ok()) << s.message();
  size_t n = 0;
  const float* y = session->output_data("vertices", &n);
  return y ? std::vector<float>(y, y + n) : std::vector<float>{};
}

TEST(WinogradWeights, SessionsOverBothFilesAgreeBitForBit) {
  const graph::ModelConfig c = testing::load_named_config("tiny");
  const std::string dir = testing::temp_dir("winograd");
  const std::string ck = dir + "/tiny.safetensors";
  ASSERT_TRUE(st::write_file(ck, testing::random_checkpoint(c, 23, true), testing::config_metadata(c)).ok());
  const Converted plain = convert_tiny(ck, dir + "/plain.osmi", false);
  const Converted wino = convert_tiny(ck, dir + "/wino.osmi", true);
  ASSERT_TRUE(plain.model && wino.model);
  EXPECT_EQ(plain.sum.winograd_weights, 0);
  EXPECT_GE(wino.sum.winograd_weights, 8);
  EXPECT_EQ(fs::file_size(dir + "/wino.osmi"), wino.sum.file_bytes);
  EXPECT_GT(wino.sum.weights_bytes, plain.sum.weights_bytes);
  EXPECT_EQ(wino.sum.arena_bytes, plain.sum.arena_bytes);  // weights only: the plan is the same
  // Every stored transform comes after every other weight in the data section, so a backend
  // that reads weight 0 (CUDA) uploads a prefix without them.
  {
    const fb::Model& gm = wino.model->graph();
    uint64_t others_end = 0, first_u = UINT64_MAX;
    for (const fb::Tensor* t : *gm.tensors()) {
      if (t->kind() != fb::TensorKind::Weight) continue;
      if (format::is_winograd_packing(t->packing())) first_u = std::min<uint64_t>(first_u, t->offset());
      else others_end = std::max<uint64_t>(others_end, t->offset() + t->size());
    }
    EXPECT_LT(first_u, UINT64_MAX);
    EXPECT_LE(others_end, first_u);
    EXPECT_EQ(format::align_up(plain.model->data_size(), 64), format::align_up(others_end, 64));
  }

  size_t conv_plain = 0, conv_wino = 0;
  testing::for_each_backend(
      [&](const SessionOptions& opts, const std::string& what, std::vector<float>* v) {
        SessionOptions so = opts;
        *v = run(*plain.model, so, &conv_plain);
        ASSERT_EQ(v->size(), 20u) << what;
        EXPECT_EQ(run(*wino.model, so, &conv_wino), *v) << what << ": the stored U";
        if (so.reference_kernels) {
          // The reference kernels read no U: both files convert the same (packed) weights.
          EXPECT_EQ(conv_wino, conv_plain) << what;
          return;
        }
        // The plain file converts U at create; the other maps it and converts nothing (its
        // other packed weights are already in the file's layouts).
        EXPECT_GT(conv_plain, 0u) << what;
        EXPECT_EQ(conv_wino, 0u) << what;
        so.winograd_convs = false;  // direct convolution: the stored U goes unread
        EXPECT_EQ(run(*wino.model, so, &conv_wino), run(*plain.model, so, &conv_plain)) << what << ", direct";
        EXPECT_EQ(conv_wino, 0u) << what;
      },
      {1, 2});
}

// A U that is not this runtime's transform of the op's weight is refused at load, naming the
// op, both tensors and the channel pair (the checksum is recomputed: a writer, not a bit flip).
TEST(WinogradWeights, LoaderRefusesAUThatDoesNotMatchItsWeight) {
  const graph::ModelConfig c = testing::load_named_config("tiny");
  const std::string dir = testing::temp_dir("winograd_bad");
  const std::string ck = dir + "/tiny.safetensors", out = dir + "/wino.osmi";
  ASSERT_TRUE(st::write_file(ck, testing::random_checkpoint(c, 5, true), testing::config_metadata(c)).ok());
  Converted wino = convert_tiny(ck, out, true);
  ASSERT_TRUE(wino.model);
  const fb::Model& g = wino.model->graph();
  int op_index = -1;
  for (uint32_t i = 0; i < g.ops()->size() && op_index < 0; ++i)
    if (g.ops()->Get(i)->weights()->size() == 3) op_index = static_cast<int>(i);
  ASSERT_GE(op_index, 0);
  const fb::Op& op = *g.ops()->Get(op_index);
  const fb::Tensor& w = *g.tensors()->Get(op.weights()->Get(0));
  const fb::Tensor& u = *g.tensors()->Get(op.weights()->Get(2));
  const std::string op_name = op.name()->str(), w_name = w.name()->str(), u_name = u.name()->str();
  std::vector<unsigned char> img(fs::file_size(out));
  {
    FILE* f = std::fopen(out.c_str(), "rb");
    ASSERT_NE(f, nullptr);
    ASSERT_EQ(std::fread(img.data(), 1, img.size(), f), img.size());
    std::fclose(f);
  }
  format::FileHeader h;
  std::memcpy(&h, img.data(), sizeof(h));
  const size_t u_at = h.data_offset + u.offset();
  wino.model.reset();
  // Output channel 0, input channel 0, plane ξ = 0 is the first float of U: a sampled pair.
  float v;
  std::memcpy(&v, img.data() + u_at, sizeof(v));
  v = v * 1.5f + 0.25f;
  std::memcpy(img.data() + u_at, &v, sizeof(v));
  const uint64_t sum = format::container_checksum(img.data(), img.size());
  std::memcpy(img.data() + format::kChecksumFieldOffset, &sum, sizeof(sum));
  {
    FILE* f = std::fopen(out.c_str(), "wb");
    ASSERT_NE(f, nullptr);
    ASSERT_EQ(std::fwrite(img.data(), 1, img.size(), f), img.size());
    std::fclose(f);
  }
  std::unique_ptr<Model> m;
  const Status s = Model::load(out, LoadOptions{}, &m);
  EXPECT_EQ(s.code(), StatusCode::kInvalidModel);
  EXPECT_EQ(s.message(), "'" + out + "': op " + std::to_string(op_index) + " '" + op_name + "' (Conv2d): weight 2 '" + u_name +
                             "' is not the Winograd transform of weight 0 '" + w_name +
                             "' (output channel 0, input channel 0 differ): convert the model again");
}

}  // namespace
}  // namespace osmi::convert
