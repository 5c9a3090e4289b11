// mha_packed: projections by gemm_packed, the flash core (attention.cpp), out_proj with the
// residual in its epilogue. Scratch is carved front to back; the largest case (distinct q and
// kv inputs, both with positions) needs (3 lq + 3 lk) e floats plus the core's K^T.
#include <algorithm>

#include "osmi/kernels/attention.h"
#include "osmi/kernels/gemm.h"
#include "osmi/kernels/thread_pool.h"

namespace osmi::kernels {
namespace {

// y = a + b over n floats (the position sum, rounded to float as PyTorch forms x + pos).
void add_rows(size_t n, const float* a, const float* b, float* y) {
  for (size_t i = 0; i < n; ++i) y[i] = a[i] + b[i];
}

GemmEpilogue bias_ep(const float* bias) {
  GemmEpilogue ep;
  ep.bias = bias;
  return ep;
}

}  // namespace

// GEMM scratch (largest m and k of any projection) | carved buffers
static size_t mha_gemm_scratch(const MhaShape& s, int threads) {
  return gemm_packed_scratch_floats(std::max(s.lq, s.lk), s.e, threads);
}

size_t mha_packed_scratch_floats(const MhaShape& s, int threads) {
  return mha_gemm_scratch(s, threads) + static_cast<size_t>(3 * s.lq + 3 * s.lk) * s.e +
         attention_heads_scratch_floats(s.lk, s.e);
}

void mha_packed(const MhaShape& s, const MhaPackedWeights& w, const float* q_in,
                const float* q_pos, const float* kv_in, const float* k_pos,
                const float* residual, float* out, float* scratch, ThreadPool* pool) {
  const int e = s.e, lq = s.lq, lk = s.lk;
  const size_t ee = static_cast<size_t>(e) * e;  // packed floats of e weight rows (e % 16 == 0)
  float* gs = scratch;  // the GEMMs' activation-packing scratch, reused by each call in turn
  float* next = scratch + mha_gemm_scratch(s, pool ? pool->threads() : 1);
  auto gemm = [&](int m, int n, int k, const float* x, int ldx, const float* w_, float* y, int ldy,
                  const GemmEpilogue& ep) { gemm_packed(m, n, k, x, ldx, w_, y, ldy, ep, pool, gs); };
  auto take = [&next](size_t n) {
    float* p = next;
    next += n;
    return p;
  };
  const float* w_q = w.in_w;
  const float* w_k = w.in_w + ee;
  const float* w_v = w.in_w + 2 * ee;

  if (lk == 1) {  // softmax over one key == 1 exactly: out row = out_proj(v), broadcast
    float* v = take(e);
    float* row = take(e);
    gemm(1, e, e, kv_in, e, w_v, v, e, bias_ep(w.in_b + 2 * e));
    gemm(1, e, e, v, e, w.out_w, row, e, bias_ep(w.out_b));
    for (int i = 0; i < lq; ++i) {
      float* o = out + static_cast<size_t>(i) * e;
      if (residual) {
        const float* r = residual + static_cast<size_t>(i) * e;
        for (int n = 0; n < e; ++n) o[n] = row[n] + r[n];
      } else {
        std::copy(row, row + e, o);
      }
    }
    return;
  }

  const float* xq = q_in;
  if (q_pos) {
    float* t = take(static_cast<size_t>(lq) * e);
    add_rows(static_cast<size_t>(lq) * e, q_in, q_pos, t);
    xq = t;
  }
  const float *q, *k, *v;
  int ldq, ldk, ldv;
  if (q_in == kv_in && q_pos == k_pos && lq == lk) {
    if (!q_pos) {  // q = k = v input: one [l][3e] GEMM
      float* qkv = take(static_cast<size_t>(lq) * 3 * e);
      gemm(lq, 3 * e, e, q_in, e, w.in_w, qkv, 3 * e, bias_ep(w.in_b));
      q = qkv, k = qkv + e, v = qkv + 2 * e, ldq = ldk = ldv = 3 * e;
    } else {  // q = k = x + pos: one [l][2e] GEMM; v = x
      float* qk = take(static_cast<size_t>(lq) * 2 * e);
      float* vb = take(static_cast<size_t>(lq) * e);
      gemm(lq, 2 * e, e, xq, e, w_q, qk, 2 * e, bias_ep(w.in_b));
      gemm(lq, e, e, q_in, e, w_v, vb, e, bias_ep(w.in_b + 2 * e));
      q = qk, k = qk + e, v = vb, ldq = ldk = 2 * e, ldv = e;
    }
  } else {
    float* qb = take(static_cast<size_t>(lq) * e);
    gemm(lq, e, e, xq, e, w_q, qb, e, bias_ep(w.in_b));
    q = qb, ldq = e;
    if (!k_pos) {  // k and v share kv_in: one [lk][2e] GEMM
      float* kv = take(static_cast<size_t>(lk) * 2 * e);
      gemm(lk, 2 * e, e, kv_in, e, w_k, kv, 2 * e, bias_ep(w.in_b + e));
      k = kv, v = kv + e, ldk = ldv = 2 * e;
    } else {
      float* xk = take(static_cast<size_t>(lk) * e);
      add_rows(static_cast<size_t>(lk) * e, kv_in, k_pos, xk);
      float* kb = take(static_cast<size_t>(lk) * e);
      float* vb = take(static_cast<size_t>(lk) * e);
      gemm(lk, e, e, xk, e, w_k, kb, e, bias_ep(w.in_b + e));
      gemm(lk, e, e, kv_in, e, w_v, vb, e, bias_ep(w.in_b + 2 * e));
      k = kb, v = vb, ldk = ldv = e;
    }
  }
  float* o = take(static_cast<size_t>(lq) * e);
  float* core = take(attention_heads_scratch_floats(lk, e));
  attention_heads(lq, lk, e, s.heads, q, ldq, k, ldk, v, ldv, o, e, core, pool);
  GemmEpilogue ep = bias_ep(w.out_b);
  ep.residual = residual;
  ep.ldr = e;
  gemm(lq, e, e, o, e, w.out_w, out, e, ep);
}

}  // namespace osmi::kernels
