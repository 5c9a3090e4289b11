// AVX2+FMA GEMM micro-kernels: MR (1..6) rows x one panel of 16 columns (two ymm). The 6x16 tile
// holds 12 ymm accumulators + 2 of B + 1 broadcast = 15 of 16 registers; per k step 12 FMAs
// against 2 loads + 6 broadcasts, FMA-bound on two FMA ports (the classic Haswell+ shape).
#include <immintrin.h>

#include "gemm_ukernel.h"

namespace osmi::kernels::detail {
namespace {

// Lane masks for columns [16p + 8h, 16p + 8h + 8) that are < ncols.
inline __m256i lane_mask(int ncols, int first) {
  const __m256i iota = _mm256_setr_epi32(0, 1, 2, 3, 4, 5, 6, 7);
  return _mm256_cmpgt_epi32(_mm256_set1_epi32(ncols - first), iota);
}

template <int MR, int NP>
struct Avx2Kernel {
  static_assert(NP == 1, "AVX2 kernels use one 16-column panel");
  static void run(const UkArgs& g) {
    const bool full = g.ncols >= 16;
    const __m256i m0 = lane_mask(g.ncols, 0), m1 = lane_mask(g.ncols, 8);
    __m256 acc[MR][2];
#pragma GCC unroll 8
    for (int i = 0; i < MR; ++i) {
      const float* c = g.c + i * g.ldc;
      if (!g.load_c) {
        acc[i][0] = acc[i][1] = _mm256_setzero_ps();
      } else if (full) {
        acc[i][0] = _mm256_loadu_ps(c);
        acc[i][1] = _mm256_loadu_ps(c + 8);
      } else {
        acc[i][0] = _mm256_maskload_ps(c, m0);
        acc[i][1] = _mm256_maskload_ps(c + 8, m1);
      }
    }
    const float* a = g.a;
    const float* b = g.b;
    const size_t as = g.a_stride;
    k_loop_prefetching(g, [&] {
      const __m256 b0 = _mm256_loadu_ps(b), b1 = _mm256_loadu_ps(b + 8);
#pragma GCC unroll 8
      for (int i = 0; i < MR; ++i) {
        const __m256 av = _mm256_broadcast_ss(a + i);
        acc[i][0] = _mm256_fmadd_ps(av, b0, acc[i][0]);
        acc[i][1] = _mm256_fmadd_ps(av, b1, acc[i][1]);
      }
      a += as;
      b += 16;
    });
    if (g.epilogue) {
      if (g.bias && g.bias_per_row) {
#pragma GCC unroll 8
        for (int i = 0; i < MR; ++i) {
          const __m256 bi = _mm256_broadcast_ss(g.bias + i);
          acc[i][0] = _mm256_add_ps(acc[i][0], bi);
          acc[i][1] = _mm256_add_ps(acc[i][1], bi);
        }
      } else if (g.bias) {
        const __m256 bb0 = _mm256_maskload_ps(g.bias, m0), bb1 = _mm256_maskload_ps(g.bias + 8, m1);
#pragma GCC unroll 8
        for (int i = 0; i < MR; ++i) {
          acc[i][0] = _mm256_add_ps(acc[i][0], bb0);
          acc[i][1] = _mm256_add_ps(acc[i][1], bb1);
        }
      }
      const __m256 zero = _mm256_setzero_ps();
      if (g.act == Act::ReLU) {
        // max(x, 0) returns the second operand for NaN, i.e. 0, as the reference's x > 0 ? x : 0.
#pragma GCC unroll 8
        for (int i = 0; i < MR; ++i)
          for (int h = 0; h < 2; ++h) acc[i][h] = _mm256_max_ps(acc[i][h], zero);
      } else if (g.act == Act::LeakyReLU) {
        const __m256 slope = _mm256_set1_ps(g.slope);
#pragma GCC unroll 8
        for (int i = 0; i < MR; ++i)
          for (int h = 0; h < 2; ++h) {
            const __m256 pos = _mm256_cmp_ps(acc[i][h], zero, _CMP_GT_OQ);
            acc[i][h] = _mm256_blendv_ps(_mm256_mul_ps(acc[i][h], slope), acc[i][h], pos);
          }
      }
      if (g.act == Act::Sigmoid) {
        // Every loop over acc must unroll: one run-time index puts the whole array in memory and
        // GCC then stores all 12 accumulators on every k step of the main loop (2x slower).
#pragma GCC unroll 8
        for (int i = 0; i < MR; ++i) {
          _mm256_maskstore_ps(g.c + i * g.ldc, m0, acc[i][0]);
          _mm256_maskstore_ps(g.c + i * g.ldc + 8, m1, acc[i][1]);
        }
        finish_sigmoid_tile(g, MR);
        return;
      }
      if (g.res) {
#pragma GCC unroll 8
        for (int i = 0; i < MR; ++i) {
          const float* r = g.res + i * g.ldr;
          acc[i][0] = _mm256_add_ps(acc[i][0], full ? _mm256_loadu_ps(r) : _mm256_maskload_ps(r, m0));
          acc[i][1] = _mm256_add_ps(acc[i][1],
                                    full ? _mm256_loadu_ps(r + 8) : _mm256_maskload_ps(r + 8, m1));
        }
      }
    }
#pragma GCC unroll 8
    for (int i = 0; i < MR; ++i) {
      float* c = g.c + i * g.ldc;
      if (full) {
        _mm256_storeu_ps(c, acc[i][0]);
        _mm256_storeu_ps(c + 8, acc[i][1]);
      } else {
        _mm256_maskstore_ps(c, m0, acc[i][0]);
        _mm256_maskstore_ps(c + 8, m1, acc[i][1]);
      }
    }
  }
};

// P panels of one row: 2P accumulator chains (8 at P = 4, the FMA latency x the 2 FMA ports).
// The loads are FMA memory operands, so 2P + 1 registers suffice.
template <int P>
void gemv_panels(int kc, const float* a, const float* b, size_t b_panel, float* c) {
  __m256 acc[P][2];
#pragma GCC unroll 4
  for (int p = 0; p < P; ++p) acc[p][0] = acc[p][1] = _mm256_setzero_ps();
  for (int kk = 0; kk < kc; ++kk) {
    const __m256 av = _mm256_broadcast_ss(a + kk);
#pragma GCC unroll 4
    for (int p = 0; p < P; ++p) {
      const float* bp = b + p * b_panel + 16 * static_cast<size_t>(kk);
      acc[p][0] = _mm256_fmadd_ps(av, _mm256_loadu_ps(bp), acc[p][0]);
      acc[p][1] = _mm256_fmadd_ps(av, _mm256_loadu_ps(bp + 8), acc[p][1]);
    }
  }
#pragma GCC unroll 4
  for (int p = 0; p < P; ++p) {
    _mm256_storeu_ps(c + 16 * p, acc[p][0]);
    _mm256_storeu_ps(c + 16 * p + 8, acc[p][1]);
  }
}

}  // namespace

void gemv_avx2(int kc, const float* a, const float* b, size_t b_panel, int panels, float* c) {
  static_assert(kGemvMaxPanels == 4);
  switch (panels) {
    case 1: return gemv_panels<1>(kc, a, b, b_panel, c);
    case 2: return gemv_panels<2>(kc, a, b, b_panel, c);
    case 3: return gemv_panels<3>(kc, a, b, b_panel, c);
    default: return gemv_panels<4>(kc, a, b, b_panel, c);
  }
}

const UkTable& ukernels_avx2() {
  static constexpr UkTable t = with_gemv(make_table<Avx2Kernel, 6, 1>(Isa::Avx2, 256), &gemv_avx2, 4);
  return t;
}

}  // namespace osmi::kernels::detail
