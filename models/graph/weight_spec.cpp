#include "graph/weight_spec.h"


namespace osmi::graph {
namespace {

void add(std::vector<WeightSpec>* w, std::string name, std::vector<int64_t> shape) {
  w->push_back({std::move(name), std::move(shape), true});
}

void add_linear(std::vector<WeightSpec>* w, const std::string& p, int64_t out, int64_t in) {
  add(w, p + ".weight", {out, in});
  add(w, p + ".bias", {out});
}

void add_norm(std::vector<WeightSpec>* w, const std::string& p, int64_t n) {
  add(w, p + ".weight", {n});
  add(w, p + ".bias", {n});
}

void add_mha(std::vector<WeightSpec>* w, const std::string& p, int64_t e) {
  add(w, p + ".in_proj_weight", {3 * e, e});
  add(w, p + ".in_proj_bias", {3 * e});
  add_linear(w, p + ".out_proj", e, e);
}

// nn.TransformerEncoderLayer / nn.TransformerDecoderLayer keys in state_dict order.
void add_layer(std::vector<WeightSpec>* w, const std::string& p, int64_t e, int64_t ff,
               bool decoder) {
  add_mha(w, p + ".self_attn", e);
  if (decoder) add_mha(w, p + ".multihead_attn", e);
  add_linear(w, p + ".linear1", ff, e);
  add_linear(w, p + ".linear2", e, ff);
  add_norm(w, p + ".norm1", e);
  add_norm(w, p + ".norm2", e);
  if (decoder) add_norm(w, p + ".norm3", e);
}

}  // namespace

std::vector<ConvModuleSpec> darknet_convs(const ModelConfig& c, const std::string& encoder) {
  std::vector<ConvModuleSpec> convs;
  const std::string base = encoder + ".darknet.";
  auto single = [&](int module, int cin, int cout, int k, int stride) {
    convs.push_back({base + std::to_string(module), cin, cout, k, stride, module, -1, -1, false});
  };
  // DarknetBlock(ch, n, shortcut): n x [1x1 ch->ch/2, 3x3 ch/2->ch] (+ block input if shortcut).
  auto block = [&](int module, int ch, int n, bool shortcut) {
    for (int b = 0; b < n; ++b) {
      const std::string p = base + std::to_string(module) + ".module_list." + std::to_string(b);
      convs.push_back({p + ".0", ch, ch / 2, 1, 1, module, b, 0, false});
      convs.push_back({p + ".1", ch / 2, ch, 3, 1, module, b, 1, shortcut});
    }
  };
  const int w = c.w0;
  single(0, 3, w, 3, 1);
  single(1, w, 2 * w, 3, 2);
  block(2, 2 * w, c.blocks[0], true);
  single(3, 2 * w, 4 * w, 3, 2);
  block(4, 4 * w, c.blocks[1], true);
  single(5, 4 * w, 8 * w, 3, 2);
  block(6, 8 * w, c.blocks[2], true);
  single(7, 8 * w, 16 * w, 3, 2);
  block(8, 16 * w, c.blocks[3], true);
  single(9, 16 * w, 32 * w, 3, 2);
  block(10, 32 * w, c.blocks[4], true);
  block(11, 32 * w, c.neck_blocks, false);  // first YOLOv3 head convs: no residual
  single(12, 32 * w, 16 * w, 1, 1);
  single(13, 16 * w, 32 * w, 3, 1);
  return convs;
}

int darknet_backbone_conv_count(const ModelConfig& c) {
  int n = 0;
  for (const ConvModuleSpec& m : darknet_convs(c, "x")) n += m.module <= 10 ? 1 : 0;
  return n;
}

std::vector<ConvModuleSpec> fusion_convs(const ModelConfig& c, const std::string& fusion) {
  const int a = c.c1(), m = c.c1() + c.c2(), t = m + c.c3();
  return {
      {fusion + ".down_bot2mid.1", a, a, 3, 1},
      {fusion + ".down_mid2top.1", m, m, 3, 1},
      {fusion + ".top_project.0", t, t, 3, 1},
      {fusion + ".top_project.1", t, c.c3(), 1, 1},
  };
}

std::vector<WeightSpec> conv_module_weights(const ConvModuleSpec& m) {
  const int64_t co = m.cout;
  return {
      {m.path + ".conv.weight", {co, m.cin, m.k, m.k}, true},
      {m.path + ".bn.weight", {co}, true},
      {m.path + ".bn.bias", {co}, true},
      {m.path + ".bn.running_mean", {co}, false},
      {m.path + ".bn.running_var", {co}, false},
  };
}

std::vector<WeightSpec> expected_weights(const ModelConfig& c) {
  std::vector<WeightSpec> w;
  auto add_convs = [&](const std::vector<ConvModuleSpec>& convs) {
    for (const ConvModuleSpec& m : convs)
      for (WeightSpec& s : conv_module_weights(m)) w.push_back(std::move(s));
  };
  add_convs(darknet_convs(c, "sbae.vis_enc_img"));
  if (c.use_seg) add_convs(darknet_convs(c, "sbae.vis_enc_seg"));
  add_convs(fusion_convs(c, "sbae.fusion_img"));
  if (c.use_seg) add_convs(fusion_convs(c, "sbae.fusion_seg"));
  if (c.use_ova) add_linear(&w, "ova.upsample", c.d_ova, c.d_os);
  add_linear(&w, "sbae.lang_proj", c.d_sbae, c.lang_in());
  for (int l = 0; l < c.n_crs; ++l)
    add_layer(&w, "sbae.cross_attn.layers." + std::to_string(l), c.d_sbae, c.ff_sbae, true);
  add(&w, "otvp.input_proj.conv.weight", {c.d, c.d_sbae, 1, 1});
  add(&w, "otvp.input_proj.conv.bias", {c.d});
  add_norm(&w, "otvp.input_proj.gn", c.d);
  for (int l = 0; l < c.n_enc; ++l)
    add_layer(&w, "otvp.encoder.layers." + std::to_string(l), c.d, c.ff, false);
  for (int l = 0; l < c.n_dec; ++l)
    add_layer(&w, "otvp.decoder.layers." + std::to_string(l), c.d, c.ff, true);
  add_norm(&w, "otvp.decoder.norm", c.d);
  add(&w, "otvp.query_embed.weight", {c.N_q, c.d});
  add_linear(&w, "otvp.vertex_head", 2, c.d);
  return w;
}

bool is_optional_key(const ModelConfig& c, const std::string& name) {
  static const std::string kSuffix = ".bn.num_batches_tracked";
  if (name.size() <= kSuffix.size() || !name.ends_with(kSuffix)) return false;
  const std::string path = name.substr(0, name.size() - kSuffix.size());
  std::vector<ConvModuleSpec> all = darknet_convs(c, "sbae.vis_enc_img");
  auto append = [&](std::vector<ConvModuleSpec> v) { all.insert(all.end(), v.begin(), v.end()); };
  if (c.use_seg) append(darknet_convs(c, "sbae.vis_enc_seg"));
  append(fusion_convs(c, "sbae.fusion_img"));
  if (c.use_seg) append(fusion_convs(c, "sbae.fusion_seg"));
  for (const ConvModuleSpec& m : all)
    if (m.path == path) return true;
  return false;
}

uint64_t trainable_params(const std::vector<WeightSpec>& w) {
  uint64_t n = 0;
  for (const WeightSpec& s : w) n += s.trainable ? static_cast<uint64_t>(s.numel()) : 0;
  return n;
}

const std::vector<std::string>& count_rows() {
  static const std::vector<std::string> kRows = {
      "sbae.vis_enc_img", "sbae.vis_enc_seg", "sbae.fusion_img", "sbae.fusion_seg",
      "ova",              "sbae.lang_proj",   "sbae.cross_attn", "otvp.input_proj",
      "otvp.encoder",     "otvp.decoder",     "otvp.query_embed", "otvp.vertex_head"};
  return kRows;
}

std::string module_row(const std::string& name) {
  for (const std::string& row : count_rows())
    if (name == row || name.rfind(row + ".", 0) == 0) return row;
  return "";
}

}  // namespace osmi::graph
