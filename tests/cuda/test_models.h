// Small models covering every op type of the schema, for the CUDA plan and parity tests (after
// tests/runtime/optimized_backend_test.cpp's all_ops, plus GroupNorm in the NCHW layout, a
// Linear without bias and a residual Linear).
#pragma once
#include "graph_builder.h"

namespace osmi::test {

// width: the transformer width (16: multiple of 16, the packed layouts; 24: row-major fallbacks).
inline GraphBuilder cuda_all_ops(uint32_t seed, int width = 16) {
  GraphBuilder g(seed);
  const int img = g.input("img", {3, 12, 10});
  const int c1 = g.conv2d("conv1", img, 20, 3, 1, fb::Activation::LeakyReLU);  // cout % 12 != 0
  const int c1b = g.conv2d("conv1b", c1, 8, 1, 1, fb::Activation::LeakyReLU);  // 1x1
  const int res = g.input("res", {8, 6, 5});
  const int c2 = g.conv2d("conv2", c1b, 8, 3, 2, fb::Activation::ReLU, res);   // s2 + residual
  // GroupNorm over the feature map (NCHW layout): 8 channels in 2 groups.
  const int gnw = g.weight("gn_nchw.weight", {8}, 0.5f);
  const int gnb = g.weight("gn_nchw.bias", {8}, 0.1f);
  const int c2n = g.activation("gn_nchw.out", {8, 6, 5});
  OpSpec gn_nchw("gn_nchw", fb::OpOptions::GroupNormOptions, [](flatbuffers::FlatBufferBuilder& f) {
    return fb::CreateGroupNormOptions(f, 2, 1e-5f, fb::Layout::NCHW).Union();
  });
  gn_nchw.inputs = {c2};
  gn_nchw.outputs = {c2n};
  gn_nchw.weights = {gnw, gnb};
  g.add_op(std::move(gn_nchw));
  const int pool = g.avgpool("pool", c2n);                                      // [8,3,2]
  const int tok = g.to_tokens("tokens", pool);                                  // [6,8]
  const int lang = g.input("lang", {1, 8});
  const int lin = g.linear("proj", tok, width, fb::Activation::LeakyReLU);      // [6,w]
  const int pe = g.posenc("pe", 3, 2, width / 2);                               // [6,w]
  const int gn = g.groupnorm_tokens("gn", lin, 4);
  const int enc = g.encoder("enc", gn, 4, 32, pe);
  const int mem = g.linear("lang_proj", lang, width);                           // [1,w]
  const int attn = g.mha("attn", enc, mem, 4);                                  // lk = 1
  const int self = g.mha("self", attn, attn, 2, pe, pe);                        // positions
  const int nobias = g.linear("nobias", self, width, fb::Activation::None, false, self);
  const int query = g.weight("query_embed", {3, width});
  OpSpec fill("zeros", fb::OpOptions::FillOptions, [](flatbuffers::FlatBufferBuilder& f) {
    return fb::CreateFillOptions(f, 0.0f).Union();
  });
  const int tgt = g.activation("tgt", {3, width});
  fill.outputs = {tgt};
  g.add_op(std::move(fill));
  const int dec = g.decoder("dec", tgt, nobias, 4, 32, query, pe);
  const int lnr = g.layernorm("ln", dec, tgt);
  const int head = g.linear("head", lnr, 2, fb::Activation::None, true, -1);
  const int sig = g.sigmoid("sig", head);                                       // [3,2]
  const int cat = g.concat("cat", {sig, sig}, 0);
  const int mx = g.max_over_axis("mx", cat, 0);
  const int gt = g.input("gt", {4, 2});
  const int ot = g.sinkhorn("ot", sig, gt, 0.05);
  g.mark_output(c2n);
  g.mark_output(enc);
  g.mark_output(mx);
  g.mark_output(ot);
  g.mark_output(lnr);
  return g;
}

}  // namespace osmi::test
