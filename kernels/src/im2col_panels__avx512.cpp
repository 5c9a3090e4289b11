// im2col_panels for AVX-512 (im2col_panels_impl.h): a panel row is one zmm; a stride-2 run is
// two masked loads of the 32-float window and one two-source permute of its even elements.
#include <immintrin.h>

#include "im2col_panels_impl.h"

namespace osmi::kernels::detail {
namespace {

struct RowAvx512 {
  using V = __m512;
  static V zero() { return _mm512_setzero_ps(); }
  static V load(const float* src) { return _mm512_loadu_ps(src); }
  static V or_s1(V v, uint32_t m, const float* src) {
    return _mm512_or_ps(v, _mm512_maskz_loadu_ps(static_cast<__mmask16>(m), src));
  }
  static V or_s2(V v, uint32_t m, const float* src) {
    const __m512 lo = _mm512_maskz_loadu_ps(static_cast<__mmask16>(m), src);
    const __m512 hi = _mm512_maskz_loadu_ps(static_cast<__mmask16>(m >> 16), src + 16);
    const __m512i even = _mm512_setr_epi32(0, 2, 4, 6, 8, 10, 12, 14, 16, 18, 20, 22, 24, 26, 28, 30);
    return _mm512_or_ps(v, _mm512_permutex2var_ps(lo, even, hi));
  }
  static V load_s2(const float* src) {
    const __m512i even = _mm512_setr_epi32(0, 2, 4, 6, 8, 10, 12, 14, 16, 18, 20, 22, 24, 26, 28, 30);
    return _mm512_permutex2var_ps(_mm512_loadu_ps(src), even, _mm512_loadu_ps(src + 16));
  }
  static void store(float* dst, V v) { _mm512_storeu_ps(dst, v); }
};

}  // namespace

void im2col_panels__avx512(const Im2colSrc& s, int p0, int count, int kk0, int kc, float* dst) {
  im2col_panels_t<RowAvx512>(s, p0, count, kk0, kc, dst);
}

}  // namespace osmi::kernels::detail
