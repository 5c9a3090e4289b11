// FP16-weight GEMM tile for any aarch64 CPU: per k step two 8-half loads, widened to four FP32
// quads by FCVTL/FCVTL2 (base ARMv8.0 SIMD, no FP16 arithmetic extension), then 6 rows x 4
// quads FMLA by element, as the FP32 micro-kernel (gemm_ukernel__neon.cpp). 24 accumulators +
// 4 B + 2 half-loads = 30 of 32 q registers.
#if defined(__aarch64__)
#include <arm_neon.h>

#include "gemm_f16w_ukernel.h"

namespace osmi::kernels::detail {

void f16w_tile_neon(const float* const rows[kF16wMr], int k, const uint16_t* panel,
                    float out[kF16wMr][16]) {
  // All loops over acc unroll, so it stays in registers (a run-time index spills it every k step).
  float32x4_t acc[kF16wMr][4];
#pragma GCC unroll 6
  for (int r = 0; r < kF16wMr; ++r)
#pragma GCC unroll 4
    for (int q = 0; q < 4; ++q) acc[r][q] = vdupq_n_f32(0.0f);
  const uint16_t* b = panel;
  for (int kk = 0; kk < k; ++kk, b += 16) {
    const float16x8_t h0 = vreinterpretq_f16_u16(vld1q_u16(b));
    const float16x8_t h1 = vreinterpretq_f16_u16(vld1q_u16(b + 8));
    const float32x4_t b0 = vcvt_f32_f16(vget_low_f16(h0)), b1 = vcvt_high_f32_f16(h0);
    const float32x4_t b2 = vcvt_f32_f16(vget_low_f16(h1)), b3 = vcvt_high_f32_f16(h1);
#pragma GCC unroll 6
    for (int r = 0; r < kF16wMr; ++r) {
      const float a = rows[r][kk];
      acc[r][0] = vfmaq_n_f32(acc[r][0], b0, a);
      acc[r][1] = vfmaq_n_f32(acc[r][1], b1, a);
      acc[r][2] = vfmaq_n_f32(acc[r][2], b2, a);
      acc[r][3] = vfmaq_n_f32(acc[r][3], b3, a);
    }
  }
#pragma GCC unroll 6
  for (int r = 0; r < kF16wMr; ++r)
#pragma GCC unroll 4
    for (int q = 0; q < 4; ++q) vst1q_f32(out[r] + 4 * q, acc[r][q]);
}

}  // namespace osmi::kernels::detail
#endif
