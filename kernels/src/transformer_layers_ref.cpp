// Post-norm transformer layers (spec §4.6, §4.7, §5) composed from the reference MHA, Linear and
// LayerNorm kernels, in PyTorch's order: x = norm(x + sublayer(x)), FFN = linear2(relu(linear1)).
// Scratch: one [l][e] sublayer-output buffer, then space shared by MHA scratch and the FFN hidden.
#include <algorithm>

#include "osmi/kernels/reference.h"

namespace osmi::kernels {
namespace {

// y <- norm(y + ffn(y)); sub [l][e] and hidden [l][ff] are scratch.
void ffn_block(int l, int e, int ff, float eps, const FfnNormWeights& f, const LnWeights& n,
               float* y, float* sub, float* hidden) {
  linear_ref(l, e, ff, y, f.l1_w, f.l1_b, nullptr, Act::ReLU, 0.0f, hidden);
  linear_ref(l, ff, e, hidden, f.l2_w, f.l2_b, nullptr, Act::None, 0.0f, sub);
  layernorm_ref(l, e, y, sub, n.w, n.b, eps, y);
}

}  // namespace

size_t encoder_layer_scratch_floats(int l, int e, int heads, int ff) {
  const size_t shared = std::max(mha_scratch_floats({l, l, e, heads}),
                                 static_cast<size_t>(l) * ff);
  return static_cast<size_t>(l) * e + shared;
}

void encoder_layer_ref(int l, int e, int heads, int ff, float eps, const EncoderLayerWeights& w,
                       const float* x, const float* pos, float* y, float* scratch) {
  float* sub = scratch;                             // [l][e] sublayer output
  float* shared = scratch + static_cast<size_t>(l) * e;  // MHA scratch, then FFN hidden
  mha_ref({l, l, e, heads}, w.sa, x, pos, x, pos, sub, shared);
  layernorm_ref(l, e, x, sub, w.n1.w, w.n1.b, eps, y);
  ffn_block(l, e, ff, eps, w.ffn, w.n2, y, sub, shared);
}

size_t decoder_layer_scratch_floats(int lq, int lk, int e, int heads, int ff) {
  const size_t shared = std::max({mha_scratch_floats({lq, lq, e, heads}),
                                  mha_scratch_floats({lq, lk, e, heads}),
                                  static_cast<size_t>(lq) * ff});
  return static_cast<size_t>(lq) * e + shared;
}

void decoder_layer_ref(int lq, int lk, int e, int heads, int ff, float eps,
                       const DecoderLayerWeights& w, const float* tgt, const float* mem,
                       const float* qpos, const float* mpos, float* y, float* scratch) {
  float* sub = scratch;
  float* shared = scratch + static_cast<size_t>(lq) * e;
  mha_ref({lq, lq, e, heads}, w.sa, tgt, qpos, tgt, qpos, sub, shared);
  layernorm_ref(lq, e, tgt, sub, w.n1.w, w.n1.b, eps, y);
  mha_ref({lq, lk, e, heads}, w.ca, y, qpos, mem, mpos, sub, shared);
  layernorm_ref(lq, e, y, sub, w.n2.w, w.n2.b, eps, y);
  ffn_block(lq, e, ff, eps, w.ffn, w.n3, y, sub, shared);
}

}  // namespace osmi::kernels
