// Post-norm transformer layers (spec §4.6, §4.7, §5) on packed weights, composed of mha_packed,
// gemm_packed and layernorm with no extra copies: every residual add is fused into the epilogue
// of the GEMM that produces the sublayer output (sub = x + sublayer(x)), ReLU into linear1's
// epilogue, and LayerNorm then runs from the sublayer buffer into y. Same semantics as
// encoder_layer_ref / decoder_layer_ref; pool nullable (one ThreadPool per Session).
//
// Packed tensors (pack_weight_nk(n, k, w) of the PyTorch [n][k] weight):
//   self_attn / multihead_attn: in_proj_weight as one [3e][e] tensor, out_proj.weight [e][e];
//   linear1.weight [ff][e]; linear2.weight [e][ff].
// Everything else (biases, LayerNorm gamma/beta) stays plain. e % 16 == 0 (attention.h).
#pragma once
#include <cstddef>

#include "osmi/kernels/attention.h"
#include "osmi/kernels/reference.h"

namespace osmi::kernels {

class ThreadPool;

struct FfnPackedWeights {
  const float* l1_w; const float* l1_b;  // packed [ff][e], [ff]
  const float* l2_w; const float* l2_b;  // packed [e][ff], [e]
};
struct EncoderLayerPacked { MhaPackedWeights sa; FfnPackedWeights ffn; LnWeights n1, n2; };
struct DecoderLayerPacked { MhaPackedWeights sa, ca; FfnPackedWeights ffn; LnWeights n1, n2, n3; };

// x <- n1(x + sa(q=k=x+pos, v=x)); x <- n2(x + ffn(x)). pos nullable; y may not alias x.
// threads: the pool's thread count (1 without a pool), as for mha_packed_scratch_floats.
size_t encoder_layer_packed_scratch_floats(int l, int e, int heads, int ff, int threads);
void encoder_layer_packed(int l, int e, int heads, int ff, float eps, const EncoderLayerPacked& w,
                          const float* x, const float* pos, float* y, float* scratch,
                          ThreadPool* pool);

// t <- n1(t + sa(q=k=t+qpos, v=t)); t <- n2(t + ca(q=t+qpos, k=mem+mpos, v=mem));
// t <- n3(t + ffn(t)). qpos/mpos nullable; y may not alias tgt or mem.
size_t decoder_layer_packed_scratch_floats(int lq, int lk, int e, int heads, int ff, int threads);
void decoder_layer_packed(int lq, int lk, int e, int heads, int ff, float eps,
                          const DecoderLayerPacked& w, const float* tgt, const float* mem,
                          const float* qpos, const float* mpos, float* y, float* scratch,
                          ThreadPool* pool);

}  // namespace osmi::kernels
