// The CUDA backend's host-side plan, in plain C++ (no CUDA headers), so it is unit-tested on
// machines without a GPU: every op of the verified graph becomes one or more primitive device
// steps holding their complete kernel arguments as device addresses (arena base + the frozen
// offset, weights base + the data-section offset, scratch base + an offset planned here).
// Composite ops (MultiHeadAttention, the transformer layers) expand into GEMM / attention /
// LayerNorm steps over a backend-owned device scratch; Concat becomes 2D copies.
#pragma once
#include <cstddef>
#include <cstdint>
#include <utility>
#include <variant>
#include <vector>

#include "osmi/model.h"
#include "osmi/status.h"

namespace osmi::cuda {

enum class Act : uint8_t { None = 0, ReLU = 1, LeakyReLU = 2, Sigmoid = 3 };  // = fb::Activation

// Longest attention head the fused kernel supports (one warp per query row keeps dh/32
// accumulators per lane in registers).
inline constexpr int kMaxHeadDim = 256;

enum class BSource : uint8_t { kTokens, kIm2col };

// y[m*ys_m + n*ys_n] = act(sum_k A[m][k] B[k][n] + bias[m]) (+ residual at the same index).
// A: rows a_row0.. of a weight [*, k] stored in layout a_packing. B: tokens x [n][k] (+ x_add,
// same shape: the position terms of attention), or the im2col view of x [cin][h][w] for a
// k_size x k_size convolution with padding k_size/2 and `stride` (n = oy*out_w + ox).
struct GemmStep {
  int m = 0, n = 0, k = 0;
  const float* a = nullptr;
  uint32_t a_packing = 0;
  int a_row0 = 0;
  BSource b_src = BSource::kTokens;
  const float* x = nullptr;
  const float* x_add = nullptr;
  int cin = 0, h = 0, w = 0, k_size = 1, stride = 1, out_w = 0;
  const float* bias = nullptr;
  const float* residual = nullptr;
  Act act = Act::None;
  float slope = 0;
  float* y = nullptr;
  int64_t ys_m = 0, ys_n = 0;
};
struct Copy2DStep { float* dst; size_t dpitch; const float* src; size_t spitch, width, height; };  // bytes
struct AvgPoolStep { int c, h, w; const float* x; float* y; };
struct ToTokensStep { int c, hw; const float* x; float* y; };
struct LayerNormStep { int m, n; const float *x, *res, *gamma, *beta; float eps; float* y; };
// Element (position p, channel ch) at x[p*pos_stride + ch*ch_stride], as groupnorm_ref.cpp.
struct GroupNormStep {
  int positions, c, groups;
  int64_t pos_stride, ch_stride;
  const float *x, *gamma, *beta;
  float eps;
  float* y;
};
// Scaled dot-product attention on projected q [lq][e], k/v [lk][e]; out [lq][e], per head.
struct AttentionStep { int lq, lk, e, heads; const float *q, *k, *v; float* out; };
struct PosEncStep { int h, w, feats; float temperature, scale, eps; float* p; };
struct SigmoidStep { size_t n; const float* x; float* y; };
struct MaxStep { int rows, cols, axis; const float* x; float* y; };
struct FillStep { size_t n; float value; float* y; };
struct SinkhornStep { int n1, n2; const float *src, *dst; double reg; int max_iter; double tol; double* scratch; float* cost; };

using StepArgs = std::variant<GemmStep, Copy2DStep, AvgPoolStep, ToTokensStep, LayerNormStep,
                              GroupNormStep, AttentionStep, PosEncStep, SigmoidStep, MaxStep,
                              FillStep, SinkhornStep>;
struct Step {
  StepArgs args;
  int stage = 0;  // fb::Stage of the op
  int op = 0;     // index of the graph op it came from
};

struct IoCopy { size_t offset, bytes; };  // an arena tensor copied host <-> device each run

struct Plan {
  std::vector<Step> steps;
  size_t scratch_bytes = 0;  // device scratch the steps use beyond the arena
  // End of the last weight any step reads, from the start of the data section: the prefix
  // [0, weight_bytes) is all the backend uploads. The Winograd transforms of
  // osmi-convert --winograd-weights (a Conv2d's weight 2, for the CPU) are not read here, and
  // the converter lays them out after every other weight, so they stay off the device.
  size_t weight_bytes = 0;
  std::vector<IoCopy> inputs, outputs;
};

// Device base addresses (only offsets are added to them; nothing is dereferenced here).
struct Bases { uintptr_t arena = 0, weights = 0, scratch = 0; };

// Binds every op of the verified model. Fails (kUnimplemented) on a shape the device kernels do
// not support, naming the op. Call once with scratch = 0 to learn scratch_bytes, then again with
// the allocated scratch.
Status build_plan(const Model& model, const Bases& bases, Plan* plan);

// First step index of each run of consecutive steps with the same stage: where the CUDA graph
// records a timing event (one extra event closes the last run).
struct StageMark { size_t first_step; int stage; };
std::vector<StageMark> stage_marks(const Plan& plan);

// Page-aligned, merged [address, bytes) ranges covering the host tensors of `copies` inside a
// host arena at `host_base`: registered once as pinned memory so the graph's copies are DMA.
std::vector<std::pair<uintptr_t, size_t>> pinned_page_ranges(uintptr_t host_base,
                                                             const std::vector<IoCopy>& copies,
                                                             size_t page_bytes);

}  // namespace osmi::cuda
