// NEON GEMM micro-kernels: MR rows x one panel of 16 columns (four q registers).
// aarch64: MR 1..6; the 6x16 tile holds 24 accumulators + 4 of B + 1 of A = 29 of 32 q registers;
// per k step 24 FMLA (by scalar) against 4 vector loads and one scalar-ish load per row.
// 32-bit ARM has 16 q registers: MR 1..2 (8 accumulators + 4 of B); a 6x16 tile there spilled
// ~190 q registers to the stack per k step (tests/kernels/check_hot_loops.py).
// Compiled only for ARM targets (kernels/CMakeLists.txt file-name convention); checked under
// qemu by tests/kernels/gemm_conv_cross_check.cpp (see its header).
#include <arm_neon.h>

#include "gemm_ukernel.h"
#include "gemm_ukernel_partial.h"

namespace osmi::kernels::detail {
namespace {

// acc + b * s, fused where the ISA has it (aarch64 always; armv7 only with VFPv4 / -mfpu=neon-vfpv4,
// otherwise the separately rounded multiply-accumulate, still in the same kk order).
inline float32x4_t fma_n(float32x4_t acc, float32x4_t b, float s) {
#if defined(__aarch64__)
  return vfmaq_n_f32(acc, b, s);
#elif defined(__ARM_FEATURE_FMA)
  return vfmaq_f32(acc, b, vdupq_n_f32(s));
#else
  // (the armhf build: its NEON files get -mfpu=neon, so no FMA.) Not vmlaq_n_f32: the by-scalar
  // form needs the scalar in d0-d15, which pushed accumulators of the 2x16 tile onto the stack on
  // every k step (12 stores; 4 with a broadcast q register). Same separately rounded result.
  return vmlaq_f32(acc, b, vdupq_n_f32(s));
#endif
}

template <int MR>
void neon_full(const UkArgs& g) {
  PrefetchCursor(g).rest();
  // Every loop over acc is unrolled: one run-time index would put the array in memory, and GCC
  // then stores the accumulators on every k step (the AVX2 kernel lost 1.45x that way).
  float32x4_t acc[MR][4];
#pragma GCC unroll 8
  for (int i = 0; i < MR; ++i)
#pragma GCC unroll 4
    for (int q = 0; q < 4; ++q)
      acc[i][q] = g.load_c ? vld1q_f32(g.c + i * g.ldc + 4 * q) : vdupq_n_f32(0.0f);
  const float* a = g.a;
  const float* b = g.b;
  const size_t as = g.a_stride;
  for (int kk = 0; kk < g.kc; ++kk) {
    const float32x4_t b0 = vld1q_f32(b), b1 = vld1q_f32(b + 4), b2 = vld1q_f32(b + 8),
                      b3 = vld1q_f32(b + 12);
#pragma GCC unroll 8
    for (int i = 0; i < MR; ++i) {
      const float ai = a[i];
      acc[i][0] = fma_n(acc[i][0], b0, ai);
      acc[i][1] = fma_n(acc[i][1], b1, ai);
      acc[i][2] = fma_n(acc[i][2], b2, ai);
      acc[i][3] = fma_n(acc[i][3], b3, ai);
    }
    a += as;
    b += 16;
  }
  if (g.epilogue) {
#pragma GCC unroll 8
    for (int i = 0; i < MR; ++i)
#pragma GCC unroll 4
      for (int q = 0; q < 4; ++q) {
        float32x4_t v = acc[i][q];
        if (g.bias) v = vaddq_f32(v, g.bias_per_row ? vdupq_n_f32(g.bias[i]) : vld1q_f32(g.bias + 4 * q));
        if (g.act == Act::ReLU) {
          // x > 0 ? x : 0 (NaN -> 0, like the reference): select on the comparison, not vmaxq.
          v = vbslq_f32(vcgtq_f32(v, vdupq_n_f32(0.0f)), v, vdupq_n_f32(0.0f));
        } else if (g.act == Act::LeakyReLU) {
          v = vbslq_f32(vcgtq_f32(v, vdupq_n_f32(0.0f)), v, vmulq_n_f32(v, g.slope));
        }
        if (g.res && g.act != Act::Sigmoid) v = vaddq_f32(v, vld1q_f32(g.res + i * g.ldr + 4 * q));
        acc[i][q] = v;
      }
  }
#pragma GCC unroll 8
  for (int i = 0; i < MR; ++i)
#pragma GCC unroll 4
    for (int q = 0; q < 4; ++q) vst1q_f32(g.c + i * g.ldc + 4 * q, acc[i][q]);
  if (g.epilogue && g.act == Act::Sigmoid) finish_sigmoid_tile(g, MR);
}

template <int MR, int NP>
struct NeonKernel {
  static_assert(NP == 1, "NEON kernels use one 16-column panel");
  static void run(const UkArgs& g) {
    if (g.ncols >= 16) neon_full<MR>(g);
    else run_partial_via_stack<MR, &neon_full<MR>>(g);
  }
};

// P panels of one row: 4P accumulator chains (the one-row micro-kernel has 4).
template <int P>
void gemv_panels(int kc, const float* a, const float* b, size_t b_panel, float* c) {
  float32x4_t acc[P][4];
#pragma GCC unroll 4
  for (int p = 0; p < P; ++p)
#pragma GCC unroll 4
    for (int q = 0; q < 4; ++q) acc[p][q] = vdupq_n_f32(0.0f);
  for (int kk = 0; kk < kc; ++kk) {
    const float ak = a[kk];
#pragma GCC unroll 4
    for (int p = 0; p < P; ++p) {
      const float* bp = b + p * b_panel + 16 * static_cast<size_t>(kk);
#pragma GCC unroll 4
      for (int q = 0; q < 4; ++q) acc[p][q] = fma_n(acc[p][q], vld1q_f32(bp + 4 * q), ak);
    }
  }
#pragma GCC unroll 4
  for (int p = 0; p < P; ++p)
#pragma GCC unroll 4
    for (int q = 0; q < 4; ++q) vst1q_f32(c + 16 * p + 4 * q, acc[p][q]);
}

// aarch64: up to 4 panels (16 accumulators of 32 q registers); 32-bit ARM: 2 (8 of 16).
#if defined(__aarch64__)
constexpr int kNeonGemvPanels = 4;
#else
constexpr int kNeonGemvPanels = 2;
#endif
static_assert(kNeonGemvPanels <= kGemvMaxPanels);

void gemv_neon(int kc, const float* a, const float* b, size_t b_panel, int panels, float* c) {
  switch (panels) {
    case 1: return gemv_panels<1>(kc, a, b, b_panel, c);
#if defined(__aarch64__)
    case 2: return gemv_panels<2>(kc, a, b, b_panel, c);
    case 3: return gemv_panels<3>(kc, a, b, b_panel, c);
    default: return gemv_panels<4>(kc, a, b, b_panel, c);
#else
    default: return gemv_panels<2>(kc, a, b, b_panel, c);
#endif
  }
}

}  // namespace

const UkTable& ukernels_neon() {
#if defined(__aarch64__)
  static constexpr UkTable t = with_gemv(make_table<NeonKernel, 6, 1>(Isa::Neon, 256), &gemv_neon, kNeonGemvPanels);
#else
  static constexpr UkTable t = with_gemv(make_table<NeonKernel, 2, 1>(Isa::Neon, 256), &gemv_neon, kNeonGemvPanels);
#endif
  return t;
}

}  // namespace osmi::kernels::detail
