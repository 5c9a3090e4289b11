// Darknet .weights loading (spec §7), on files the test writes: header version rule, walk order,
// per-conv field order, short files (the rest keep the checkpoint's values), trailing floats.
#include <gtest/gtest.h>

#include <cstring>
#include <fstream>

#include "convert.h"
#include "darknet_weights.h"
#include "graph/osmi3d_graph.h"
#include "osmi/format.h"
#include "osmi/kernels/conv.h"
#include "osmi/osmi_model_generated.h"
#include "graph/weight_spec.h"
#include "test_util.h"

namespace osmi::convert {
namespace {

using graph::ConvModuleSpec;

std::vector<unsigned char> header(int32_t major, int32_t minor, int32_t revision, bool seen64) {
  std::vector<unsigned char> h(seen64 ? 20 : 16, 0);
  std::memcpy(h.data(), &major, 4);
  std::memcpy(h.data() + 4, &minor, 4);
  std::memcpy(h.data() + 8, &revision, 4);
  h[12] = 0x2a;  // some `seen` count
  return h;
}

// Body of `convs` convs whose float k has value `base + k` (exact in float32 for small k), plus
// `extra` trailing floats.
std::vector<unsigned char> body(const std::vector<ConvModuleSpec>& convs, size_t count, size_t extra) {
  size_t n = extra;
  for (size_t i = 0; i < count; ++i)
    n += 4 * convs[i].cout + size_t(convs[i].cout) * convs[i].cin * convs[i].k * convs[i].k;
  std::vector<float> v(n);
  for (size_t k = 0; k < n; ++k) v[k] = static_cast<float>(k % 100000) * 0.5f;
  std::vector<unsigned char> b(n * 4);
  std::memcpy(b.data(), v.data(), b.size());
  return b;
}

class DarknetTest : public ::testing::Test {
 protected:
  void SetUp() override {
    c_ = testing::load_named_config("tiny");
    convs_ = graph::darknet_convs(c_, "sbae.vis_enc_img");
    for (const graph::WeightSpec& w : graph::expected_weights(c_))
      weights_[w.name] = std::vector<float>(static_cast<size_t>(w.numel()), -7.f);
  }
  Status load(const std::vector<unsigned char>& file, int* loaded) {
    return load_darknet_buffer(file.data(), file.size(), "d.weights", c_, "sbae.vis_enc_img",
                               &weights_, loaded);
  }
  graph::ModelConfig c_;
  std::vector<ConvModuleSpec> convs_;
  graph::WeightMap weights_;
};

TEST_F(DarknetTest, FullFileFieldOrderAndTrailingFloats) {
  std::vector<unsigned char> f = header(0, 2, 0, true);
  const std::vector<unsigned char> b = body(convs_, convs_.size(), 1000);
  f.insert(f.end(), b.begin(), b.end());
  int loaded = 0;
  Status s = load(f, &loaded);
  ASSERT_TRUE(s.ok()) << s.message();
  EXPECT_EQ(loaded, static_cast<int>(convs_.size()));
  // conv 0 (3 -> 1 for tiny): bias, scale, mean, var, then the 27 weights.
  const std::string p0 = convs_[0].path;
  EXPECT_EQ(weights_.at(p0 + ".bn.bias"), (std::vector<float>{0.f}));
  EXPECT_EQ(weights_.at(p0 + ".bn.weight"), (std::vector<float>{0.5f}));
  EXPECT_EQ(weights_.at(p0 + ".bn.running_mean"), (std::vector<float>{1.f}));
  EXPECT_EQ(weights_.at(p0 + ".bn.running_var"), (std::vector<float>{1.5f}));
  EXPECT_EQ(weights_.at(p0 + ".conv.weight").front(), 2.f);
  EXPECT_EQ(weights_.at(p0 + ".conv.weight").back(), 15.f);  // float 30
  // conv 1 starts at float 31.
  EXPECT_EQ(weights_.at(convs_[1].path + ".bn.bias").front(), 15.5f);
  // The other encoder is untouched.
  EXPECT_EQ(weights_.at("sbae.vis_enc_seg.darknet.0.bn.bias"), (std::vector<float>{-7.f}));
}

TEST_F(DarknetTest, OldHeaderHasInt32Seen) {
  std::vector<unsigned char> f = header(0, 1, 0, false);  // 0*10+1 < 2: 4-byte seen
  const std::vector<unsigned char> b = body(convs_, convs_.size(), 0);
  f.insert(f.end(), b.begin(), b.end());
  ASSERT_TRUE(load(f, nullptr).ok());
  EXPECT_EQ(weights_.at(convs_[0].path + ".bn.weight"), (std::vector<float>{0.5f}));
}

TEST_F(DarknetTest, BackboneOnlyFileKeepsHeadConvs) {
  const int backbone = graph::darknet_backbone_conv_count(c_);
  std::vector<unsigned char> f = header(0, 2, 5, true);
  std::vector<unsigned char> b = body(convs_, backbone, 0);
  f.insert(f.end(), b.begin(), b.end());
  f.insert(f.end(), {1, 2, 3, 4, 5, 6, 7, 8});  // a partial head conv: ignored
  int loaded = 0;
  ASSERT_TRUE(load(f, &loaded).ok());
  EXPECT_EQ(loaded, backbone);
  EXPECT_NE(weights_.at(convs_[backbone - 1].path + ".conv.weight").front(), -7.f);
  for (size_t i = backbone; i < convs_.size(); ++i)
    EXPECT_EQ(weights_.at(convs_[i].path + ".bn.bias").front(), -7.f) << convs_[i].path;
}

// Spec §7: "if the file ends early, the remaining convs keep their init": the convs the file holds
// in full load, the one it ends inside (here inside the backbone) and all later ones keep the
// checkpoint's values (-7 in this fixture).
TEST_F(DarknetTest, ShortFileLoadsTheConvsItCoversAndKeepsTheRest) {
  const int backbone = graph::darknet_backbone_conv_count(c_);
  std::vector<unsigned char> f = header(0, 2, 0, true);
  std::vector<unsigned char> b = body(convs_, backbone - 1, 3);
  f.insert(f.end(), b.begin(), b.end());
  int loaded = -1;
  ASSERT_TRUE(load(f, &loaded).ok());
  EXPECT_EQ(loaded, backbone - 1);
  EXPECT_NE(weights_.at(convs_[backbone - 2].path + ".conv.weight").front(), -7.f);
  for (size_t i = backbone - 1; i < convs_.size(); ++i) {
    EXPECT_EQ(weights_.at(convs_[i].path + ".bn.bias").front(), -7.f) << convs_[i].path;
    EXPECT_EQ(weights_.at(convs_[i].path + ".conv.weight").front(), -7.f) << convs_[i].path;
  }
  // A file that covers no conv at all is not the file that was meant.
  EXPECT_EQ(load(header(0, 2, 0, true), &loaded).message(),
            "d.weights: covers no conv of sbae.vis_enc_img (20 bytes): not a Darknet weights file for this config?");
  std::vector<unsigned char> neg = header(0, 2, 0, true);
  std::vector<unsigned char> nb = body(convs_, 1, 0);
  const float minus = -1.f;
  std::memcpy(nb.data() + 4 * (3 * convs_[0].cout), &minus, 4);  // conv 0's first running_var
  neg.insert(neg.end(), nb.begin(), nb.end());
  EXPECT_EQ(load(neg, nullptr).message().rfind("d.weights: negative running_var in conv 0 (", 0), 0u);
  EXPECT_EQ(load({1, 2, 3}, nullptr).message(), "d.weights: too short for a Darknet header (3 bytes)");
  std::vector<unsigned char> cut = header(0, 2, 0, true);
  cut.resize(18);  // the version says int64 `seen`, the file ends inside it
  EXPECT_EQ(load(cut, nullptr).message(), "d.weights: too short for a Darknet header (18 bytes)");
}

// Spec §7: darknet's rule for every version triple, none refused: `seen` is int64 only for
// (major·10 + minor) >= 2 with major, minor < 1000 (1000.2.0, 0.1000.0, negative or huge fields: int32).
TEST_F(DarknetTest, SeenWidthFollowsDarknetsRuleForEveryVersion) {
  const std::vector<unsigned char> b = body(convs_, convs_.size(), 0);
  // conv 0's bn.bias (0, 0.5, 1, ...): a `seen` read 4 bytes too wide or narrow shifts it by one.
  std::vector<float> want(convs_[0].cout);
  std::memcpy(want.data(), b.data(), 4 * want.size());
  const std::vector<std::tuple<int32_t, int32_t, bool>> versions = {
      {0, 2, true},   {0, 1, false},  {1000, 2, false}, {0, 1000, false},
      {999, 999, true}, {-1, 5, false}, {2147483647, 2147483647, false}, {0, -3, false}};
  for (const auto& [major, minor, seen64] : versions) {
    std::vector<unsigned char> f = header(major, minor, 0, seen64);
    f.insert(f.end(), b.begin(), b.end());
    int loaded = 0;
    Status s = load(f, &loaded);
    ASSERT_TRUE(s.ok()) << major << "." << minor << ": " << s.message();
    EXPECT_EQ(loaded, static_cast<int>(convs_.size())) << major << "." << minor;
    EXPECT_EQ(weights_.at(convs_[0].path + ".bn.bias"), want) << major << "." << minor;
  }
}

TEST_F(DarknetTest, NonFiniteValueIsAnError) {
  std::vector<unsigned char> f = header(0, 2, 0, true);
  std::vector<unsigned char> b = body(convs_, convs_.size(), 0);
  const float nan = std::nanf("");
  std::memcpy(b.data() + 4 * 40, &nan, 4);  // inside conv 1
  f.insert(f.end(), b.begin(), b.end());
  EXPECT_EQ(load(f, nullptr).message(),
            "d.weights: non-finite value in conv 1 (" + convs_[1].path + ")");
}

TEST_F(DarknetTest, MissingFileIsAnError) {
  Status s = load_darknet_weights("/nonexistent/x.weights", c_, "sbae.vis_enc_img", &weights_, nullptr);
  EXPECT_EQ(s.message(), "/nonexistent/x.weights: cannot open Darknet weights file");
}

}  // namespace
}  // namespace osmi::convert

