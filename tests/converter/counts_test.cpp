// Spec §6/§8: expected key list and the parameter / MAC table, computed from the graph built from
// the config alone (no weights needed).
#include <gtest/gtest.h>

#include <map>

#include "graph/osmi3d_graph.h"
#include "graph/weight_spec.h"
#include "test_util.h"

namespace osmi::graph {
namespace {

struct Row { uint64_t params, macs; };

std::map<std::string, Row> count_rows_of(const ModelConfig& c) {
  Graph g;
  Status s = build_osmi3d_graph(c, nullptr, &g);
  EXPECT_TRUE(s.ok()) << s.message();
  std::map<std::string, Row> rows;
  for (const WeightSpec& w : expected_weights(c))
    if (w.trainable) rows[module_row(w.name)].params += static_cast<uint64_t>(w.numel());
  for (const Op& op : g.ops) rows[module_row(op.name)].macs += op_macs(g, op);
  return rows;
}

void expect_table(const std::map<std::string, Row>& got, const std::map<std::string, Row>& want) {
  for (const auto& [module, row] : want) {
    ASSERT_TRUE(got.count(module)) << module;
    EXPECT_EQ(got.at(module).params, row.params) << module << " params";
    EXPECT_EQ(got.at(module).macs, row.macs) << module << " MACs";
  }
  // Ops outside every row (concat, pooling, positional encodings) must carry no MACs.
  if (got.count("")) {
    EXPECT_EQ(got.at("").macs, 0u);
    EXPECT_EQ(got.at("").params, 0u);
  }
}

TEST(Counts, PaperTableOfSection8) {
  const ModelConfig c = testing::load_named_config("paper");
  expect_table(count_rows_of(c),
               {{"sbae.vis_enc_img", {56322784, 48237772800}},
                {"sbae.vis_enc_seg", {56322784, 48237772800}},
                {"sbae.fusion_img", {36642304, 11521228800}},
                {"sbae.fusion_seg", {36642304, 11521228800}},
                {"ova", {1181184, 11796480}},
                {"sbae.lang_proj", {9439232, 9437184}},
                {"sbae.cross_attn", {75560960, 18372591616}},
                {"otvp.input_proj", {525056, 157286400}},
                {"otvp.encoder", {2369280, 846028800}},
                {"otvp.decoder", {3160832, 150251520}},
                {"otvp.query_embed", {2560, 0}},
                {"otvp.vertex_head", {514, 5120}}});
  Graph g;
  ASSERT_TRUE(build_osmi3d_graph(c, nullptr, &g).ok());
  EXPECT_EQ(g.param_count, 278169794u);
  EXPECT_EQ(graph_macs(g), 139065400320u);
}

TEST(Counts, DemoTableOfSection8) {
  const ModelConfig c = testing::load_named_config("demo");
  expect_table(count_rows_of(c),
               {{"sbae.vis_enc_img", {373292, 16842752}},
                {"sbae.vis_enc_seg", {373292, 16842752}},
                {"sbae.fusion_img", {573376, 9601024}},
                {"sbae.fusion_seg", {573376, 9601024}},
                {"ova", {2112, 20480}},
                {"sbae.lang_proj", {49408, 49152}},
                {"sbae.cross_attn", {1187584, 15220736}},
                {"otvp.input_proj", {16576, 262144}},
                {"otvp.encoder", {100416, 1671168}},
                {"otvp.decoder", {150848, 1721856}},
                {"otvp.query_embed", {640, 0}},
                {"otvp.vertex_head", {130, 1280}}});
  Graph g;
  ASSERT_TRUE(build_osmi3d_graph(c, nullptr, &g).ok());
  EXPECT_EQ(g.param_count, 3401050u);
  EXPECT_EQ(graph_macs(g), 71834368u);
}

// §6: 883 entries for the paper config: 511 trainable, 248 BN running statistics, 124 optional
// num_batches_tracked; 105,340 (paper) and 6,000 (demo) BN buffer floats.
TEST(Counts, KeyCountsOfSection6) {
  const ModelConfig paper = testing::load_named_config("paper");
  const std::vector<WeightSpec> w = expected_weights(paper);
  size_t trainable = 0, buffers = 0;
  uint64_t buffer_floats = 0;
  for (const WeightSpec& s : w) {
    (s.trainable ? trainable : buffers) += 1;
    if (!s.trainable) buffer_floats += static_cast<uint64_t>(s.numel());
  }
  EXPECT_EQ(trainable, 511u);
  EXPECT_EQ(buffers, 248u);
  // §8's 105,340 "BN buffer" scalars include the 124 num_batches_tracked scalars.
  EXPECT_EQ(buffer_floats + buffers / 2, 105340u);
  EXPECT_EQ(buffers / 2, 124u);  // one num_batches_tracked per BN
  uint64_t demo_buffers = 0, demo_bns = 0;
  for (const WeightSpec& s : expected_weights(testing::load_named_config("demo"))) {
    if (!s.trainable) demo_buffers += static_cast<uint64_t>(s.numel());
    if (!s.trainable) demo_bns += 1;
  }
  EXPECT_EQ(demo_buffers + demo_bns / 2, 6000u);

  EXPECT_TRUE(is_optional_key(paper, "sbae.vis_enc_seg.darknet.6.module_list.7.1.bn.num_batches_tracked"));
  EXPECT_TRUE(is_optional_key(paper, "sbae.fusion_img.top_project.1.bn.num_batches_tracked"));
  EXPECT_FALSE(is_optional_key(paper, "sbae.vis_enc_seg.darknet.6.module_list.8.1.bn.num_batches_tracked"));
  EXPECT_FALSE(is_optional_key(paper, "otvp.input_proj.gn.num_batches_tracked"));
}

TEST(Counts, SpotCheckKeysAndShapes) {
  const ModelConfig c = testing::load_named_config("paper");
  std::map<std::string, std::vector<int64_t>> shapes;
  for (const WeightSpec& s : expected_weights(c)) shapes[s.name] = s.shape;
  using V = std::vector<int64_t>;
  EXPECT_EQ(shapes.at("sbae.vis_enc_img.darknet.0.conv.weight"), (V{32, 3, 3, 3}));
  EXPECT_EQ(shapes.at("sbae.vis_enc_seg.darknet.10.module_list.3.1.conv.weight"), (V{1024, 512, 3, 3}));
  EXPECT_EQ(shapes.at("sbae.vis_enc_img.darknet.11.module_list.1.0.bn.running_var"), (V{512}));
  EXPECT_EQ(shapes.at("sbae.vis_enc_img.darknet.13.conv.weight"), (V{1024, 512, 3, 3}));
  EXPECT_EQ(shapes.at("sbae.fusion_seg.top_project.0.conv.weight"), (V{1792, 1792, 3, 3}));
  EXPECT_EQ(shapes.at("sbae.fusion_img.down_mid2top.1.conv.weight"), (V{768, 768, 3, 3}));
  EXPECT_EQ(shapes.at("sbae.lang_proj.weight"), (V{2048, 4608}));
  EXPECT_EQ(shapes.at("sbae.cross_attn.layers.1.multihead_attn.in_proj_weight"), (V{6144, 2048}));
  EXPECT_EQ(shapes.at("sbae.cross_attn.layers.0.norm3.bias"), (V{2048}));
  EXPECT_EQ(shapes.at("otvp.input_proj.conv.weight"), (V{256, 2048, 1, 1}));
  EXPECT_EQ(shapes.at("otvp.encoder.layers.2.linear1.weight"), (V{1024, 256}));
  EXPECT_EQ(shapes.at("otvp.decoder.layers.2.multihead_attn.out_proj.bias"), (V{256}));
  EXPECT_EQ(shapes.at("otvp.query_embed.weight"), (V{10, 256}));
  EXPECT_EQ(shapes.at("otvp.vertex_head.weight"), (V{2, 256}));
  EXPECT_EQ(shapes.count("otvp.encoder.layers.0.norm3.weight"), 0u);
  EXPECT_EQ(shapes.count("otvp.encoder.layers.3.norm1.weight"), 0u);
  EXPECT_EQ(shapes.count("sbae.vis_enc_img.darknet.11.module_list.2.0.conv.weight"), 0u);
}

// §15 ablations: dropped modules have no keys; lang_proj and SBAE widths follow the rules.
TEST(Counts, AblationsDropKeys) {
  ModelConfig c = testing::load_named_config("demo");
  auto keys = [](const ModelConfig& cfg) {
    std::map<std::string, std::vector<int64_t>> m;
    for (const WeightSpec& s : expected_weights(cfg)) m[s.name] = s.shape;
    return m;
  };
  auto has_prefix = [](const std::map<std::string, std::vector<int64_t>>& m, const std::string& p) {
    for (const auto& kv : m)
      if (kv.first.rfind(p, 0) == 0) return true;
    return false;
  };
  using V = std::vector<int64_t>;
  ModelConfig no_vci = c;
  no_vci.use_vci = false;
  EXPECT_EQ(keys(no_vci).at("sbae.lang_proj.weight"), (V{256, 128}));
  ModelConfig no_ova = c;
  no_ova.use_ova = false;
  auto k = keys(no_ova);
  EXPECT_FALSE(has_prefix(k, "ova."));
  EXPECT_EQ(k.at("sbae.lang_proj.weight"), (V{256, 128}));
  ModelConfig no_seg = c;
  no_seg.use_seg = false;
  no_seg.d_sbae = 128;
  k = keys(no_seg);
  EXPECT_FALSE(has_prefix(k, "sbae.vis_enc_seg."));
  EXPECT_FALSE(has_prefix(k, "sbae.fusion_seg."));
  EXPECT_TRUE(has_prefix(k, "sbae.fusion_img."));
  EXPECT_EQ(k.at("sbae.cross_attn.layers.0.self_attn.in_proj_weight"), (V{384, 128}));
  EXPECT_EQ(k.at("otvp.input_proj.conv.weight"), (V{64, 128, 1, 1}));
  ModelConfig none = no_seg;
  none.use_vci = none.use_ova = false;
  k = keys(none);
  EXPECT_EQ(k.at("sbae.lang_proj.weight"), (V{128, 64}));
  // Every ablation still builds a graph, with the ablated inputs gone.
  for (const ModelConfig& cfg : {no_vci, no_ova, no_seg, none}) {
    Graph g;
    Status s = build_osmi3d_graph(cfg, nullptr, &g);
    ASSERT_TRUE(s.ok()) << s.message();
    std::vector<std::string> names;
    for (int t : g.inputs) names.push_back(g.tensors[t].name);
    EXPECT_EQ(std::count(names.begin(), names.end(), "h_vci"), cfg.use_vci ? 1 : 0);
    EXPECT_EQ(std::count(names.begin(), names.end(), "ova_feats"), cfg.use_ova ? 1 : 0);
    EXPECT_EQ(std::count(names.begin(), names.end(), "seg"), cfg.use_seg ? 1 : 0);
    EXPECT_EQ(g.param_count, trainable_params(expected_weights(cfg)));
  }
}

// §7 sizes: 58 convs take 56,367,712 floats; the 52 backbone convs 40,620,640.
TEST(Counts, DarknetConvTableOfSection7) {
  const ModelConfig c = testing::load_named_config("paper");
  const std::vector<ConvModuleSpec> convs = darknet_convs(c, "sbae.vis_enc_img");
  ASSERT_EQ(convs.size(), 58u);
  EXPECT_EQ(darknet_backbone_conv_count(c), 52);
  uint64_t all = 0, backbone = 0;
  for (size_t i = 0; i < convs.size(); ++i) {
    const uint64_t n = 4ull * convs[i].cout + uint64_t(convs[i].cout) * convs[i].cin * convs[i].k * convs[i].k;
    all += n;
    if (i < 52) backbone += n;
  }
  EXPECT_EQ(all, 56367712u);
  EXPECT_EQ(backbone, 40620640u);
  EXPECT_EQ(20 + 4 * all, 225470868u);
  EXPECT_EQ(20 + 4 * backbone, 162482580u);
  EXPECT_EQ(convs[2].path, "sbae.vis_enc_img.darknet.2.module_list.0.0");
  EXPECT_EQ(convs[3].path, "sbae.vis_enc_img.darknet.2.module_list.0.1");
  EXPECT_TRUE(convs[3].residual);
  EXPECT_FALSE(convs[53].residual);  // module 11 block 0 conv 1: no residual
  EXPECT_EQ(convs[52].path, "sbae.vis_enc_img.darknet.11.module_list.0.0");
}

}  // namespace
}  // namespace osmi::graph
