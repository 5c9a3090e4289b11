// Int8 GEMM tile with the Armv8.2 dot-product extension (SDOT; HWCAP_ASIMDDP: Cortex-A55/A76/
// A78, Neoverse N1, Jetson Orin's Cortex-A78AE; not Cortex-A53/A57/A72, not Jetson Nano/TX2).
// This file alone is compiled with -march=armv8.2-a+dotprod (kernels/CMakeLists.txt) and is
// reached only through gemm_s8.cpp when arm_features_active() has kArmDotProd, so the rest of
// the binary still runs on ARMv8.0. It defines no inline function shared with other files.
// One SDOT per (row, quad, 4 k): 4 rows x 4 quads = 16 int32x4 accumulators.
#if defined(__aarch64__)
#include <arm_neon.h>

#include <cstring>

#include "gemm_s8_ukernel.h"

#if !defined(__ARM_FEATURE_DOTPROD)
#error "gemm_s8_ukernel__neon_dotprod.cpp must be compiled with +dotprod"
#endif

namespace osmi::kernels::detail {
namespace {

int8x16_t load_group_dp(const int8_t* p, int avail) {
  int32_t v = 0;
  if (avail >= 4) std::memcpy(&v, p, 4);
  else std::memcpy(&v, p, size_t(avail));
  return vreinterpretq_s8_s32(vdupq_n_s32(v));
}

}  // namespace

void s8_tile_neon_dotprod(const int8_t* const rows[kS8Mr], int k, const int8_t* panel,
                          int32_t out[kS8Mr][16]) {
  int32x4_t acc[kS8Mr][4];
  for (int r = 0; r < kS8Mr; ++r)
    for (int q = 0; q < 4; ++q) acc[r][q] = vdupq_n_s32(0);
  const int groups = (k + 3) / 4;
  for (int g = 0; g < groups; ++g) {
    int8x16_t a[kS8Mr];
    for (int r = 0; r < kS8Mr; ++r) a[r] = load_group_dp(rows[r] + 4 * g, k - 4 * g);
    const int8_t* b = panel + size_t(g) * 64;
    for (int q = 0; q < 4; ++q) {
      const int8x16_t bq = vld1q_s8(b + 16 * q);  // lane l = column 4q+l, its 4 k
      for (int r = 0; r < kS8Mr; ++r) acc[r][q] = vdotq_s32(acc[r][q], bq, a[r]);
    }
  }
  for (int r = 0; r < kS8Mr; ++r)
    for (int q = 0; q < 4; ++q) vst1q_s32(out[r] + 4 * q, acc[r][q]);
}

}  // namespace osmi::kernels::detail
#endif
