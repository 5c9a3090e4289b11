// PyTorch / POT parity of the reference kernels, per module (spec §13), over the goldens written by
// tests/python/gen_module_goldens.py. The directory is $OSMI_MODULE_GOLDENS when set (the live
// ctest regenerates goldens there with a fresh seed), else the committed tests/data/modules.
// Tolerances: float32 modules max|d| <= 1e-4 * (1 + max|ref|) (spec §13); Sinkhorn |dL| <= 1e-6
// relative to POT in float64 with the same iteration count (spec §11).
#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <cstdlib>
#include <filesystem>
#include <iomanip>
#include <sstream>
#include <string>
#include <vector>

#include "../common/isa_param.h"
#include "osmi/kernels/conv_winograd.h"
#include "osmi/kernels/dispatch.h"
#include "osmi/kernels/reference.h"
#include "safetensors.h"

namespace k = osmi::kernels;
namespace fs = std::filesystem;

namespace {

std::string goldens_dir() {
  const char* env = std::getenv("OSMI_MODULE_GOLDENS");
  return (env && *env) ? env : OSMI_MODULE_GOLDENS_DEFAULT;
}

// One golden file: typed access to tensors (shape-checked) and metadata.
struct Golden {
  std::string path;
  osmi::st::File file;

  const std::string& meta(const std::string& key) const {
    static const std::string missing;
    auto it = file.metadata().find(key);
    if (it == file.metadata().end()) {
      ADD_FAILURE() << path << ": metadata '" << key << "' missing";
      return missing;
    }
    return it->second;
  }
  int i(const std::string& key) const { return std::atoi(meta(key).c_str()); }
  double d(const std::string& key) const { return std::strtod(meta(key).c_str(), nullptr); }
  bool has(const std::string& name) const { return file.find(name) != nullptr; }

  const osmi::st::TensorView* view(const std::string& name, std::vector<int64_t> shape) const {
    const auto* t = file.find(name);
    if (!t) {
      ADD_FAILURE() << path << ": tensor '" << name << "' missing";
      return nullptr;
    }
    if (t->shape != shape) {
      ADD_FAILURE() << path << ": tensor '" << name << "' has an unexpected shape";
      return nullptr;
    }
    return t;
  }
  std::vector<float> f32(const std::string& name, std::vector<int64_t> shape) const {
    const auto* t = view(name, std::move(shape));
    return t ? osmi::st::to_f32(*t) : std::vector<float>();
  }
  std::vector<double> f64(const std::string& name, std::vector<int64_t> shape) const {
    const auto* t = view(name, std::move(shape));
    return t ? osmi::st::to_f64(*t) : std::vector<double>();
  }
};

// Every golden of `kind` in the directory, sorted by file name; at least one must exist.
std::vector<Golden> load_kind(const std::string& kind) {
  std::vector<Golden> out;
  const std::string dir = goldens_dir();
  std::error_code ec;
  std::vector<fs::path> files;
  for (const auto& entry : fs::directory_iterator(dir, ec))
    if (entry.path().extension() == ".safetensors") files.push_back(entry.path());
  if (ec) ADD_FAILURE() << "cannot list goldens dir " << dir << ": " << ec.message();
  std::sort(files.begin(), files.end());
  for (const auto& p : files) {
    Golden g;
    g.path = p.string();
    const osmi::Status st = osmi::st::File::open(g.path, &g.file);
    if (!st.ok()) {
      ADD_FAILURE() << st.message();
      continue;
    }
    auto it = g.file.metadata().find("kind");
    if (it != g.file.metadata().end() && it->second == kind) out.push_back(std::move(g));
  }
  if (out.empty()) ADD_FAILURE() << "no '" << kind << "' goldens in " << dir;
  return out;
}

// Spec §13 per-module tolerance.
void expect_close(const Golden& g, const std::vector<float>& got, const std::vector<float>& ref) {
  ASSERT_EQ(got.size(), ref.size()) << g.path;
  ASSERT_FALSE(ref.empty()) << g.path;
  double max_ref = 0, max_diff = 0;
  for (size_t i = 0; i < ref.size(); ++i) {
    max_ref = std::max(max_ref, double(std::abs(ref[i])));
    const double diff = std::abs(double(got[i]) - ref[i]);
    max_diff = std::isnan(diff) ? INFINITY : std::max(max_diff, diff);
  }
  const double tol = 1e-4 * (1.0 + max_ref);
  EXPECT_LE(max_diff, tol) << g.path << ": max|d| " << max_diff << " over " << ref.size()
                           << " values (max|ref| " << max_ref << ")";
  std::ostringstream diff_text;
  diff_text << std::scientific << std::setprecision(2) << max_diff << " (max|ref| " << max_ref
            << ")";
  testing::Test::RecordProperty(fs::path(g.path).stem().string() + "_max_abs_diff",
                                diff_text.str());
}

k::MhaWeights mha_weights(const Golden& g, const std::string& prefix, int e,
                          std::vector<std::vector<float>>& store) {
  store.push_back(g.f32(prefix + "in_proj_weight", {3 * e, e}));
  store.push_back(g.f32(prefix + "in_proj_bias", {3 * e}));
  store.push_back(g.f32(prefix + "out_proj.weight", {e, e}));
  store.push_back(g.f32(prefix + "out_proj.bias", {e}));
  const size_t n = store.size();
  return {store[n - 4].data(), store[n - 3].data(), store[n - 2].data(), store[n - 1].data()};
}

k::FfnNormWeights ffn_weights(const Golden& g, int e, int ff,
                              std::vector<std::vector<float>>& store) {
  store.push_back(g.f32("w.linear1.weight", {ff, e}));
  store.push_back(g.f32("w.linear1.bias", {ff}));
  store.push_back(g.f32("w.linear2.weight", {e, ff}));
  store.push_back(g.f32("w.linear2.bias", {e}));
  const size_t n = store.size();
  return {store[n - 4].data(), store[n - 3].data(), store[n - 2].data(), store[n - 1].data()};
}

k::LnWeights ln_weights(const Golden& g, const std::string& name, int e,
                        std::vector<std::vector<float>>& store) {
  store.push_back(g.f32("w." + name + ".weight", {e}));
  store.push_back(g.f32("w." + name + ".bias", {e}));
  return {store[store.size() - 2].data(), store[store.size() - 1].data()};
}

}  // namespace

