// Packed transformer layers. Scratch: sub [l][e] (the sublayer output with its residual) |
// shared (mha_packed scratch, then the FFN's GEMM scratch and hidden [l][ff]).
#include <algorithm>

#include "osmi/kernels/gemm.h"
#include "osmi/kernels/norm.h"
#include "osmi/kernels/thread_pool.h"
#include "osmi/kernels/transformer.h"

namespace osmi::kernels {
namespace {

// y <- norm(y + linear2(relu(linear1(y)))), residual fused into linear2's epilogue.
size_t ffn_scratch(int l, int e, int ff, int threads) {
  return std::max(gemm_packed_scratch_floats(l, e, threads), gemm_packed_scratch_floats(l, ff, threads)) +
         static_cast<size_t>(l) * ff;
}

void ffn_block(int l, int e, int ff, float eps, const FfnPackedWeights& f, const LnWeights& n,
               float* y, float* sub, float* shared, ThreadPool* pool) {
  const int threads = pool ? pool->threads() : 1;
  float* gs = shared;
  float* hidden = shared + std::max(gemm_packed_scratch_floats(l, e, threads),
                                    gemm_packed_scratch_floats(l, ff, threads));
  GemmEpilogue e1;
  e1.bias = f.l1_b;
  e1.act = Act::ReLU;
  gemm_packed(l, ff, e, y, e, f.l1_w, hidden, ff, e1, pool, gs);
  GemmEpilogue e2;
  e2.bias = f.l2_b;
  e2.residual = y;
  e2.ldr = e;
  gemm_packed(l, e, ff, hidden, ff, f.l2_w, sub, e, e2, pool, gs);
  layernorm(l, e, sub, nullptr, n.w, n.b, eps, y, pool);
}

}  // namespace

size_t encoder_layer_packed_scratch_floats(int l, int e, int heads, int ff, int threads) {
  const size_t shared = std::max(mha_packed_scratch_floats({l, l, e, heads}, threads),
                                 ffn_scratch(l, e, ff, threads));
  return static_cast<size_t>(l) * e + shared;
}

void encoder_layer_packed(int l, int e, int heads, int ff, float eps, const EncoderLayerPacked& w,
                          const float* x, const float* pos, float* y, float* scratch,
                          ThreadPool* pool) {
  float* sub = scratch;
  float* shared = scratch + static_cast<size_t>(l) * e;
  mha_packed({l, l, e, heads}, w.sa, x, pos, x, pos, x, sub, shared, pool);
  layernorm(l, e, sub, nullptr, w.n1.w, w.n1.b, eps, y, pool);
  ffn_block(l, e, ff, eps, w.ffn, w.n2, y, sub, shared, pool);
}

size_t decoder_layer_packed_scratch_floats(int lq, int lk, int e, int heads, int ff, int threads) {
  const size_t shared = std::max({mha_packed_scratch_floats({lq, lq, e, heads}, threads),
                                  mha_packed_scratch_floats({lq, lk, e, heads}, threads),
                                  ffn_scratch(lq, e, ff, threads)});
  return static_cast<size_t>(lq) * e + shared;
}

void decoder_layer_packed(int lq, int lk, int e, int heads, int ff, float eps,
                          const DecoderLayerPacked& w, const float* tgt, const float* mem,
                          const float* qpos, const float* mpos, float* y, float* scratch,
                          ThreadPool* pool) {
  float* sub = scratch;
  float* shared = scratch + static_cast<size_t>(lq) * e;
  mha_packed({lq, lq, e, heads}, w.sa, tgt, qpos, tgt, qpos, tgt, sub, shared, pool);
  layernorm(lq, e, sub, nullptr, w.n1.w, w.n1.b, eps, y, pool);
  mha_packed({lq, lk, e, heads}, w.ca, y, qpos, mem, mpos, y, sub, shared, pool);
  layernorm(lq, e, sub, nullptr, w.n2.w, w.n2.b, eps, y, pool);
  ffn_block(lq, e, ff, eps, w.ffn, w.n3, y, sub, shared, pool);
}

}  // namespace osmi::kernels
