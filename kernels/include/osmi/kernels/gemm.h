// Packed-weight GEMM, the workhorse of every Linear, Conv (as implicit GEMM) and attention
// projection: y[m][n] = epilogue(x[m][k] · W^T) with W [n][k] pre-packed at conversion time.
//
// Packing (format::kPackingGemmPanel16): W is cut into panels of kGemmNr = 16 consecutive output
// rows; panel p holds, for each kk in [0,k), the 16 weights W[16p + j][kk] (j = 0..15)
// contiguously, zero-padded past n. One layout serves every ISA (AVX-512: one zmm per k step,
// AVX2: two ymm, NEON: four q registers, scalar: a loop), so a converted model runs on any CPU.
#pragma once
#include <cstddef>
#include <cstdint>

#include "osmi/kernels/reference.h"

namespace osmi::kernels {

class ThreadPool;

inline constexpr int kGemmNr = 16;

size_t packed_weight_floats(int n, int k);                    // ceil(n/16) * 16 * k
void pack_weight_nk(int n, int k, const float* w, float* packed);  // w row-major [n][k]

struct GemmEpilogue {
  const float* bias = nullptr;      // [n], nullable
  const float* residual = nullptr;  // [m][ldr], added after the activation, nullable
  int ldr = 0;
  Act act = Act::None;
  float slope = 0.1f;
};

// y (row stride ldy) = act(x (row stride ldx) · W^T + bias) (+ residual). Uses the active ISA
// (dispatch.h) and splits work over `pool` when non-null. No allocation. y must not overlap x or
// the residual (y holds partial sums between K blocks).
void gemm_packed(int m, int n, int k, const float* x, int ldx, const float* packed_w, float* y,
                 int ldy, const GemmEpilogue& ep, ThreadPool* pool);

// Same, with caller scratch of gemm_packed_scratch_floats(m, k, threads) floats (threads = the
// pool's thread count, 1 without a pool). The activations are then packed once per row block
// instead of per 48-KiB stack block, so weights are re-read from L3 fewer times: use this from
// an executor (one scratch per Session). The result is bit-identical to the overload above.
size_t gemm_packed_scratch_floats(int m, int k, int threads);
void gemm_packed(int m, int n, int k, const float* x, int ldx, const float* packed_w, float* y,
                 int ldy, const GemmEpilogue& ep, ThreadPool* pool, float* scratch);

// How gemm_packed splits a problem for the active ISA (exposed for tests and benchmarks): tiles
// of mr_max rows x tile_cols columns, grouped into row_blocks x col_blocks chunks for the pool.
// The per-element result never depends on it (each element is one in-order FMA chain over k).
struct GemmPlan {
  int tile_cols = 16;
  int row_tiles = 1, col_tiles = 1;
  int row_blocks = 1, col_blocks = 1;
};
GemmPlan plan_gemm(int m, int n, int k, int threads, bool with_scratch);

}  // namespace osmi::kernels