TEST(ModuleParity, Conv2dBatchNormLeakyReluWithBnFoldedHere) {
  for (const auto& g : load_kind("conv_bn_leaky")) {
    SCOPED_TRACE(g.path);
    const k::Conv2dShape s{g.i("cin"), g.i("h"), g.i("w"), g.i("cout"), g.i("k"), g.i("stride")};
    const auto x = g.f32("in.x", {s.cin, s.h, s.w});
    auto w = g.f32("w.conv.weight", {s.cout, s.cin, s.k, s.k});
    const auto gamma = g.f32("w.bn.weight", {s.cout}), beta = g.f32("w.bn.bias", {s.cout});
    const auto mean = g.f32("w.bn.running_mean", {s.cout});
    const auto var = g.f32("w.bn.running_var", {s.cout});
    const auto ref = g.f32("out", {s.cout, s.out_h(), s.out_w()});
    ASSERT_FALSE(HasFailure());
    // Spec §4.1 folding: w' = w * g / sqrt(var + eps), b' = beta - mean * g / sqrt(var + eps).
    const double eps = g.d("bn_eps");
    std::vector<float> bias(s.cout);
    const size_t per_out = static_cast<size_t>(s.cin) * s.k * s.k;
    for (int o = 0; o < s.cout; ++o) {
      const double scale = gamma[o] / std::sqrt(double(var[o]) + eps);
      for (size_t j = 0; j < per_out; ++j) w[o * per_out + j] = float(w[o * per_out + j] * scale);
      bias[o] = float(beta[o] - mean[o] * scale);
    }
    std::vector<float> y(ref.size());
    k::conv2d_ref(s, x.data(), w.data(), bias.data(), nullptr, k::Act::LeakyReLU,
                  float(g.d("slope")), y.data());
    expect_close(g, y, ref);
    // The runtime's Winograd paths for 3x3 (F(2x2, 3x3) and its stride-2 form, and F(4x4, 3x3)
    // at stride 1, which the runtime runs on wide feature maps) against PyTorch at the same
    // per-module tolerance, on every ISA this CPU runs.
    for (const k::WinoTile tile : {k::WinoTile::k2x2, k::WinoTile::k4x4}) {
      if (!k::conv_winograd_applies(s, tile)) continue;
      std::vector<float> u(k::conv_winograd_weight_floats(s, tile));
      k::pack_conv_weight_winograd(s, w.data(), u.data(), nullptr, tile);
      std::vector<float> scratch(k::conv2d_winograd_scratch_floats(s, 1, tile));
      for (k::Isa isa : osmi::test::supported_isas()) {
        osmi::test::IsaGuard guard(isa);
        SCOPED_TRACE(std::string(tile == k::WinoTile::k4x4 ? "winograd F(4x4) " : "winograd ") + k::isa_name(isa));
        std::vector<float> yw(ref.size(), -1.0f);
        k::conv2d_winograd(s, x.data(), u.data(), bias.data(), nullptr, k::Act::LeakyReLU,
                           float(g.d("slope")), yw.data(), scratch.data(), nullptr, tile);
        expect_close(g, yw, ref);
      }
    }
  }
}

