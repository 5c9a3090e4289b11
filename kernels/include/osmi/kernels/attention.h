// Fused multi-head attention on packed weights (spec §5, same semantics as mha_ref): Q/K/V
// projections by gemm_packed (one GEMM for every projection that shares an input), a flash-style
// core (QK^T, max-subtracted online softmax, x V in one pass over key blocks; at most one block
// of scores per query-row group ever exists), out_proj with an optional residual fused into
// its epilogue. Threads (pool nullable): the GEMMs split themselves; the core splits over
// heads x blocks of 48 query rows. Results do not depend on the thread count (every output
// element is computed by one thread in a fixed order).
//
// Packing: in_w is pack_weight_nk(3e, e, in_proj_weight) as one tensor and out_w is
// pack_weight_nk(e, e, out_proj.weight); the q|k|v row blocks are sliced out of the packed
// in_w at panel boundaries, so e must be a multiple of kGemmNr = 16 (2048 and 256 are). Biases
// stay plain.
//
// lk == 1 shortcut: the softmax over a single key is exactly 1, so every query row gets V's one
// row and the output is out_proj(v) broadcast over lq rows; the Q/K projections are skipped
// (SBAE's cross-attention: 2.5 GMAC -> 8 MMAC). Identical for finite inputs; where mha_ref would
// turn a non-finite query into NaN, this returns the finite broadcast row.
#pragma once
#include <cstddef>

#include "osmi/kernels/reference.h"

namespace osmi::kernels {

class ThreadPool;

struct MhaPackedWeights {
  const float* in_w;   // packed [3e][e]
  const float* in_b;   // [3e]
  const float* out_w;  // packed [e][e]
  const float* out_b;  // [e]
};

// threads: the pool's thread count (1 without a pool); the projections' GEMMs pack their
// activations into a slice of this scratch per thread (gemm_packed_scratch_floats).
size_t mha_packed_scratch_floats(const MhaShape& s, int threads);
// out [lq][e] = mha(q = q_in (+ q_pos), k = kv_in (+ k_pos), v = kv_in) (+ residual [lq][e]).
// Positions and residual nullable. out must not alias any input. When q_in == kv_in and
// q_pos == k_pos (self-attention) the q and k projections are one GEMM (q, k and v one GEMM
// when there are no positions).
void mha_packed(const MhaShape& s, const MhaPackedWeights& w, const float* q_in,
                const float* q_pos, const float* kv_in, const float* k_pos,
                const float* residual, float* out, float* scratch, ThreadPool* pool);

// The attention core alone, all heads: o[i][h*dh + d] = sum_j softmax_j(q_h[i] . k_h[j] /
// sqrt(dh)) v_h[j][d], dh = e / heads, rows of q, k, v, o with strides ldq, ldk, ldv, ldo.
size_t attention_heads_scratch_floats(int lk, int e);
void attention_heads(int lq, int lk, int e, int heads, const float* q, int ldq, const float* k,
                     int ldk, const float* v, int ldv, float* o, int ldo, float* scratch,
                     ThreadPool* pool);

}  // namespace osmi::kernels
