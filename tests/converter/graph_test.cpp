// Graph builder: BN folding against an unfolded double computation, and the §4 structure
// (residual wiring, taps, fusion concat order, SBAE/OTVP wiring, scratch sizes).
#include <algorithm>
#include <gtest/gtest.h>

#include <cmath>
#include <map>
#include <random>

#include "graph/osmi3d_graph.h"
#include "graph/weight_spec.h"
#include "osmi/kernels/reference.h"
#include "osmi/kernels/transformer.h"
#include "test_util.h"

namespace osmi::graph {
namespace {

// Direct conv (zero padding k/2) in double, optional bias.
std::vector<double> conv_double(int cin, int h, int w, int cout, int k, int stride,
                                const std::vector<double>& x, const std::vector<double>& wt,
                                const std::vector<double>* bias, int* ho, int* wo) {
  const int pad = k / 2;
  *ho = (h + 2 * pad - k) / stride + 1;
  *wo = (w + 2 * pad - k) / stride + 1;
  std::vector<double> y(static_cast<size_t>(cout) * *ho * *wo, 0.0);
  for (int o = 0; o < cout; ++o)
    for (int r = 0; r < *ho; ++r)
      for (int c = 0; c < *wo; ++c) {
        double acc = bias ? (*bias)[o] : 0.0;
        for (int i = 0; i < cin; ++i)
          for (int kr = 0; kr < k; ++kr)
            for (int kc = 0; kc < k; ++kc) {
              const int yy = r * stride + kr - pad, xx = c * stride + kc - pad;
              if (yy < 0 || yy >= h || xx < 0 || xx >= w) continue;
              acc += wt[((static_cast<size_t>(o) * cin + i) * k + kr) * k + kc] *
                     x[(static_cast<size_t>(i) * h + yy) * w + xx];
            }
        y[(static_cast<size_t>(o) * *ho + r) * *wo + c] = acc;
      }
  return y;
}

// conv -> BN(eval) computed unfolded equals conv with the folded weight and bias. Tolerance
// 1e-5 relative: the folded weights are rounded to float32 once (2^-24 relative each), the
// comparison itself runs in double.
TEST(BnFold, MatchesUnfoldedConvThenBatchNorm) {
  std::mt19937 rng(3);
  std::uniform_real_distribution<float> u(-1.f, 1.f), pos(0.05f, 2.f);
  const int cin = 3, cout = 5, k = 3, h = 7, w = 6, stride = 2;
  const double eps = 1e-3;  // a non-default eps, to show bn_eps is honoured
  std::vector<float> wt(cout * cin * k * k), gamma(cout), beta(cout), mean(cout), var(cout);
  for (float& v : wt) v = u(rng);
  for (int o = 0; o < cout; ++o) {
    gamma[o] = u(rng) * 2;
    beta[o] = u(rng);
    mean[o] = u(rng);
    var[o] = pos(rng);
  }
  var[0] = 0.f;  // zero variance stays finite thanks to eps
  std::vector<double> x(cin * h * w);
  for (double& v : x) v = u(rng);

  std::vector<float> fw, fb;
  fold_batchnorm(cout, cin * k * k, wt.data(), gamma.data(), beta.data(), mean.data(), var.data(),
                 eps, &fw, &fb);
  int ho = 0, wo = 0;
  const std::vector<double> raw =
      conv_double(cin, h, w, cout, k, stride, x, std::vector<double>(wt.begin(), wt.end()), nullptr, &ho, &wo);
  const std::vector<double> fbd(fb.begin(), fb.end());
  const std::vector<double> folded =
      conv_double(cin, h, w, cout, k, stride, x, std::vector<double>(fw.begin(), fw.end()), &fbd, &ho, &wo);
  for (int o = 0; o < cout; ++o)
    for (int p = 0; p < ho * wo; ++p) {
      const double bn = (raw[o * ho * wo + p] - mean[o]) / std::sqrt(var[o] + eps) * gamma[o] + beta[o];
      EXPECT_NEAR(folded[o * ho * wo + p], bn, 1e-5 * (1 + std::abs(bn))) << o << "," << p;
    }
}

// The graph builder folds with the config's bn_eps and names the results <path>.conv.{weight,bias}.
TEST(BnFold, GraphUsesFoldedTensors) {
  ModelConfig c = testing::load_named_config("tiny");
  c.bn_eps = 0.25;
  WeightMap wm;
  std::mt19937 rng(1);
  for (const WeightSpec& s : expected_weights(c)) wm[s.name] = testing::random_values(s, rng);
  Graph g;
  Status st = build_osmi3d_graph(c, &wm, &g);
  ASSERT_TRUE(st.ok()) << st.message();
  const std::string p = "sbae.vis_enc_seg.darknet.4.module_list.0.1";
  std::vector<float> fw, fb;
  const auto& raw = wm.at(p + ".conv.weight");
  const int cout = static_cast<int>(wm.at(p + ".bn.weight").size());
  fold_batchnorm(cout, raw.size() / cout, raw.data(), wm.at(p + ".bn.weight").data(),
                 wm.at(p + ".bn.bias").data(), wm.at(p + ".bn.running_mean").data(),
                 wm.at(p + ".bn.running_var").data(), 0.25, &fw, &fb);
  std::map<std::string, const Tensor*> by_name;
  for (const Tensor& t : g.tensors) by_name[t.name] = &t;
  EXPECT_EQ(by_name.at(p + ".conv.weight")->data, fw);
  EXPECT_EQ(by_name.at(p + ".conv.bias")->data, fb);
  // Spot check one folded bias by hand.
  const double scale = wm.at(p + ".bn.weight")[3] / std::sqrt(wm.at(p + ".bn.running_var")[3] + 0.25);
  EXPECT_FLOAT_EQ(fb[3], static_cast<float>(wm.at(p + ".bn.bias")[3] - wm.at(p + ".bn.running_mean")[3] * scale));
  EXPECT_EQ(by_name.count(p + ".bn.weight"), 0u);
  // Unfolded weights pass through unchanged.
  EXPECT_EQ(by_name.at("otvp.query_embed.weight")->data, wm.at("otvp.query_embed.weight"));
}

TEST(BnFold, NegativeVarianceIsRejected) {
  ModelConfig c = testing::load_named_config("tiny");
  WeightMap wm;
  std::mt19937 rng(1);
  for (const WeightSpec& s : expected_weights(c)) wm[s.name] = testing::random_values(s, rng);
  wm.at("sbae.fusion_img.top_project.0.bn.running_var")[2] = -1.f;
  Graph g;
  Status s = build_osmi3d_graph(c, &wm, &g);
  EXPECT_EQ(s.message(), "graph: sbae.fusion_img.top_project.0.bn.running_var is negative at "
                         "channel 2 (BatchNorm variance must be >= 0)");
}

class GraphStructure : public ::testing::Test {
 protected:
  void SetUp() override {
    c_ = testing::load_named_config("demo");
    ASSERT_TRUE(build_osmi3d_graph(c_, nullptr, &g_).ok());
    for (size_t i = 0; i < g_.ops.size(); ++i) op_[g_.ops[i].name] = &g_.ops[i];
    for (size_t i = 0; i < g_.tensors.size(); ++i) tensor_[g_.tensors[i].name] = static_cast<int>(i);
  }
  const Op& op(const std::string& n) { return *op_.at(n); }
  int t(const std::string& n) { return tensor_.at(n); }
  const std::vector<int64_t>& shape(const std::string& n) { return g_.tensors[t(n)].shape; }
  ModelConfig c_;
  Graph g_;
  std::map<std::string, const Op*> op_;
  std::map<std::string, int> tensor_;
};

TEST_F(GraphStructure, InputsAndOutput) {
  std::vector<std::string> in;
  for (int i : g_.inputs) in.push_back(g_.tensors[i].name);
  EXPECT_EQ(in, (std::vector<std::string>{"img", "seg", "h_llp", "h_vci", "ova_feats"}));
  EXPECT_EQ(shape("img"), (std::vector<int64_t>{3, 128, 128}));
  EXPECT_EQ(shape("ova_feats"), (std::vector<int64_t>{10, 32}));
  ASSERT_EQ(g_.outputs.size(), 1u);
  EXPECT_EQ(g_.tensors[g_.outputs[0]].name, "vertices");
  EXPECT_EQ(shape("vertices"), (std::vector<int64_t>{10, 2}));
  EXPECT_EQ(g_.ops.back().name, "otvp.sigmoid");
  EXPECT_TRUE(std::holds_alternative<SigmoidOpts>(g_.ops.back().options));
}

TEST_F(GraphStructure, ResidualIsFusedIntoSecondBlockConv) {
  const Op& second = op("sbae.vis_enc_img.darknet.6.module_list.0.1");
  ASSERT_EQ(second.inputs.size(), 2u);
  EXPECT_TRUE(std::get<Conv2dOpts>(second.options).has_residual);
  EXPECT_EQ(second.inputs[0], t("sbae.vis_enc_img.darknet.6.module_list.0.0"));
  EXPECT_EQ(second.inputs[1], t("sbae.vis_enc_img.darknet.5"));  // the block input
  const Op& neck = op("sbae.vis_enc_img.darknet.11.module_list.0.1");
  EXPECT_EQ(neck.inputs.size(), 1u);
  EXPECT_FALSE(std::get<Conv2dOpts>(neck.options).has_residual);
  EXPECT_EQ(std::get<Conv2dOpts>(op("sbae.vis_enc_img.darknet.1").options).stride, 2);
  EXPECT_EQ(shape("sbae.vis_enc_img.darknet.6.module_list.0.1"), (std::vector<int64_t>{32, 16, 16}));
  EXPECT_EQ(shape("sbae.vis_enc_img.darknet.13"), (std::vector<int64_t>{128, 4, 4}));
  EXPECT_EQ(op("sbae.vis_enc_seg.darknet.0").inputs[0], t("seg"));
  EXPECT_EQ(op("sbae.vis_enc_seg.darknet.0").stage, Stage::DarknetSeg);
}

TEST_F(GraphStructure, FusionConcatOrder) {
  EXPECT_EQ(op("sbae.fusion_img.down_bot2mid.0").inputs[0], t("sbae.vis_enc_img.darknet.6.module_list.0.1"));
  EXPECT_EQ(op("sbae.fusion_img.concat_mid").inputs,
            (std::vector<int>{t("sbae.fusion_img.down_bot2mid.1"), t("sbae.vis_enc_img.darknet.8.module_list.0.1")}));
  EXPECT_EQ(op("sbae.fusion_seg.concat_top").inputs,
            (std::vector<int>{t("sbae.fusion_seg.down_mid2top.1"), t("sbae.vis_enc_seg.darknet.13")}));
  EXPECT_EQ(shape("sbae.fusion_img.concat_top"), (std::vector<int64_t>{224, 4, 4}));
  EXPECT_EQ(op("sbae.v_mix").inputs,
            (std::vector<int>{t("sbae.fusion_img.top_project.1"), t("sbae.fusion_seg.top_project.1")}));
  EXPECT_EQ(shape("sbae.tokens"), (std::vector<int64_t>{16, 256}));
}

TEST_F(GraphStructure, LanguageSideAndSbae) {
  EXPECT_EQ(op("sbae.h_mix").inputs, (std::vector<int>{t("h_llp"), t("h_vci"), t("ova.max")}));
  EXPECT_EQ(shape("sbae.h_mix"), (std::vector<int64_t>{192}));
  EXPECT_EQ(std::get<MaxOverAxisOpts>(op("ova.max").options).axis, 0);
  EXPECT_EQ(shape("sbae.lang_proj"), (std::vector<int64_t>{1, 256}));
  const Op& l0 = op("sbae.cross_attn.layers.0");
  EXPECT_EQ(l0.inputs, (std::vector<int>{t("sbae.tokens"), t("sbae.lang_proj")}));
  EXPECT_EQ(l0.weights.size(), 18u);
  const auto& o = std::get<DecoderLayerOpts>(l0.options);
  EXPECT_FALSE(o.has_query_pos || o.has_memory_pos);
  ASSERT_GE(l0.scratch, 0);
  // Scratch serves the reference layer and the packed one at one thread (cpu_backend.cpp).
  EXPECT_EQ(static_cast<size_t>(g_.tensors[l0.scratch].numel()),
            std::max(kernels::decoder_layer_scratch_floats(16, 1, 256, 8, 128),
                     kernels::decoder_layer_packed_scratch_floats(16, 1, 256, 8, 128, 1)));
  EXPECT_EQ(op("sbae.cross_attn.layers.1").inputs[0], t("sbae.cross_attn.layers.0"));
}

TEST_F(GraphStructure, Otvp) {
  EXPECT_EQ(shape("otvp.input_proj.conv.weight"), (std::vector<int64_t>{64, 256}));
  EXPECT_EQ(op("otvp.input_proj.conv").inputs[0], t("sbae.cross_attn.layers.1"));
  const auto& gn = std::get<GroupNormOpts>(op("otvp.input_proj.gn").options);
  EXPECT_EQ(gn.layout, Layout::Tokens);
  EXPECT_EQ(gn.groups, 32);
  const auto& pe = std::get<SinePosEnc2DOpts>(op("otvp.pos_enc").options);
  EXPECT_EQ(pe.num_feats, 32);
  EXPECT_EQ(pe.h, 4);
  EXPECT_EQ(op("otvp.encoder.layers.0").inputs, (std::vector<int>{t("otvp.input_proj.gn"), t("otvp.pos_enc")}));
  EXPECT_TRUE(std::get<EncoderLayerOpts>(op("otvp.encoder.layers.2").options).has_pos);
  EXPECT_EQ(op("otvp.decoder.layers.0").inputs,
            (std::vector<int>{t("otvp.query_init"), t("otvp.encoder.layers.2"),
                              t("otvp.query_embed.weight"), t("otvp.pos_enc")}));
  EXPECT_EQ(g_.tensors[t("otvp.query_embed.weight")].kind, TensorKind::Weight);
  EXPECT_EQ(op("otvp.decoder.layers.2").inputs[0], t("otvp.decoder.layers.1"));
  EXPECT_EQ(op("otvp.decoder.norm").inputs[0], t("otvp.decoder.layers.2"));
  EXPECT_EQ(static_cast<size_t>(g_.tensors[op("otvp.encoder.layers.1").scratch].numel()),
            std::max(kernels::encoder_layer_scratch_floats(16, 64, 8, 128),
                     kernels::encoder_layer_packed_scratch_floats(16, 64, 8, 128, 1)));
  EXPECT_EQ(static_cast<size_t>(g_.tensors[op("otvp.decoder.layers.1").scratch].numel()),
            std::max(kernels::decoder_layer_scratch_floats(10, 16, 64, 8, 128),
                     kernels::decoder_layer_packed_scratch_floats(10, 16, 64, 8, 128, 1)));
}

// Every op reads only tensors defined earlier (inputs, weights or previous outputs).
TEST_F(GraphStructure, DefinedBeforeUse) {
  std::vector<bool> defined(g_.tensors.size(), false);
  for (int i : g_.inputs) defined[i] = true;
  for (size_t i = 0; i < g_.tensors.size(); ++i)
    if (g_.tensors[i].kind == TensorKind::Weight) defined[i] = true;
  for (const Op& o : g_.ops) {
    for (int i : o.inputs) EXPECT_TRUE(defined[i]) << o.name << " reads " << g_.tensors[i].name;
    for (int i : o.outputs) {
      EXPECT_FALSE(defined[i]) << o.name << " redefines " << g_.tensors[i].name;
      defined[i] = true;
    }
  }
}

}  // namespace
}  // namespace osmi::graph