TEST(ModuleParity, AvgPool2d) {
  for (const auto& g : load_kind("avgpool")) {
    SCOPED_TRACE(g.path);
    const int c = g.i("c"), h = g.i("h"), w = g.i("w");
    const auto x = g.f32("in.x", {c, h, w});
    const auto ref = g.f32("out", {c, h / 2, w / 2});
    ASSERT_FALSE(HasFailure());
    std::vector<float> y(ref.size());
    k::avgpool2x2_ref(c, h, w, x.data(), y.data());
    expect_close(g, y, ref);
  }
}

TEST(ModuleParity, GroupNormInBothLayouts) {
  for (const auto& g : load_kind("groupnorm")) {
    SCOPED_TRACE(g.path);
    const int c = g.i("c"), groups = g.i("groups"), hw = g.i("h") * g.i("w");
    const auto x = g.f32("in.x", {c, g.i("h"), g.i("w")});
    const auto gamma = g.f32("w.weight", {c}), beta = g.f32("w.bias", {c});
    const auto ref = g.f32("out", {c, g.i("h"), g.i("w")});
    ASSERT_FALSE(HasFailure());
    const float eps = float(g.d("eps"));
    std::vector<float> y(ref.size());
    k::groupnorm_nchw_ref(c, hw, groups, x.data(), gamma.data(), beta.data(), eps, y.data());
    expect_close(g, y, ref);
    std::vector<float> xt(x.size()), yt(x.size()), ref_t(x.size());
    k::nchw_to_tokens_ref(c, hw, x.data(), xt.data());
    k::nchw_to_tokens_ref(c, hw, ref.data(), ref_t.data());
    k::groupnorm_tokens_ref(hw, c, groups, xt.data(), gamma.data(), beta.data(), eps, yt.data());
    expect_close(g, yt, ref_t);
  }
}

TEST(ModuleParity, LayerNorm) {
  for (const auto& g : load_kind("layernorm")) {
    SCOPED_TRACE(g.path);
    const int m = g.i("m"), n = g.i("n");
    const auto x = g.f32("in.x", {m, n});
    const auto gamma = g.f32("w.weight", {n}), beta = g.f32("w.bias", {n});
    const auto ref = g.f32("out", {m, n});
    ASSERT_FALSE(HasFailure());
    std::vector<float> y(ref.size());
    k::layernorm_ref(m, n, x.data(), nullptr, gamma.data(), beta.data(), float(g.d("eps")),
                     y.data());
    expect_close(g, y, ref);
  }
}

TEST(ModuleParity, Linear) {
  for (const auto& g : load_kind("linear")) {
    SCOPED_TRACE(g.path);
    const int m = g.i("m"), kk = g.i("k"), n = g.i("n");
    const auto x = g.f32("in.x", {m, kk});
    const auto w = g.f32("w.weight", {n, kk}), b = g.f32("w.bias", {n});
    const auto ref = g.f32("out", {m, n});
    ASSERT_FALSE(HasFailure());
    std::vector<float> y(ref.size());
    k::linear_ref(m, kk, n, x.data(), w.data(), b.data(), nullptr, k::Act::None, 0.0f, y.data());
    expect_close(g, y, ref);
  }
}

