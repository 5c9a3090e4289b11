#include "graph/osmi3d_graph.h"

#include <algorithm>
#include <cmath>
#include <utility>

#include "graph/weight_spec.h"
#include "osmi/kernels/conv.h"
#include "osmi/kernels/reference.h"
#include "osmi/kernels/transformer.h"

namespace osmi::graph {
namespace {

using Shape = std::vector<int64_t>;

// Accumulates tensors and ops; the first missing or mis-sized weight is kept as the error
// (the checkpoint check normally rules that out, so this guards direct callers).
class Builder {
 public:
  Builder(Graph* g, const WeightMap* w) : g_(*g), weights_(w) {}
  Status status() const { return status_; }

  int tensor(std::string name, TensorKind kind, Shape shape) {
    g_.tensors.push_back({std::move(name), kind, std::move(shape), {}});
    return static_cast<int>(g_.tensors.size()) - 1;
  }
  int activation(std::string name, Shape shape) {
    return tensor(std::move(name), TensorKind::Activation, std::move(shape));
  }
  const Shape& shape(int t) const { return g_.tensors[t].shape; }

  // Checkpoint values for `key` (nullptr for a shapes-only graph or on error).
  const std::vector<float>* source(const std::string& key, int64_t numel) {
    if (!weights_) return nullptr;
    auto it = weights_->find(key);
    if (it == weights_->end()) {
      fail("graph: weight '" + key + "' missing from the checkpoint");
      return nullptr;
    }
    if (static_cast<int64_t>(it->second.size()) != numel) {
      fail("graph: weight '" + key + "' has " + std::to_string(it->second.size()) +
           " values, expected " + std::to_string(numel));
      return nullptr;
    }
    return &it->second;
  }
  // A weight taken from the checkpoint unchanged (optionally viewed with another shape).
  int weight(const std::string& key, Shape shape) {
    const int t = tensor(key, TensorKind::Weight, std::move(shape));
    if (const std::vector<float>* v = source(key, g_.tensors[t].numel())) g_.tensors[t].data = *v;
    return t;
  }
  int weight_data(const std::string& name, Shape shape, std::vector<float> data) {
    const int t = tensor(name, TensorKind::Weight, std::move(shape));
    g_.tensors[t].data = std::move(data);
    return t;
  }

  void op(std::string name, OpOptions options, std::vector<int> inputs, std::vector<int> outputs,
          std::vector<int> weights, Stage stage, int scratch = -1) {
    g_.ops.push_back({std::move(name), std::move(options), std::move(inputs), std::move(outputs),
                      std::move(weights), scratch, stage});
  }

  // ConvModule (conv + folded BN + LeakyReLU 0.1), residual added after the activation.
  int conv_module(const ConvModuleSpec& m, int x, int residual, Stage stage, double bn_eps) {
    // A copy: the tensor() calls below grow g_.tensors, which would leave a reference dangling
    // (the scratch size at the end reads xs; found by the asan stage).
    const Shape xs = shape(x);
    const int64_t ho = (xs[1] + 2 * (m.k / 2) - m.k) / m.stride + 1;
    const int64_t wo = (xs[2] + 2 * (m.k / 2) - m.k) / m.stride + 1;
    const int64_t per_out = static_cast<int64_t>(m.cin) * m.k * m.k;
    std::vector<float> w, b;
    const auto* raw = source(m.path + ".conv.weight", m.cout * per_out);
    const auto* gamma = source(m.path + ".bn.weight", m.cout);
    const auto* beta = source(m.path + ".bn.bias", m.cout);
    const auto* mean = source(m.path + ".bn.running_mean", m.cout);
    const auto* var = source(m.path + ".bn.running_var", m.cout);
    if (var) {
      for (int o = 0; o < m.cout; ++o)
        if (!((*var)[o] >= 0.f)) {
          fail("graph: " + m.path + ".bn.running_var is negative at channel " +
               std::to_string(o) + " (BatchNorm variance must be >= 0)");
          var = nullptr;
          break;
        }
    }
    if (raw && gamma && beta && mean && var)
      fold_batchnorm(m.cout, per_out, raw->data(), gamma->data(), beta->data(), mean->data(),
                     var->data(), bn_eps, &w, &b);
    const int wt = weight_data(m.path + ".conv.weight", {m.cout, m.cin, m.k, m.k}, std::move(w));
    const int bt = weight_data(m.path + ".conv.bias", {m.cout}, std::move(b));
    const int y = activation(m.path, {m.cout, ho, wo});
    Conv2dOpts o;
    o.kernel = m.k;
    o.stride = m.stride;
    o.has_residual = residual >= 0;
    std::vector<int> inputs = {x};
    if (residual >= 0) inputs.push_back(residual);
    // Im2col panels of the packed conv kernel at one thread (frozen in the arena); a Session
    // with more threads adds the difference once at create (runtime/src/cpu_backend.cpp).
    const kernels::Conv2dShape cs{static_cast<int>(xs[0]), static_cast<int>(xs[1]),
                                  static_cast<int>(xs[2]), m.cout, m.k, m.stride};
    const int s = scratch(m.path, kernels::conv2d_scratch_floats(cs, 1));
    op(m.path, o, inputs, {y}, {wt, bt}, stage, s);
    return y;
  }

