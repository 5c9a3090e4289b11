// AVX-512 GEMM micro-kernels: MR (1..12) rows x NP (1..2) panels of 16 columns. The 12x32 main
// tile keeps 24 zmm accumulators, 2 zmm of B and one broadcast live (27 of 32 registers); per k
// step it issues 24 FMAs against 2 vector loads + 12 broadcasts, so on a 2-FMA-port core the
// FMA units, not the load ports (2-3 per cycle), set the pace.
#include <immintrin.h>

#include "gemm_ukernel.h"

namespace osmi::kernels::detail {
namespace {

template <int MR, int NP>
struct Avx512Kernel {
  static void run(const UkArgs& g) {
    __mmask16 mask[NP];
#pragma GCC unroll 2
    for (int p = 0; p < NP; ++p) {
      const int rem = g.ncols - 16 * p;
      mask[p] = rem >= 16 ? __mmask16(0xFFFF) : rem <= 0 ? __mmask16(0) : __mmask16((1u << rem) - 1);
    }
    // Locals, not g's fields: a store through c could alias g, so GCC reloaded g.c and g.ldc
    // after every one of the epilogue's 24 stores.
    float* const c = g.c;
    const size_t ldc = g.ldc;
    __m512 acc[MR][NP];
#pragma GCC unroll 16
    for (int i = 0; i < MR; ++i)
#pragma GCC unroll 2
      for (int p = 0; p < NP; ++p)
        acc[i][p] = g.load_c ? _mm512_maskz_loadu_ps(mask[p], c + i * ldc + 16 * p)
                             : _mm512_setzero_ps();

    const float* a = g.a;
    const float* b0 = g.b;
    const float* b1 = g.b + (NP > 1 ? g.b_panel : 0);
    const size_t as = g.a_stride;
    k_loop_prefetching(g, [&] {
      __m512 bv[NP];
      bv[0] = _mm512_loadu_ps(b0);
      if constexpr (NP > 1) bv[1] = _mm512_loadu_ps(b1);
#pragma GCC unroll 16
      for (int i = 0; i < MR; ++i) {
        const __m512 av = _mm512_set1_ps(a[i]);
#pragma GCC unroll 2
        for (int p = 0; p < NP; ++p) acc[i][p] = _mm512_fmadd_ps(av, bv[p], acc[i][p]);
      }
      a += as;
      b0 += 16;
      b1 += 16;
    });

    if (g.epilogue) {
      if (g.bias && g.bias_per_row) {
#pragma GCC unroll 16
        for (int i = 0; i < MR; ++i) {
          const __m512 bi = _mm512_set1_ps(g.bias[i]);
#pragma GCC unroll 2
          for (int p = 0; p < NP; ++p) acc[i][p] = _mm512_add_ps(acc[i][p], bi);
        }
      } else if (g.bias) {
#pragma GCC unroll 2
        for (int p = 0; p < NP; ++p) {
          const __m512 bp = _mm512_maskz_loadu_ps(mask[p], g.bias + 16 * p);
#pragma GCC unroll 16
          for (int i = 0; i < MR; ++i) acc[i][p] = _mm512_add_ps(acc[i][p], bp);
        }
      }
      const __m512 zero = _mm512_setzero_ps();
      if (g.act == Act::ReLU) {
        // x > 0 ? x : 0 exactly as the reference (NaN -> 0): zero-masking on the comparison.
#pragma GCC unroll 16
        for (int i = 0; i < MR; ++i)
#pragma GCC unroll 2
          for (int p = 0; p < NP; ++p)
            acc[i][p] = _mm512_maskz_mov_ps(_mm512_cmp_ps_mask(acc[i][p], zero, _CMP_GT_OQ), acc[i][p]);
      } else if (g.act == Act::LeakyReLU) {
        const __m512 slope = _mm512_set1_ps(g.slope);
#pragma GCC unroll 16
        for (int i = 0; i < MR; ++i)
#pragma GCC unroll 2
          for (int p = 0; p < NP; ++p) {
            const __mmask16 pos = _mm512_cmp_ps_mask(acc[i][p], zero, _CMP_GT_OQ);
            acc[i][p] = _mm512_mask_blend_ps(pos, _mm512_mul_ps(acc[i][p], slope), acc[i][p]);
          }
      }
      if (g.act == Act::Sigmoid) {
#pragma GCC unroll 16
        for (int i = 0; i < MR; ++i)
#pragma GCC unroll 2
          for (int p = 0; p < NP; ++p)
            _mm512_mask_storeu_ps(c + i * ldc + 16 * p, mask[p], acc[i][p]);
        finish_sigmoid_tile(g, MR);
        return;
      }
      if (g.res) {
#pragma GCC unroll 16
        for (int i = 0; i < MR; ++i)
#pragma GCC unroll 2
          for (int p = 0; p < NP; ++p)
            acc[i][p] = _mm512_add_ps(acc[i][p],
                                      _mm512_maskz_loadu_ps(mask[p], g.res + i * g.ldr + 16 * p));
      }
    }
#pragma GCC unroll 16
    for (int i = 0; i < MR; ++i)
#pragma GCC unroll 2
      for (int p = 0; p < NP; ++p) _mm512_mask_storeu_ps(c + i * ldc + 16 * p, mask[p], acc[i][p]);
  }
};

}  // namespace

const UkTable& ukernels_avx512() {
  static constexpr UkTable t = with_gemv(make_table<Avx512Kernel, 12, 2>(Isa::Avx512, 256), &gemv_avx2, 4);
  return t;
}

}  // namespace osmi::kernels::detail
