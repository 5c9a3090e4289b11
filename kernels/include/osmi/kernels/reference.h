// Scalar reference kernels: the ground truth for every op of the OSMI-3D graph (spec §5) and for
// the SIMD kernels of later work. Plain loops, float32 storage; reductions (dot products, means,
// variances, softmax sums) accumulate in double so the references sit well inside the spec §13
// tolerance against PyTorch. No I/O, no allocation: every buffer, scratch included, is the
// caller's. Batch size is 1; feature maps are [C,H,W], token matrices [L,C], row-major.
#pragma once
#include <cstddef>
#include <cstdint>

namespace osmi::kernels {

enum class Act : uint8_t { None = 0, ReLU = 1, LeakyReLU = 2, Sigmoid = 3 };

// ---- convolution / pooling (NCHW) ----
struct Conv2dShape {
  int cin, h, w;      // input
  int cout, k, stride;  // square kernel, padding k/2, dilation 1, groups 1
  int out_h() const { return (h + 2 * (k / 2) - k) / stride + 1; }
  int out_w() const { return (w + 2 * (k / 2) - k) / stride + 1; }
};
// y = act(conv(x) + bias) (+ residual after the activation). weight [cout][cin][k][k];
// bias and residual may be null. slope is LeakyReLU's negative slope.
void conv2d_ref(const Conv2dShape& s, const float* x, const float* weight, const float* bias,
                const float* residual, Act act, float slope, float* y);

// Non-overlapping 2x2 mean, floor mode: y [c][h/2][w/2].
void avgpool2x2_ref(int c, int h, int w, const float* x, float* y);

// [c][hw] -> [hw][c]
void nchw_to_tokens_ref(int c, int hw, const float* x, float* y);

// ---- dense ----
// y[m][n] = act(sum_k x[m][k] * weight[n][k] + bias[n]) (+ residual[m][n]); bias/residual nullable.
void linear_ref(int m, int k, int n, const float* x, const float* weight, const float* bias,
                const float* residual, Act act, float slope, float* y);

// y = LayerNorm(x (+ residual)) over rows of length n; residual nullable. In place (y == x) ok.
void layernorm_ref(int m, int n, const float* x, const float* residual, const float* gamma,
                   const float* beta, float eps, float* y);

// GroupNorm over `groups` contiguous channel groups; statistics over (group channels x positions).
void groupnorm_tokens_ref(int l, int c, int groups, const float* x, const float* gamma,
                          const float* beta, float eps, float* y);  // x [l][c]
void groupnorm_nchw_ref(int c, int hw, int groups, const float* x, const float* gamma,
                        const float* beta, float eps, float* y);    // x [c][hw]

void sigmoid_ref(size_t n, const float* x, float* y);
void leaky_relu_ref(size_t n, const float* x, float slope, float* y);

// x [rows][cols]; axis 0: y[cols] = max over rows; axis 1: y[rows] = max over cols.
void max_over_axis_ref(int rows, int cols, int axis, const float* x, float* y);

// Concatenate `count` blocks: y = [x_0 | x_1 | ...] where block i is outer x inner_i floats,
// i.e. concat along an axis with `outer` = product of dims before it. For [C,H,W] along C:
// outer = 1, inner_i = C_i*H*W. For tokens [L,C_i] along C: outer = L, inner_i = C_i.
void concat_ref(int count, const float* const* xs, const size_t* inner, size_t outer, float* y);

// SeqTR SinePositionalEncoding2D(num_feats, normalize=True), spec §4.7(b): P [h*w][2*num_feats].
void sine_posenc2d_ref(int h, int w, int num_feats, float temperature, float scale, float eps,
                       float* p);

// ---- attention (spec §5, nn.MultiheadAttention, batch_first, no masks) ----
struct MhaShape {
  int lq, lk, e, heads;  // e % heads == 0
};
struct MhaWeights {
  const float* in_w;   // [3e][e] rows q|k|v
  const float* in_b;   // [3e]
  const float* out_w;  // [e][e]
  const float* out_b;  // [e]
};
size_t mha_scratch_floats(const MhaShape& s);
// out [lq][e]. q = q_in (+ q_pos), k = kv_in (+ k_pos), v = kv_in; positions nullable.
void mha_ref(const MhaShape& s, const MhaWeights& w, const float* q_in, const float* q_pos,
             const float* kv_in, const float* k_pos, float* out, float* scratch);

// ---- transformer layers (spec §4.6, §4.7, post-norm, ReLU FFN) ----
struct FfnNormWeights {
  const float* l1_w; const float* l1_b;  // [ff][e], [ff]
  const float* l2_w; const float* l2_b;  // [e][ff], [e]
};
struct LnWeights { const float* w; const float* b; };

struct EncoderLayerWeights { MhaWeights sa; FfnNormWeights ffn; LnWeights n1, n2; };
struct DecoderLayerWeights { MhaWeights sa, ca; FfnNormWeights ffn; LnWeights n1, n2, n3; };

// Encoder: x <- n1(x + sa(q=k=x+pos, v=x)); x <- n2(x + ffn(x)). y may not alias x.
size_t encoder_layer_scratch_floats(int l, int e, int heads, int ff);
void encoder_layer_ref(int l, int e, int heads, int ff, float eps, const EncoderLayerWeights& w,
                       const float* x, const float* pos, float* y, float* scratch);

// Decoder: t <- n1(t + sa(q=k=t+qpos, v=t)); t <- n2(t + ca(q=t+qpos, k=mem+mpos, v=mem));
// t <- n3(t + ffn(t)). qpos/mpos nullable. y may not alias tgt.
size_t decoder_layer_scratch_floats(int lq, int lk, int e, int heads, int ff);
void decoder_layer_ref(int lq, int lk, int e, int heads, int ff, float eps,
                       const DecoderLayerWeights& w, const float* tgt, const float* mem,
                       const float* qpos, const float* mpos, float* y, float* scratch);

// ---- optimal transport (spec §11) ----
struct SinkhornResult {
  double cost;            // <C, P~>, no entropy term
  int iterations;         // iterations run (it + 1 at the break, else max_iter)
  double marginal_error;  // ||col - b||_2 at the last check
};
// Log-domain Sinkhorn exactly as spec §11 (POT sinkhorn_log schedule). a [n1], b [n2],
// cost [n1][n2]. scratch: sinkhorn_scratch_doubles(n1, n2) doubles.
size_t sinkhorn_scratch_doubles(int n1, int n2);
SinkhornResult sinkhorn_log_ref(int n1, int n2, const double* a, const double* b,
                                const double* cost, double reg, int max_iter, double tol,
                                double* scratch);
// Uniform weights and Euclidean cost between point sets src [n1][2], dst [n2][2].
SinkhornResult sinkhorn_points_ref(int n1, const double* src, int n2, const double* dst,
                                   double reg, int max_iter, double tol, double* scratch);
size_t sinkhorn_points_scratch_doubles(int n1, int n2);

// ---- post-processing (spec §10) ----
// Even-odd rasterisation at pixel centres in float64. xy [n][2] pixel coordinates of the closed
// polygon p0..p(n-1)->p0; mask [h][w] gets 0 or 255. scratch: n doubles.
void rasterize_polygon_evenodd(int n, const double* xy, int h, int w, uint8_t* mask,
                               double* scratch);

}  // namespace osmi::kernels