  std::vector<int> mha_weights(const std::string& p, int64_t e) {
    return {weight(p + ".in_proj_weight", {3 * e, e}), weight(p + ".in_proj_bias", {3 * e}),
            weight(p + ".out_proj.weight", {e, e}), weight(p + ".out_proj.bias", {e})};
  }
  // Schema weight order of the encoder (decoder=false) and decoder layers.
  std::vector<int> layer_weights(const std::string& p, int64_t e, int64_t ff, bool decoder) {
    std::vector<int> w = mha_weights(p + ".self_attn", e);
    if (decoder) {
      std::vector<int> ca = mha_weights(p + ".multihead_attn", e);
      w.insert(w.end(), ca.begin(), ca.end());
    }
    w.push_back(weight(p + ".linear1.weight", {ff, e}));
    w.push_back(weight(p + ".linear1.bias", {ff}));
    w.push_back(weight(p + ".linear2.weight", {e, ff}));
    w.push_back(weight(p + ".linear2.bias", {e}));
    for (int n = 1; n <= (decoder ? 3 : 2); ++n) {
      const std::string norm = p + ".norm" + std::to_string(n);
      w.push_back(weight(norm + ".weight", {e}));
      w.push_back(weight(norm + ".bias", {e}));
    }
    return w;
  }

  int scratch(const std::string& op_name, size_t floats) {
    return tensor(op_name + ".scratch", TensorKind::Scratch, {static_cast<int64_t>(floats)});
  }

