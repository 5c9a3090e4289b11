// GEMM with FP16-stored weights, FP32 activations and FP32 accumulation: the same panel-16
// layout and epilogue as gemm_packed (gemm.h), each weight held as an IEEE binary16 bit pattern.
// It halves the weight bytes streamed per GEMM (what bounds small-batch inference on
// Jetson-class boards); the only numerical change against gemm_packed is the one rounding of
// each weight to FP16 (relative 2^-11) at pack time.
//
// Which CPU feature it needs: none beyond ARMv8.0. The aarch64 path widens each 8-weight load
// with FCVTL/FCVTL2 (base AArch64 SIMD) and accumulates with FP32 FMLA, so it runs on a
// Cortex-A53 too. FP16 arithmetic (HWCAP_FPHP/ASIMDHP) is deliberately NOT used: FP16
// accumulation over k = 256..2048 would lose ~log2(k) of FP16's 11 bits. FMLAL (HWCAP_ASIMDFHM)
// is not used either: it multiplies FP16 by FP16, so the activations would be rounded too, for
// at most 1/6 fewer instructions (one FCVTL pair per k step is shared by the 6 rows of a tile).
// Elsewhere (x86, armv7) a portable scalar path converts in software.
#pragma once
#include <cstddef>
#include <cstdint>

#include "osmi/kernels/gemm.h"

namespace osmi::kernels {

class ThreadPool;

// IEEE binary16 <-> binary32, round to nearest even; NaN stays NaN, overflow becomes infinity.
uint16_t f32_to_f16_bits(float v);
float f16_bits_to_f32(uint16_t h);

inline size_t packed_weight_f16_count(int n, int k) { return packed_weight_floats(n, k); }
// w row-major [n][k] -> panel-16 FP16. Returns false if any weight is not finite or its
// magnitude rounds past FP16's 65504 (that layer must stay FP32); `packed` is then incomplete.
bool pack_weight_nk_f16(int n, int k, const float* w, uint16_t* packed);

// y = act(x · W^T + bias) (+ residual), as gemm_packed. No allocation; splits column panels
// over `pool` when non-null. y must not overlap x or the residual.
void gemm_packed_f16w(int m, int n, int k, const float* x, int ldx, const uint16_t* packed_w,
                      float* y, int ldy, const GemmEpilogue& ep, ThreadPool* pool);

enum class GemmF16wPath { Scalar, Neon };
GemmF16wPath gemm_f16w_path();  // aarch64 NEON whenever active_isa() is Neon
const char* gemm_f16w_path_name(GemmF16wPath p);

}  // namespace osmi::kernels
