// im2col_panels for AVX2 (im2col_panels_impl.h): a panel row is two ymm, each filled by a
// masked load (vmaskmovps; its lane mask expanded from the run's bit mask); a stride-2 half
// takes the even elements of two 8-float loads with one shuffle and one 64-bit lane permute.
#include <immintrin.h>

#include "im2col_panels_impl.h"

namespace osmi::kernels::detail {
namespace {

struct RowAvx2 {
  struct V {
    __m256 lo, hi;
  };
  // Lane i of the result is all-ones where bit i of m (8 bits) is set.
  static __m256i lanes(uint32_t m) {
    const __m256i bit = _mm256_setr_epi32(1, 2, 4, 8, 16, 32, 64, 128);
    return _mm256_cmpeq_epi32(_mm256_and_si256(_mm256_set1_epi32(static_cast<int>(m)), bit), bit);
  }
  static __m256 load8(uint32_t m, const float* src) { return _mm256_maskload_ps(src, lanes(m & 0xFF)); }
  // Lanes 0..7 = the even elements of src[0..15] (window bits 0..15 of m).
  static __m256 even8(uint32_t m, const float* src) {
    const __m256 a = load8(m, src), b = load8(m >> 8, src + 8);
    const __m256 ab = _mm256_shuffle_ps(a, b, _MM_SHUFFLE(2, 0, 2, 0));  // a0 a2 b0 b2 | a4 a6 b4 b6
    return _mm256_castpd_ps(_mm256_permute4x64_pd(_mm256_castps_pd(ab), _MM_SHUFFLE(3, 1, 2, 0)));
  }
  static V zero() { return {_mm256_setzero_ps(), _mm256_setzero_ps()}; }
  static V load(const float* src) { return {_mm256_loadu_ps(src), _mm256_loadu_ps(src + 8)}; }
  static V or_s1(V v, uint32_t m, const float* src) {
    return {_mm256_or_ps(v.lo, load8(m, src)), _mm256_or_ps(v.hi, load8(m >> 8, src + 8))};
  }
  static V or_s2(V v, uint32_t m, const float* src) {
    return {_mm256_or_ps(v.lo, even8(m, src)), _mm256_or_ps(v.hi, even8(m >> 16, src + 16))};
  }
  static __m256 even8u(const float* src) {
    const __m256 ab = _mm256_shuffle_ps(_mm256_loadu_ps(src), _mm256_loadu_ps(src + 8), _MM_SHUFFLE(2, 0, 2, 0));
    return _mm256_castpd_ps(_mm256_permute4x64_pd(_mm256_castps_pd(ab), _MM_SHUFFLE(3, 1, 2, 0)));
  }
  static V load_s2(const float* src) { return {even8u(src), even8u(src + 16)}; }
  static void store(float* dst, V v) {
    _mm256_storeu_ps(dst, v.lo);
    _mm256_storeu_ps(dst + 8, v.hi);
  }
};

}  // namespace

void im2col_panels__avx2(const Im2colSrc& s, int p0, int count, int kk0, int kc, float* dst) {
  im2col_panels_t<RowAvx2>(s, p0, count, kk0, kc, dst);
}

}  // namespace osmi::kernels::detail