// Through the whole converter: --darknet-img replaces the image DarkNet's convs (then BN-folded),
// the seg DarkNet keeps the checkpoint's.
namespace osmi::convert {
namespace {

TEST_F(DarknetTest, ConvertAppliesDarknetFileToOneEncoder) {
  const std::string dir = testing::temp_dir("darknet_convert");
  const std::string ck = dir + "/ck.safetensors", dw = dir + "/d.weights", out = dir + "/m.osmi";
  const auto tensors = testing::random_checkpoint(c_, 21, true);
  ASSERT_TRUE(st::write_file(ck, tensors, testing::config_metadata(c_)).ok());
  std::vector<unsigned char> f = header(0, 2, 0, true);
  const std::vector<unsigned char> b = body(convs_, convs_.size(), 0);
  f.insert(f.end(), b.begin(), b.end());
  std::ofstream(dw, std::ios::binary).write(reinterpret_cast<const char*>(f.data()), f.size());

  ConvertOptions o;
  o.weights = ck;
  o.darknet_img = dw;
  o.output = out;
  ConvertSummary sum;
  Status s = convert(o, &sum);
  ASSERT_TRUE(s.ok()) << s.message();

  std::ifstream in(out, std::ios::binary);
  std::vector<unsigned char> file((std::istreambuf_iterator<char>(in)), std::istreambuf_iterator<char>());
  format::FileHeader h;
  std::memcpy(&h, file.data(), sizeof(h));
  const fb::Model* m = fb::GetModel(file.data() + h.flatbuffer_offset);
  auto folded = [&](const std::string& name) {
    for (const fb::Tensor* t : *m->tensors())
      if (t->name()->str() == name) {
        std::vector<float> v(t->size() / 4);
        std::memcpy(v.data(), file.data() + h.data_offset + t->offset(), t->size());
        return v;
      }
    return std::vector<float>{};
  };
  // Expected: fold the Darknet values (img) or the checkpoint's values (seg).
  ASSERT_TRUE(load(f, nullptr).ok());
  for (const std::string enc : {"sbae.vis_enc_img", "sbae.vis_enc_seg"}) {
    const std::string p = enc + ".darknet.3";
    auto get = [&](const std::string& key) {
      if (enc == "sbae.vis_enc_img") return weights_.at(key);
      const st::TensorOut& t = tensors.at(key);
      std::vector<float> v(t.bytes.size() / 4);
      std::memcpy(v.data(), t.bytes.data(), t.bytes.size());
      return v;
    };
    const std::vector<float> w = get(p + ".conv.weight");
    const int cout = static_cast<int>(get(p + ".bn.weight").size());
    std::vector<float> fw, fb_;
    graph::fold_batchnorm(cout, w.size() / cout, w.data(), get(p + ".bn.weight").data(),
                          get(p + ".bn.bias").data(), get(p + ".bn.running_mean").data(),
                          get(p + ".bn.running_var").data(), c_.bn_eps, &fw, &fb_);
    // The file stores the conv weight in the packed conv kernel's layout (converter packing).
    const fb::Tensor* ft = nullptr;
    for (const fb::Tensor* t : *m->tensors())
      if (t->name()->str() == p + ".conv.weight") ft = t;
    ASSERT_NE(ft, nullptr);
    EXPECT_EQ(ft->packing(), format::kPackingConvRowTile12);
    const kernels::Conv2dShape cs{static_cast<int>(ft->shape()->Get(1)), 1, 1, cout,
                                  static_cast<int>(ft->shape()->Get(2)), 1};
    std::vector<float> packed(kernels::conv_weight_floats(cs));
    kernels::pack_conv_weight(cs, fw.data(), packed.data());
    EXPECT_EQ(folded(p + ".conv.weight"), packed) << enc;
    EXPECT_EQ(folded(p + ".conv.bias"), fb_) << enc;
  }

  // A seg file for a config without the seg branch is refused.
  graph::ModelConfig no_seg = c_;
  no_seg.use_seg = false;
  no_seg.d_sbae = no_seg.c3();
  const std::string ck2 = dir + "/noseg.safetensors";
  ASSERT_TRUE(st::write_file(ck2, testing::random_checkpoint(no_seg, 2, false), testing::config_metadata(no_seg)).ok());
  o.weights = ck2;
  o.darknet_img.clear();
  o.darknet_seg = dw;
  EXPECT_EQ(convert(o, &sum).message(),
            "--darknet-seg given but the config has use_seg = false (no sbae.vis_enc_seg)");
}

}  // namespace
}  // namespace osmi::convert
