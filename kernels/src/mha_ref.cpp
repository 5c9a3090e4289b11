// nn.MultiheadAttention (batch_first, no masks, no bias_k/v) with SeqTR's position terms, spec §5:
// packed q|k|v projection rows, head j = columns j*d_h..(j+1)*d_h-1, softmax(Q K^T / sqrt(d_h))
// max-subtracted, then out_proj. Dot products and softmax sums in double.
#include <cmath>

#include "osmi/kernels/reference.h"

namespace osmi::kernels {
namespace {

// rows x e input (x + pos, the sum rounded to float32 as PyTorch forms it) projected by the
// [e][e] block w with bias b: y [rows][e].
void project(int rows, int e, const float* x, const float* pos, const float* w, const float* b,
             float* y) {
  for (int i = 0; i < rows; ++i) {
    const float* xi = x + static_cast<size_t>(i) * e;
    const float* pi = pos ? pos + static_cast<size_t>(i) * e : nullptr;
    for (int o = 0; o < e; ++o) {
      const float* wo = w + static_cast<size_t>(o) * e;
      double acc = b[o];
      for (int j = 0; j < e; ++j) {
        const float xv = pi ? xi[j] + pi[j] : xi[j];
        acc += static_cast<double>(xv) * wo[j];
      }
      y[static_cast<size_t>(i) * e + o] = static_cast<float>(acc);
    }
  }
}

}  // namespace

// Q [lq][e] | K [lk][e] | V [lk][e] | O [lq][e] | scores [lk]
size_t mha_scratch_floats(const MhaShape& s) {
  return static_cast<size_t>(2 * s.lq + 2 * s.lk) * s.e + static_cast<size_t>(s.lk);
}

void mha_ref(const MhaShape& s, const MhaWeights& w, const float* q_in, const float* q_pos,
             const float* kv_in, const float* k_pos, float* out, float* scratch) {
  const int e = s.e, dh = s.e / s.heads;
  const size_t ee = static_cast<size_t>(e) * e;
  float* q = scratch;
  float* k = q + static_cast<size_t>(s.lq) * e;
  float* v = k + static_cast<size_t>(s.lk) * e;
  float* o = v + static_cast<size_t>(s.lk) * e;
  float* scores = o + static_cast<size_t>(s.lq) * e;

  project(s.lq, e, q_in, q_pos, w.in_w, w.in_b, q);
  project(s.lk, e, kv_in, k_pos, w.in_w + ee, w.in_b + e, k);
  project(s.lk, e, kv_in, nullptr, w.in_w + 2 * ee, w.in_b + 2 * e, v);

  const double inv_sqrt_dh = 1.0 / std::sqrt(static_cast<double>(dh));
  for (int hd = 0; hd < s.heads; ++hd) {
    const int c0 = hd * dh;
    for (int i = 0; i < s.lq; ++i) {
      const float* qi = q + static_cast<size_t>(i) * e + c0;
      double max_score = -INFINITY;
      for (int j = 0; j < s.lk; ++j) {
        const float* kj = k + static_cast<size_t>(j) * e + c0;
        double dot = 0.0;
        for (int d = 0; d < dh; ++d) dot += static_cast<double>(qi[d]) * kj[d];
        scores[j] = static_cast<float>(dot * inv_sqrt_dh);
        if (scores[j] > max_score) max_score = scores[j];
      }
      // Unnormalised weights exp(s - max) <= 1 kept in float (relative error 6e-8, far inside
      // the §13 tolerance); their sum and the weighted sums of V in double.
      double denom = 0.0;
      for (int j = 0; j < s.lk; ++j) {
        scores[j] = static_cast<float>(std::exp(scores[j] - max_score));
        denom += scores[j];
      }
      float* oi = o + static_cast<size_t>(i) * e + c0;
      for (int d = 0; d < dh; ++d) {
        double acc = 0.0;
        for (int j = 0; j < s.lk; ++j)
          acc += static_cast<double>(scores[j]) * v[static_cast<size_t>(j) * e + c0 + d];
        oi[d] = static_cast<float>(acc / denom);
      }
    }
  }
  // All inputs are consumed above, so out may alias q_in or kv_in.
  project(s.lq, e, o, nullptr, w.out_w, w.out_b, out);
}

}  // namespace osmi::kernels
