// Portable GEMM micro-kernels (any CPU): MR (1..4) rows x one 16-column panel of plain float
// loops, which compilers map onto whatever baseline SIMD exists (SSE2 on x86-64). Same
// per-element order as the SIMD kernels: one multiply-add per kk, kk increasing; without FMA
// hardware the product is rounded before the add, so results differ from the FMA ISAs by the
// usual float rounding, never by order.
#include "gemm_ukernel.h"
#include "gemm_ukernel_partial.h"

namespace osmi::kernels::detail {
namespace {

template <int MR>
void scalar_full(const UkArgs& g) {
  PrefetchCursor(g).rest();
  float acc[MR][16];
  for (int i = 0; i < MR; ++i)
    for (int j = 0; j < 16; ++j) acc[i][j] = g.load_c ? g.c[i * g.ldc + j] : 0.0f;
  const float* a = g.a;
  const float* b = g.b;
  for (int kk = 0; kk < g.kc; ++kk) {
    for (int i = 0; i < MR; ++i) {
      const float ai = a[i];
      for (int j = 0; j < 16; ++j) acc[i][j] += ai * b[j];
    }
    a += g.a_stride;
    b += 16;
  }
  for (int i = 0; i < MR; ++i)
    for (int j = 0; j < 16; ++j) {
      float v = acc[i][j];
      if (g.epilogue) {
        if (g.bias) v += g.bias_per_row ? g.bias[i] : g.bias[j];
        v = apply_act(v, g.act, g.slope);
        if (g.res) v += g.res[i * g.ldr + j];
      }
      g.c[i * g.ldc + j] = v;
    }
}

template <int MR, int NP>
struct ScalarKernel {
  static_assert(NP == 1, "scalar kernels use one 16-column panel");
  static void run(const UkArgs& g) {
    if (g.ncols >= 16) scalar_full<MR>(g);
    else run_partial_via_stack<MR, &scalar_full<MR>>(g);
  }
};

}  // namespace

const UkTable& ukernels_scalar() {
  static constexpr UkTable t = make_table<ScalarKernel, 4, 1>(Isa::Scalar, 256);
  return t;
}

const UkTable& ukernels_for(Isa isa) {
  switch (isa) {
#if OSMI_KERNELS_X86
    case Isa::Avx512: return ukernels_avx512();
    case Isa::Avx2: return ukernels_avx2();
#endif
#if OSMI_KERNELS_ARM
    case Isa::Neon: return ukernels_neon();
#endif
    default: return ukernels_scalar();
  }
}

}  // namespace osmi::kernels::detail
