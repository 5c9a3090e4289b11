// Int8 GEMM tile for any aarch64 CPU (ARMv8.0 NEON, e.g. Cortex-A53): SMULL multiplies 8 int8
// pairs into int16 (|product| <= 2^14, exact), SADALP adds adjacent int16 pairs into int32
// accumulators, and one ADDP per output quad folds the two partial sums of each column. Used
// when the dot-product extension is absent or disabled (gemm_s8.h); bit-equal to SDOT.
// 2 rows at a time: 2 rows x 4 quads x (lo, hi) = 16 accumulators + 4 B + 2 A registers.
#if defined(__aarch64__)
#include <arm_neon.h>

#include <cstring>

#include "gemm_s8_ukernel.h"

namespace osmi::kernels::detail {
namespace {

// The 4 bytes x[4g .. 4g+3] of a row (zero past k), repeated in all four 32-bit lanes.
int8x16_t load_group(const int8_t* p, int avail) {
  int32_t v = 0;
  if (avail >= 4) std::memcpy(&v, p, 4);
  else std::memcpy(&v, p, size_t(avail));
  return vreinterpretq_s8_s32(vdupq_n_s32(v));
}

}  // namespace

void s8_tile_neon(const int8_t* const rows[kS8Mr], int k, const int8_t* panel,
                  int32_t out[kS8Mr][16]) {
  const int groups = (k + 3) / 4;
  for (int r0 = 0; r0 < kS8Mr; r0 += 2) {
    int32x4_t lo[2][4], hi[2][4];
    for (int r = 0; r < 2; ++r)
      for (int q = 0; q < 4; ++q) lo[r][q] = hi[r][q] = vdupq_n_s32(0);
    for (int g = 0; g < groups; ++g) {
      const int8x16_t a0 = load_group(rows[r0] + 4 * g, k - 4 * g);
      const int8x16_t a1 = load_group(rows[r0 + 1] + 4 * g, k - 4 * g);
      const int8_t* b = panel + size_t(g) * 64;
      for (int q = 0; q < 4; ++q) {
        const int8x16_t bq = vld1q_s8(b + 16 * q);  // columns 4q..4q+3, 4 k each
        lo[0][q] = vpadalq_s16(lo[0][q], vmull_s8(vget_low_s8(bq), vget_low_s8(a0)));
        hi[0][q] = vpadalq_s16(hi[0][q], vmull_high_s8(bq, a0));
        lo[1][q] = vpadalq_s16(lo[1][q], vmull_s8(vget_low_s8(bq), vget_low_s8(a1)));
        hi[1][q] = vpadalq_s16(hi[1][q], vmull_high_s8(bq, a1));
      }
    }
    // lo = [c0 t01, c0 t23, c1 t01, c1 t23], hi the same for c2, c3: ADDP gives [c0 c1 c2 c3].
    for (int r = 0; r < 2; ++r)
      for (int q = 0; q < 4; ++q) vst1q_s32(out[r0 + r] + 4 * q, vpaddq_s32(lo[r][q], hi[r][q]));
  }
}

}  // namespace osmi::kernels::detail
#endif