TEST(ModuleParity, MultiheadAttentionMemoryLengths) {
  bool saw_lk1 = false, saw_lk_many = false;
  for (const auto& g : load_kind("mha")) {
    SCOPED_TRACE(g.path);
    const k::MhaShape s{g.i("lq"), g.i("lk"), g.i("e"), g.i("heads")};
    saw_lk1 |= s.lk == 1;
    saw_lk_many |= s.lk > 1 && s.lq != s.lk;
    std::vector<std::vector<float>> store;
    const auto wts = mha_weights(g, "w.", s.e, store);
    const auto q = g.f32("in.q", {s.lq, s.e}), kv = g.f32("in.kv", {s.lk, s.e});
    std::vector<float> qpos, kpos;
    if (g.i("pos")) {
      qpos = g.f32("in.q_pos", {s.lq, s.e});
      kpos = g.f32("in.k_pos", {s.lk, s.e});
    }
    const auto ref = g.f32("out", {s.lq, s.e});
    ASSERT_FALSE(HasFailure());
    std::vector<float> y(ref.size()), scratch(k::mha_scratch_floats(s));
    k::mha_ref(s, wts, q.data(), qpos.empty() ? nullptr : qpos.data(), kv.data(),
               kpos.empty() ? nullptr : kpos.data(), y.data(), scratch.data());
    expect_close(g, y, ref);
  }
  EXPECT_TRUE(saw_lk1) << "spec §13 wants memory length 1 covered";
  EXPECT_TRUE(saw_lk_many) << "spec §13 wants memory length > 1 with L_q != L_m covered";
}

TEST(ModuleParity, TransformerEncoderLayerStockAndPositionEmbedded) {
  bool saw_pos = false;
  for (const auto& g : load_kind("encoder_layer")) {
    SCOPED_TRACE(g.path);
    const int e = g.i("e"), heads = g.i("heads"), ff = g.i("ff"), l = g.i("l");
    std::vector<std::vector<float>> store;
    store.reserve(16);
    const k::EncoderLayerWeights w{mha_weights(g, "w.self_attn.", e, store),
                                   ffn_weights(g, e, ff, store), ln_weights(g, "norm1", e, store),
                                   ln_weights(g, "norm2", e, store)};
    const auto x = g.f32("in.x", {l, e});
    std::vector<float> pos;
    if (g.i("pos")) pos = g.f32("in.pos", {l, e});
    saw_pos |= !pos.empty();
    const auto ref = g.f32("out", {l, e});
    ASSERT_FALSE(HasFailure());
    std::vector<float> y(ref.size()), scratch(k::encoder_layer_scratch_floats(l, e, heads, ff));
    k::encoder_layer_ref(l, e, heads, ff, float(g.d("eps")), w, x.data(),
                         pos.empty() ? nullptr : pos.data(), y.data(), scratch.data());
    expect_close(g, y, ref);
  }
  EXPECT_TRUE(saw_pos) << "the position-embedded encoder layer (P != 0) is not covered";
}

TEST(ModuleParity, TransformerDecoderLayerStockAndPositionEmbedded) {
  bool saw_pos = false, saw_lk1 = false;
  for (const auto& g : load_kind("decoder_layer")) {
    SCOPED_TRACE(g.path);
    const int e = g.i("e"), heads = g.i("heads"), ff = g.i("ff"), lq = g.i("lq"), lk = g.i("lk");
    std::vector<std::vector<float>> store;
    store.reserve(16);
    const k::DecoderLayerWeights w{
        mha_weights(g, "w.self_attn.", e, store), mha_weights(g, "w.multihead_attn.", e, store),
        ffn_weights(g, e, ff, store),             ln_weights(g, "norm1", e, store),
        ln_weights(g, "norm2", e, store),         ln_weights(g, "norm3", e, store)};
    const auto tgt = g.f32("in.tgt", {lq, e}), mem = g.f32("in.mem", {lk, e});
    std::vector<float> qpos, mpos;
    if (g.i("pos")) {
      qpos = g.f32("in.query_pos", {lq, e});
      mpos = g.f32("in.memory_pos", {lk, e});
    }
    saw_pos |= !qpos.empty();
    saw_lk1 |= lk == 1;
    const auto ref = g.f32("out", {lq, e});
    ASSERT_FALSE(HasFailure());
    std::vector<float> y(ref.size()),
        scratch(k::decoder_layer_scratch_floats(lq, lk, e, heads, ff));
    k::decoder_layer_ref(lq, lk, e, heads, ff, float(g.d("eps")), w, tgt.data(), mem.data(),
                         qpos.empty() ? nullptr : qpos.data(), mpos.empty() ? nullptr : mpos.data(),
                         y.data(), scratch.data());
    expect_close(g, y, ref);
  }
  EXPECT_TRUE(saw_pos) << "the position-embedded decoder layer (P, Q != 0) is not covered";
  EXPECT_TRUE(saw_lk1) << "the SBAE-shaped decoder layer (memory length 1) is not covered";
}

