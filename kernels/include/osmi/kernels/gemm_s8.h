// Int8 GEMM for quantised layers: exact int32 y[m][n] = x[m][k] · W[n][k]^T, plus a dequantising
// form with per-row scales (one scale per row of x, i.e. per token, and one per row of W, i.e.
// per output channel). The FP32 model does not use it; it is a kernel-level API for layers a
// converter quantises (docs/cross-compiling.md, "Optional ARM features").
//
// Paths (chosen at run time, gemm_s8_path()): aarch64 with the dot-product extension (SDOT,
// HWCAP_ASIMDDP, arm_features_active() & kArmDotProd); plain aarch64 NEON (SMULL + SADALP, any
// ARMv8.0 CPU); portable scalar. All three compute the same integers, so results are bit-equal.
//
// Packing (shared by every path): W is cut into panels of 16 output rows; panel p holds, for
// each group g of 4 consecutive k, the 4 weights W[16p + j][4g .. 4g+3] of j = 0..15 (64 bytes,
// the four q registers one SDOT step reads), zero-padded past n and k.
#pragma once
#include <cstddef>
#include <cstdint>

namespace osmi::kernels {

class ThreadPool;

// |x·w| <= 128·128·k must fit int32, so k is limited.
inline constexpr int kGemmS8MaxK = 131071;

size_t packed_weight_s8_bytes(int n, int k);  // ceil(n/16)*16 * ceil(k/4)*4
// w row-major [n][k]. Returns false (writing nothing) on n < 1, k < 1 or k > kGemmS8MaxK.
bool pack_weight_s8(int n, int k, const int8_t* w, int8_t* packed);

// y (row stride ldy) = x (row stride ldx) · W^T, exact. Returns false (writing nothing) on bad
// sizes (m, n, k < 1, k > kGemmS8MaxK, ldx < k, ldy < n). No allocation; splits column panels
// over `pool` when non-null.
bool gemm_s8(int m, int n, int k, const int8_t* x, int ldx, const int8_t* packed_w, int32_t* y,
             int ldy, ThreadPool* pool);

// y[i][j] = float(acc[i][j]) * (x_scale[i] * w_scale[j]) + bias[j] (bias nullable), evaluated in
// exactly that order on every path, so it is bit-equal across ISAs too.
bool gemm_s8_dequant(int m, int n, int k, const int8_t* x, int ldx, const int8_t* packed_w,
                     const float* x_scale, const float* w_scale, const float* bias, float* y,
                     int ldy, ThreadPool* pool);

// Scalar reference on the unpacked W [n][k] (tests): plain triple loop, int32 accumulation.
void gemm_s8_ref(int m, int n, int k, const int8_t* x, int ldx, const int8_t* w, int32_t* y,
                 int ldy);

enum class GemmS8Path { Scalar, Neon, NeonDotProd };
// The path gemm_s8 takes now (active ISA + active ARM features).
GemmS8Path gemm_s8_path();
const char* gemm_s8_path_name(GemmS8Path p);

}  // namespace osmi::kernels