 private:
  void fail(std::string msg) {
    if (status_.ok()) status_ = Status(StatusCode::kInvalidArgument, std::move(msg));
  }
  Graph& g_;
  const WeightMap* weights_;
  Status status_;
};

// Layer scratch: enough for the reference kernel and for the packed one at one thread, so the
// same file runs on either backend (a Session with more threads tops up once at create).
size_t encoder_scratch(int l, int e, int heads, int ff) {
  return std::max(kernels::encoder_layer_scratch_floats(l, e, heads, ff),
                  kernels::encoder_layer_packed_scratch_floats(l, e, heads, ff, 1));
}
size_t decoder_scratch(int lq, int lk, int e, int heads, int ff) {
  return std::max(kernels::decoder_layer_scratch_floats(lq, lk, e, heads, ff),
                  kernels::decoder_layer_packed_scratch_floats(lq, lk, e, heads, ff, 1));
}

struct Taps { int v1 = -1, v2 = -1, v3 = -1; };

// DarkNet modules 0..13; the second conv of each residual block adds the block input.
Taps darknet(Builder& b, const ModelConfig& c, const std::string& encoder, int x, Stage stage) {
  Taps taps;
  int block_input = x;
  for (const ConvModuleSpec& m : darknet_convs(c, encoder)) {
    if (m.sub == 0) block_input = x;
    x = b.conv_module(m, x, m.residual ? block_input : -1, stage, c.bn_eps);
    // The walk is in module order, so the last conv seen of module 6/8/13 is its output.
    if (m.module == 6) taps.v1 = x;
    if (m.module == 8) taps.v2 = x;
    if (m.module == 13) taps.v3 = x;
  }
  return taps;
}

int avgpool(Builder& b, const std::string& name, int x, Stage stage) {
  const Shape& s = b.shape(x);
  const int y = b.activation(name, {s[0], s[1] / 2, s[2] / 2});
  b.op(name, AvgPool2dOpts{}, {x}, {y}, {}, stage);
  return y;
}

int concat(Builder& b, const std::string& name, const std::vector<int>& xs, Stage stage) {
  Shape s = b.shape(xs[0]);
  for (size_t i = 1; i < xs.size(); ++i) s[0] += b.shape(xs[i])[0];
  const int y = b.activation(name, s);
  b.op(name, ConcatOpts{0}, xs, {y}, {}, stage);
  return y;
}

// §4.2 SimpleFusion bottom-up, without the language gate.
int fusion(Builder& b, const ModelConfig& c, const std::string& g, const Taps& t) {
  const std::vector<ConvModuleSpec> convs = fusion_convs(c, g);
  const Stage st = Stage::Fusion;
  int a = b.conv_module(convs[0], avgpool(b, g + ".down_bot2mid.0", t.v1, st), -1, st, c.bn_eps);
  int m = concat(b, g + ".concat_mid", {a, t.v2}, st);
  int bb = b.conv_module(convs[1], avgpool(b, g + ".down_mid2top.0", m, st), -1, st, c.bn_eps);
  int top = concat(b, g + ".concat_top", {bb, t.v3}, st);
  int f = b.conv_module(convs[2], top, -1, st, c.bn_eps);
  return b.conv_module(convs[3], f, -1, st, c.bn_eps);
}

// Linear at module `path` (weights "<path>.weight" [n,k], "<path>.bias" [n]); output [m,n].
int linear(Builder& b, const std::string& path, int x, int64_t m, int64_t k, int64_t n,
           Stage stage) {
  const int w = b.weight(path + ".weight", {n, k});
  const int bias = b.weight(path + ".bias", {n});
  const int y = b.activation(path, {m, n});
  b.op(path, LinearOpts{}, {x}, {y}, {w, bias}, stage);
  return y;
}

}  // namespace

void fold_batchnorm(int cout, size_t per_out, const float* weight, const float* gamma,
                    const float* beta, const float* mean, const float* var, double eps,
                    std::vector<float>* folded_weight, std::vector<float>* folded_bias) {
  folded_weight->resize(static_cast<size_t>(cout) * per_out);
  folded_bias->resize(cout);
  for (int o = 0; o < cout; ++o) {
    const double scale = static_cast<double>(gamma[o]) / std::sqrt(static_cast<double>(var[o]) + eps);
    for (size_t i = 0; i < per_out; ++i) {
      const size_t idx = static_cast<size_t>(o) * per_out + i;
      (*folded_weight)[idx] = static_cast<float>(static_cast<double>(weight[idx]) * scale);
    }
    (*folded_bias)[o] = static_cast<float>(static_cast<double>(beta[o]) -
                                           static_cast<double>(mean[o]) * scale);
  }
}

Status build_osmi3d_graph(const ModelConfig& c, const WeightMap* weights, Graph* out) {
  Status valid = validate_config(c);
  if (!valid.ok()) return valid;
  Graph g;
  g.config = c;
  g.has_weight_data = weights != nullptr;
  Builder b(&g, weights);
  const int64_t L = c.tokens();
  const float ln_eps = static_cast<float>(c.ln_eps);

  // ---- inputs (spec §2; preprocessing and pixel_scale are the caller's job) ----
  const int img = b.tensor("img", TensorKind::Input, {3, c.H, c.W});
  g.inputs.push_back(img);
  int seg = -1;
  if (c.use_seg) g.inputs.push_back(seg = b.tensor("seg", TensorKind::Input, {3, c.H, c.W}));
  const int h_llp = b.tensor("h_llp", TensorKind::Input, {c.d_llp});
  g.inputs.push_back(h_llp);
  int h_vci = -1, ova_feats = -1;
  if (c.use_vci) g.inputs.push_back(h_vci = b.tensor("h_vci", TensorKind::Input, {c.d_vci}));
  if (c.use_ova)
    g.inputs.push_back(ova_feats = b.tensor("ova_feats", TensorKind::Input, {c.N_near, c.d_os}));

  // ---- visual path: DarkNets, fusion, V_mix, tokens ----
  const Taps t_img = darknet(b, c, "sbae.vis_enc_img", img, Stage::DarknetImg);
  Taps t_seg;
  if (c.use_seg) t_seg = darknet(b, c, "sbae.vis_enc_seg", seg, Stage::DarknetSeg);
  int v_mix = fusion(b, c, "sbae.fusion_img", t_img);
  if (c.use_seg)
    v_mix = concat(b, "sbae.v_mix", {v_mix, fusion(b, c, "sbae.fusion_seg", t_seg)}, Stage::Fusion);
  int x = b.activation("sbae.tokens", {L, c.d_sbae});
  b.op("sbae.tokens", ToTokensOpts{}, {v_mix}, {x}, {}, Stage::Fusion);

  // ---- language side: OVA, h_mix, lang_proj ----
  std::vector<int> lang = {h_llp};
  if (c.use_vci) lang.push_back(h_vci);
  if (c.use_ova) {
    const int up = linear(b, "ova.upsample", ova_feats, c.N_near, c.d_os, c.d_ova, Stage::Language);
    const int h_ova = b.activation("ova.max", {c.d_ova});
    b.op("ova.max", MaxOverAxisOpts{0}, {up}, {h_ova}, {}, Stage::Language);
    lang.push_back(h_ova);
  }
  const int h_mix = lang.size() == 1 ? lang[0] : concat(b, "sbae.h_mix", lang, Stage::Language);
  // M = 1: the one-token cross-attention memory [1, d_sbae].
  const int memory =
      linear(b, "sbae.lang_proj", h_mix, 1, c.lang_in(), c.d_sbae, Stage::Language);

  // ---- SBAE: n_crs stock post-norm decoder layers, tgt = tokens, memory = h_mix, no pos ----
  for (int l = 0; l < c.n_crs; ++l) {
    const std::string p = "sbae.cross_attn.layers." + std::to_string(l);
    std::vector<int> w = b.layer_weights(p, c.d_sbae, c.ff_sbae, true);
    const int s = b.scratch(p, decoder_scratch(static_cast<int>(L), 1, c.d_sbae, c.h_sbae,
                                               c.ff_sbae));
    const int y = b.activation(p, {L, c.d_sbae});
    b.op(p, DecoderLayerOpts{c.d_sbae, c.h_sbae, c.ff_sbae, ln_eps, false, false}, {x, memory},
         {y}, w, Stage::Sbae, s);
    x = y;
  }

  // ---- OTVP ----
  // input_proj: the 1x1 conv is a Linear on tokens with its weight [d, d_sbae, 1, 1] viewed
  // [d, d_sbae] (same bytes).
  const int z0 = linear(b, "otvp.input_proj.conv", x, L, c.d_sbae, c.d, Stage::Otvp);
  int z = b.activation("otvp.input_proj.gn", {L, c.d});
  b.op("otvp.input_proj.gn", GroupNormOpts{c.gn_groups, 1e-5f, Layout::Tokens}, {z0}, {z},
       {b.weight("otvp.input_proj.gn.weight", {c.d}), b.weight("otvp.input_proj.gn.bias", {c.d})},
       Stage::Otvp);
  const int pos = b.activation("otvp.pos_enc", {L, c.d});
  SinePosEnc2DOpts pe;
  pe.h = c.grid_h();
  pe.w = c.grid_w();
  pe.num_feats = c.d / 2;
  b.op("otvp.pos_enc", pe, {}, {pos}, {}, Stage::Otvp);
  for (int l = 0; l < c.n_enc; ++l) {
    const std::string p = "otvp.encoder.layers." + std::to_string(l);
    std::vector<int> w = b.layer_weights(p, c.d, c.ff, false);
    const int s = b.scratch(p, encoder_scratch(static_cast<int>(L), c.d, c.h, c.ff));
    const int y = b.activation(p, {L, c.d});
    b.op(p, EncoderLayerOpts{c.d, c.h, c.ff, ln_eps, true}, {z, pos}, {y}, w, Stage::Otvp, s);
    z = y;
  }
  const int query_pos = b.weight("otvp.query_embed.weight", {c.N_q, c.d});
  int tq = b.activation("otvp.query_init", {c.N_q, c.d});
  b.op("otvp.query_init", FillOpts{0.f}, {}, {tq}, {}, Stage::Otvp);
  for (int l = 0; l < c.n_dec; ++l) {
    const std::string p = "otvp.decoder.layers." + std::to_string(l);
    std::vector<int> w = b.layer_weights(p, c.d, c.ff, true);
    const int s = b.scratch(p, decoder_scratch(c.N_q, static_cast<int>(L), c.d, c.h, c.ff));
    const int y = b.activation(p, {c.N_q, c.d});
    b.op(p, DecoderLayerOpts{c.d, c.h, c.ff, ln_eps, true, true}, {tq, z, query_pos, pos}, {y},
         w, Stage::Otvp, s);
    tq = y;
  }
  const int tn = b.activation("otvp.decoder.norm", {c.N_q, c.d});
  b.op("otvp.decoder.norm", LayerNormOpts{ln_eps, false}, {tq}, {tn},
       {b.weight("otvp.decoder.norm.weight", {c.d}), b.weight("otvp.decoder.norm.bias", {c.d})},
       Stage::Otvp);
  const int logits = linear(b, "otvp.vertex_head", tn, c.N_q, c.d, 2, Stage::Otvp);
  const int vertices = b.tensor("vertices", TensorKind::Output, {c.N_q, 2});
  b.op("otvp.sigmoid", SigmoidOpts{}, {logits}, {vertices}, {}, Stage::Otvp);
  g.outputs.push_back(vertices);

  if (!b.status().ok()) return b.status();
  g.param_count = trainable_params(expected_weights(c));
  *out = std::move(g);
  return Status::Ok();
}

}  // namespace osmi::graph