TEST(ModuleParity, SinePositionalEncoding2d) {
  for (const auto& g : load_kind("posenc")) {
    SCOPED_TRACE(g.path);
    const int h = g.i("h"), w = g.i("w"), nf = g.i("num_feats");
    const auto ref = g.f32("out", {h * w, 2 * nf});
    ASSERT_FALSE(HasFailure());
    std::vector<float> p(ref.size());
    k::sine_posenc2d_ref(h, w, nf, float(g.d("temperature")), float(g.d("scale")),
                         float(g.d("eps")), p.data());
    expect_close(g, p, ref);
    // The float32 formula is followed step by step, so it is far closer than the module bound.
    double max_diff = 0;
    for (size_t i = 0; i < p.size(); ++i) max_diff = std::max(max_diff, double(std::abs(p[i] - ref[i])));
    EXPECT_LT(max_diff, 1e-6);
  }
}

TEST(ModuleParity, SinkhornLogMatchesPot) {
  for (const auto& g : load_kind("sinkhorn")) {
    SCOPED_TRACE(g.path);
    const int n1 = g.i("n1"), n2 = g.i("n2");
    const auto src = g.f64("in.src", {n1, 2}), dst = g.f64("in.dst", {n2, 2});
    const auto ref = g.f64("out", {1});
    ASSERT_FALSE(HasFailure());
    std::vector<double> scratch(k::sinkhorn_points_scratch_doubles(n1, n2));
    const auto r = k::sinkhorn_points_ref(n1, src.data(), n2, dst.data(), g.d("reg"),
                                          g.i("max_iter"), g.d("tol"), scratch.data());
    EXPECT_LE(std::abs(r.cost - ref[0]), 1e-6 * std::abs(ref[0]))
        << "cost " << r.cost << " vs POT " << ref[0];
    std::ostringstream diff_text;
    diff_text << std::scientific << std::setprecision(2) << std::abs(r.cost - ref[0]) / ref[0];
    testing::Test::RecordProperty(fs::path(g.path).stem().string() + "_rel_cost_diff",
                                  diff_text.str());
    EXPECT_EQ(r.iterations, g.i("iterations"));
    const double err = g.d("marginal_error");
    EXPECT_LE(std::abs(r.marginal_error - err), 1e-6 * err + 1e-15)
        << "marginal error " << r.marginal_error << " vs POT " << err;
  }
}

TEST(ModuleParity, RasteriserMasksAreBitIdenticalToThePythonSide) {
  for (const auto& g : load_kind("raster")) {
    SCOPED_TRACE(g.path);
    const int h = g.i("h"), w = g.i("w"), n = g.i("n");
    const auto uv = g.f64("in.uv", {n, 2});
    const auto ref = g.f32("out", {h, w});
    ASSERT_FALSE(HasFailure());
    // Spec §10.1 in float64: x = u * W, y = v * H.
    std::vector<double> xy(2 * n), scratch(n);
    for (int i = 0; i < n; ++i) {
      xy[2 * i] = uv[2 * i] * double(w);
      xy[2 * i + 1] = uv[2 * i + 1] * double(h);
    }
    std::vector<uint8_t> mask(static_cast<size_t>(h) * w);
    k::rasterize_polygon_evenodd(n, xy.data(), h, w, mask.data(), scratch.data());
    int mismatches = 0, on = 0;
    for (size_t i = 0; i < mask.size(); ++i) {
      mismatches += (mask[i] == 255) != (ref[i] == 1.0f);
      on += mask[i] == 255;
    }
    EXPECT_EQ(mismatches, 0) << "of " << mask.size() << " pixels (" << on << " on)";
  }
}
