// Vector traits + the one exp/log algorithm every ISA shares (private to kernels/src).
//
// Each kernel family is written once as a template over a traits struct T (T::V a vector of
// T::N lanes of T::S) and instantiated in the per-ISA translation units (*__avx512.cpp,
// *__avx2.cpp, *__neon.cpp) and in a baseline one with the N = 1 scalar traits. The scalar traits
// run the same polynomial, so "scalar" results differ from the vector ones only by summation
// order. Everything here lives in an anonymous namespace on purpose: a TU compiled with
// -mavx512f must not hand the linker an inline function that a baseline TU would then call.
//
// Conventions the algorithms rely on:
//  * T::max(a, b) / T::min(a, b) return b when either is NaN (x86 semantics; the scalar and NEON
//    versions are written to match), so clamp(c, x) = max(c, x) propagates a NaN x.
//  * T::ldexp(p, n) needs n integral-valued with 2^n a normal number.
#pragma once
#include <cmath>
#include <cstdint>
#include <cstring>
#include <limits>

#if defined(__AVX512F__) || defined(__AVX2__)
// GCC 12 reports a false -W(maybe-)uninitialized inside avx512fintrin.h once its intrinsics are
// inlined (they pass _mm512_undefined_ps() as the ignored merge source). The pragma covers the
// intrinsic headers' own lines only; vexp_simd.h is the first to include them in our TUs.
#pragma GCC diagnostic push
#pragma GCC diagnostic ignored "-Wmaybe-uninitialized"
#pragma GCC diagnostic ignored "-Wuninitialized"
#include <immintrin.h>
#pragma GCC diagnostic pop
#endif
#if defined(__ARM_NEON) && defined(__aarch64__)
#include <arm_neon.h>
#endif

namespace osmi::kernels {
namespace {

// ---------------------------------------------------------------- scalar (N = 1)
template <typename S_, typename U_, int kMantBits, int kBias>
struct ScalarTraits {
  using S = S_;
  using V = S_;
  using M = bool;
  static constexpr int N = 1;
  static V load(const S* p) { return *p; }
  static void store(S* p, V v) { *p = v; }
  static V set1(S x) { return x; }
  static V zero() { return S(0); }
  static V add(V a, V b) { return a + b; }
  static V sub(V a, V b) { return a - b; }
  static V mul(V a, V b) { return a * b; }
  static V div(V a, V b) { return a / b; }
  // Plain multiply-add: baseline x86 has no FMA and std::fma would be a slow libm call.
  static V fma(V a, V b, V c) { return a * b + c; }
  static V max(V a, V b) { return a > b ? a : b; }  // NaN -> b
  static V min(V a, V b) { return a < b ? a : b; }
  static M lt(V a, V b) { return a < b; }
  static M gt(V a, V b) { return a > b; }
  static M eq(V a, V b) { return a == b; }
  static M isnan(V a) { return a != a; }
  static V select(M m, V t, V f) { return m ? t : f; }
  static S hsum(V a) { return a; }
  static S hmax(V a) { return a; }
  // Round half to even by the 1.5 * 2^mant trick (|x| < 2^(mant-1)); no libm call, same result
  // as the vector round instructions.
  static V round(V x) {
    const S magic = S(1.5) * std::ldexp(S(1), kMantBits);
    return (x + magic) - magic;
  }
  static V ldexp(V p, V n) {
    if (n != n) return n;  // NaN: the int conversion below would be undefined
    const U_ bits = static_cast<U_>(static_cast<int64_t>(n) + kBias) << kMantBits;
    S s;
    std::memcpy(&s, &bits, sizeof s);
    return p * s;
  }
  // Positive normal x = m * 2^e with m in [1, 2).
  static V frexp1(V x, V* e) {
    U_ bits;
    std::memcpy(&bits, &x, sizeof bits);
    *e = static_cast<S>(static_cast<int64_t>(bits >> kMantBits) - kBias);
    bits = (bits & ((U_(1) << kMantBits) - 1)) | (static_cast<U_>(kBias) << kMantBits);
    S m;
    std::memcpy(&m, &bits, sizeof m);
    return m;
  }
};
using F32x1 = ScalarTraits<float, uint32_t, 23, 127>;
using F64x1 = ScalarTraits<double, uint64_t, 52, 1023>;

// ---------------------------------------------------------------- AVX-512
#if defined(__AVX512F__) && defined(__AVX512DQ__)
// The masked forms with an explicit source avoid GCC 12's false -Wmaybe-uninitialized on the
// unmasked intrinsics (they pass an undefined vector).
struct F32x16 {
  using S = float;
  using V = __m512;
  using M = __mmask16;
  static constexpr int N = 16;
  static V load(const S* p) { return _mm512_loadu_ps(p); }
  static void store(S* p, V v) { _mm512_storeu_ps(p, v); }
  static V set1(S x) { return _mm512_set1_ps(x); }
  static V zero() { return _mm512_setzero_ps(); }
  static V add(V a, V b) { return _mm512_add_ps(a, b); }
  static V sub(V a, V b) { return _mm512_sub_ps(a, b); }
  static V mul(V a, V b) { return _mm512_mul_ps(a, b); }
  static V div(V a, V b) { return _mm512_div_ps(a, b); }
  static V fma(V a, V b, V c) { return _mm512_fmadd_ps(a, b, c); }
  static V max(V a, V b) { return _mm512_mask_max_ps(a, __mmask16(0xffff), a, b); }
  static V min(V a, V b) { return _mm512_mask_min_ps(a, __mmask16(0xffff), a, b); }
  static M lt(V a, V b) { return _mm512_cmp_ps_mask(a, b, _CMP_LT_OQ); }
  static M gt(V a, V b) { return _mm512_cmp_ps_mask(a, b, _CMP_GT_OQ); }
  static M eq(V a, V b) { return _mm512_cmp_ps_mask(a, b, _CMP_EQ_OQ); }
  static M isnan(V a) { return _mm512_cmp_ps_mask(a, a, _CMP_UNORD_Q); }
  static V select(M m, V t, V f) { return _mm512_mask_blend_ps(m, f, t); }
  static S hsum(V a) {
    const __m256 h = _mm256_add_ps(_mm512_castps512_ps256(a),
                                   _mm256_castpd_ps(_mm512_extractf64x4_pd(_mm512_castps_pd(a), 1)));
    __m128 s = _mm_add_ps(_mm256_castps256_ps128(h), _mm256_extractf128_ps(h, 1));
    s = _mm_add_ps(s, _mm_movehl_ps(s, s));
    return _mm_cvtss_f32(_mm_add_ss(s, _mm_movehdup_ps(s)));
  }
  static S hmax(V a) {
    const __m256 h = _mm256_max_ps(_mm512_castps512_ps256(a),
                                   _mm256_castpd_ps(_mm512_extractf64x4_pd(_mm512_castps_pd(a), 1)));
    __m128 s = _mm_max_ps(_mm256_castps256_ps128(h), _mm256_extractf128_ps(h, 1));
    s = _mm_max_ps(s, _mm_movehl_ps(s, s));
    return _mm_cvtss_f32(_mm_max_ss(s, _mm_movehdup_ps(s)));
  }
  static V round(V x) { return _mm512_mask_roundscale_ps(x, __mmask16(0xffff), x, _MM_FROUND_TO_NEAREST_INT | _MM_FROUND_NO_EXC); }
  static V ldexp(V p, V n) { return _mm512_mask_scalef_ps(p, __mmask16(0xffff), p, n); }
  static V frexp1(V x, V* e) {
    *e = _mm512_mask_getexp_ps(x, __mmask16(0xffff), x);
    return _mm512_mask_getmant_ps(x, __mmask16(0xffff), x, _MM_MANT_NORM_1_2, _MM_MANT_SIGN_src);
  }
};
struct F64x8 {
  using S = double;
  using V = __m512d;
  using M = __mmask8;
  static constexpr int N = 8;
  static V load(const S* p) { return _mm512_loadu_pd(p); }
  static void store(S* p, V v) { _mm512_storeu_pd(p, v); }
  static V set1(S x) { return _mm512_set1_pd(x); }
  static V zero() { return _mm512_setzero_pd(); }
  static V add(V a, V b) { return _mm512_add_pd(a, b); }
  static V sub(V a, V b) { return _mm512_sub_pd(a, b); }
  static V mul(V a, V b) { return _mm512_mul_pd(a, b); }
  static V div(V a, V b) { return _mm512_div_pd(a, b); }
  static V fma(V a, V b, V c) { return _mm512_fmadd_pd(a, b, c); }
  static V max(V a, V b) { return _mm512_mask_max_pd(a, __mmask8(0xff), a, b); }
  static V min(V a, V b) { return _mm512_mask_min_pd(a, __mmask8(0xff), a, b); }
  static M lt(V a, V b) { return _mm512_cmp_pd_mask(a, b, _CMP_LT_OQ); }
  static M gt(V a, V b) { return _mm512_cmp_pd_mask(a, b, _CMP_GT_OQ); }
  static M eq(V a, V b) { return _mm512_cmp_pd_mask(a, b, _CMP_EQ_OQ); }
  static M isnan(V a) { return _mm512_cmp_pd_mask(a, a, _CMP_UNORD_Q); }
  static V select(M m, V t, V f) { return _mm512_mask_blend_pd(m, f, t); }
  static S hsum(V a) {
    const __m256d h = _mm256_add_pd(_mm512_castpd512_pd256(a), _mm512_extractf64x4_pd(a, 1));
    const __m128d s = _mm_add_pd(_mm256_castpd256_pd128(h), _mm256_extractf128_pd(h, 1));
    return _mm_cvtsd_f64(_mm_add_sd(s, _mm_unpackhi_pd(s, s)));
  }
  static S hmax(V a) {
    const __m256d h = _mm256_max_pd(_mm512_castpd512_pd256(a), _mm512_extractf64x4_pd(a, 1));
    const __m128d s = _mm_max_pd(_mm256_castpd256_pd128(h), _mm256_extractf128_pd(h, 1));
    return _mm_cvtsd_f64(_mm_max_sd(s, _mm_unpackhi_pd(s, s)));
  }
  static V round(V x) { return _mm512_mask_roundscale_pd(x, __mmask8(0xff), x, _MM_FROUND_TO_NEAREST_INT | _MM_FROUND_NO_EXC); }
  static V ldexp(V p, V n) { return _mm512_mask_scalef_pd(p, __mmask8(0xff), p, n); }
  static V frexp1(V x, V* e) {
    *e = _mm512_mask_getexp_pd(x, __mmask8(0xff), x);
    return _mm512_mask_getmant_pd(x, __mmask8(0xff), x, _MM_MANT_NORM_1_2, _MM_MANT_SIGN_src);
  }
};
#endif

// ---------------------------------------------------------------- AVX2 + FMA
#if defined(__AVX2__) && defined(__FMA__) && !defined(__AVX512F__)
struct F32x8 {
  using S = float;
  using V = __m256;
  using M = __m256;
  static constexpr int N = 8;
  static V load(const S* p) { return _mm256_loadu_ps(p); }
  static void store(S* p, V v) { _mm256_storeu_ps(p, v); }
  static V set1(S x) { return _mm256_set1_ps(x); }
  static V zero() { return _mm256_setzero_ps(); }
  static V add(V a, V b) { return _mm256_add_ps(a, b); }
  static V sub(V a, V b) { return _mm256_sub_ps(a, b); }
  static V mul(V a, V b) { return _mm256_mul_ps(a, b); }
  static V div(V a, V b) { return _mm256_div_ps(a, b); }
  static V fma(V a, V b, V c) { return _mm256_fmadd_ps(a, b, c); }
  static V max(V a, V b) { return _mm256_max_ps(a, b); }
  static V min(V a, V b) { return _mm256_min_ps(a, b); }
  static M lt(V a, V b) { return _mm256_cmp_ps(a, b, _CMP_LT_OQ); }
  static M gt(V a, V b) { return _mm256_cmp_ps(a, b, _CMP_GT_OQ); }
  static M eq(V a, V b) { return _mm256_cmp_ps(a, b, _CMP_EQ_OQ); }
  static M isnan(V a) { return _mm256_cmp_ps(a, a, _CMP_UNORD_Q); }
  static V select(M m, V t, V f) { return _mm256_blendv_ps(f, t, m); }
  static S hsum(V a) {
    __m128 s = _mm_add_ps(_mm256_castps256_ps128(a), _mm256_extractf128_ps(a, 1));
    s = _mm_add_ps(s, _mm_movehl_ps(s, s));
    s = _mm_add_ss(s, _mm_movehdup_ps(s));
    return _mm_cvtss_f32(s);
  }
  static S hmax(V a) {
    __m128 s = _mm_max_ps(_mm256_castps256_ps128(a), _mm256_extractf128_ps(a, 1));
    s = _mm_max_ps(s, _mm_movehl_ps(s, s));
    s = _mm_max_ss(s, _mm_movehdup_ps(s));
    return _mm_cvtss_f32(s);
  }
  static V round(V x) { return _mm256_round_ps(x, _MM_FROUND_TO_NEAREST_INT | _MM_FROUND_NO_EXC); }
  static V ldexp(V p, V n) {
    const __m256i e = _mm256_slli_epi32(_mm256_add_epi32(_mm256_cvtps_epi32(n), _mm256_set1_epi32(127)), 23);
    return _mm256_mul_ps(p, _mm256_castsi256_ps(e));
  }
  static V frexp1(V x, V* e) {
    const __m256i bits = _mm256_castps_si256(x);
    *e = _mm256_sub_ps(_mm256_cvtepi32_ps(_mm256_srli_epi32(bits, 23)), _mm256_set1_ps(127.0f));
    const __m256i m = _mm256_or_si256(_mm256_and_si256(bits, _mm256_set1_epi32(0x007fffff)),
                                      _mm256_set1_epi32(0x3f800000));
    return _mm256_castsi256_ps(m);
  }
};
struct F64x4 {
  using S = double;
  using V = __m256d;
  using M = __m256d;
  static constexpr int N = 4;
  static V load(const S* p) { return _mm256_loadu_pd(p); }
  static void store(S* p, V v) { _mm256_storeu_pd(p, v); }
  static V set1(S x) { return _mm256_set1_pd(x); }
  static V zero() { return _mm256_setzero_pd(); }
  static V add(V a, V b) { return _mm256_add_pd(a, b); }
  static V sub(V a, V b) { return _mm256_sub_pd(a, b); }
  static V mul(V a, V b) { return _mm256_mul_pd(a, b); }
  static V div(V a, V b) { return _mm256_div_pd(a, b); }
  static V fma(V a, V b, V c) { return _mm256_fmadd_pd(a, b, c); }
  static V max(V a, V b) { return _mm256_max_pd(a, b); }
  static V min(V a, V b) { return _mm256_min_pd(a, b); }
  static M lt(V a, V b) { return _mm256_cmp_pd(a, b, _CMP_LT_OQ); }
  static M gt(V a, V b) { return _mm256_cmp_pd(a, b, _CMP_GT_OQ); }
  static M eq(V a, V b) { return _mm256_cmp_pd(a, b, _CMP_EQ_OQ); }
  static M isnan(V a) { return _mm256_cmp_pd(a, a, _CMP_UNORD_Q); }
  static V select(M m, V t, V f) { return _mm256_blendv_pd(f, t, m); }
  static S hsum(V a) {
    __m128d s = _mm_add_pd(_mm256_castpd256_pd128(a), _mm256_extractf128_pd(a, 1));
    return _mm_cvtsd_f64(_mm_add_sd(s, _mm_unpackhi_pd(s, s)));
  }
  static S hmax(V a) {
    __m128d s = _mm_max_pd(_mm256_castpd256_pd128(a), _mm256_extractf128_pd(a, 1));
    return _mm_cvtsd_f64(_mm_max_sd(s, _mm_unpackhi_pd(s, s)));
  }
  static V round(V x) { return _mm256_round_pd(x, _MM_FROUND_TO_NEAREST_INT | _MM_FROUND_NO_EXC); }
  // AVX2 has no double<->int64 conversion: adding 1.5 * 2^52 puts the integer n in the low
  // mantissa bits, from which the biased exponent is built with 64-bit integer ops.
  static V ldexp(V p, V n) {
    const __m256d magic = _mm256_set1_pd(6755399441055744.0);
    const __m256i i = _mm256_sub_epi64(_mm256_castpd_si256(_mm256_add_pd(n, magic)),
                                       _mm256_castpd_si256(magic));
    const __m256i e = _mm256_slli_epi64(_mm256_add_epi64(i, _mm256_set1_epi64x(1023)), 52);
    return _mm256_mul_pd(p, _mm256_castsi256_pd(e));
  }
  static V frexp1(V x, V* e) {
    const __m256i bits = _mm256_castpd_si256(x);
    // exponent field as a double: OR it into the mantissa of 2^52, subtract 2^52 + bias.
    const __m256i ef = _mm256_or_si256(_mm256_srli_epi64(bits, 52),
                                       _mm256_castpd_si256(_mm256_set1_pd(4503599627370496.0)));
    *e = _mm256_sub_pd(_mm256_castsi256_pd(ef), _mm256_set1_pd(4503599627370496.0 + 1023.0));
    const __m256i m = _mm256_or_si256(_mm256_and_si256(bits, _mm256_set1_epi64x(0x000fffffffffffffLL)),
                                      _mm256_set1_epi64x(0x3ff0000000000000LL));
    return _mm256_castsi256_pd(m);
  }
};
#endif

// ---------------------------------------------------------------- NEON (aarch64)
#if defined(__ARM_NEON) && defined(__aarch64__)
struct F32x4 {
  using S = float;
  using V = float32x4_t;
  using M = uint32x4_t;
  static constexpr int N = 4;
  static V load(const S* p) { return vld1q_f32(p); }
  static void store(S* p, V v) { vst1q_f32(p, v); }
  static V set1(S x) { return vdupq_n_f32(x); }
  static V zero() { return vdupq_n_f32(0.0f); }
  static V add(V a, V b) { return vaddq_f32(a, b); }
  static V sub(V a, V b) { return vsubq_f32(a, b); }
  static V mul(V a, V b) { return vmulq_f32(a, b); }
  static V div(V a, V b) { return vdivq_f32(a, b); }
  static V fma(V a, V b, V c) { return vfmaq_f32(c, a, b); }
  // x86 semantics (b on NaN): a > b ? a : b.
  static V max(V a, V b) { return vbslq_f32(vcgtq_f32(a, b), a, b); }
  static V min(V a, V b) { return vbslq_f32(vcltq_f32(a, b), a, b); }
  static M lt(V a, V b) { return vcltq_f32(a, b); }
  static M gt(V a, V b) { return vcgtq_f32(a, b); }
  static M eq(V a, V b) { return vceqq_f32(a, b); }
  static M isnan(V a) { return vmvnq_u32(vceqq_f32(a, a)); }
  static V select(M m, V t, V f) { return vbslq_f32(m, t, f); }
  static S hsum(V a) { return vaddvq_f32(a); }
  static S hmax(V a) { return vmaxvq_f32(a); }
  static V round(V x) { return vrndnq_f32(x); }
  static V ldexp(V p, V n) {
    const int32x4_t e = vshlq_n_s32(vaddq_s32(vcvtq_s32_f32(n), vdupq_n_s32(127)), 23);
    return vmulq_f32(p, vreinterpretq_f32_s32(e));
  }
  static V frexp1(V x, V* e) {
    const uint32x4_t bits = vreinterpretq_u32_f32(x);
    *e = vsubq_f32(vcvtq_f32_u32(vshrq_n_u32(bits, 23)), vdupq_n_f32(127.0f));
    return vreinterpretq_f32_u32(
        vorrq_u32(vandq_u32(bits, vdupq_n_u32(0x007fffff)), vdupq_n_u32(0x3f800000)));
  }
};
struct F64x2 {
  using S = double;
  using V = float64x2_t;
  using M = uint64x2_t;
  static constexpr int N = 2;
  static V load(const S* p) { return vld1q_f64(p); }
  static void store(S* p, V v) { vst1q_f64(p, v); }
  static V set1(S x) { return vdupq_n_f64(x); }
  static V zero() { return vdupq_n_f64(0.0); }
  static V add(V a, V b) { return vaddq_f64(a, b); }
  static V sub(V a, V b) { return vsubq_f64(a, b); }
  static V mul(V a, V b) { return vmulq_f64(a, b); }
  static V div(V a, V b) { return vdivq_f64(a, b); }
  static V fma(V a, V b, V c) { return vfmaq_f64(c, a, b); }
  static V max(V a, V b) { return vbslq_f64(vcgtq_f64(a, b), a, b); }
  static V min(V a, V b) { return vbslq_f64(vcltq_f64(a, b), a, b); }
  static M lt(V a, V b) { return vcltq_f64(a, b); }
  static M gt(V a, V b) { return vcgtq_f64(a, b); }
  static M eq(V a, V b) { return vceqq_f64(a, b); }
  static M isnan(V a) {
    return vreinterpretq_u64_u32(vmvnq_u32(vreinterpretq_u32_u64(vceqq_f64(a, a))));
  }
  static V select(M m, V t, V f) { return vbslq_f64(m, t, f); }
  static S hsum(V a) { return vaddvq_f64(a); }
  static S hmax(V a) { return vmaxvq_f64(a); }
  static V round(V x) { return vrndnq_f64(x); }
  static V ldexp(V p, V n) {
    const int64x2_t e = vshlq_n_s64(vaddq_s64(vcvtq_s64_f64(n), vdupq_n_s64(1023)), 52);
    return vmulq_f64(p, vreinterpretq_f64_s64(e));
  }
  static V frexp1(V x, V* e) {
    const uint64x2_t bits = vreinterpretq_u64_f64(x);
    *e = vsubq_f64(vcvtq_f64_u64(vshrq_n_u64(bits, 52)), vdupq_n_f64(1023.0));
    return vreinterpretq_f64_u64(vorrq_u64(vandq_u64(bits, vdupq_n_u64(0x000fffffffffffffULL)),
                                           vdupq_n_u64(0x3ff0000000000000ULL)));
  }
};
#endif

// ---------------------------------------------------------------- exp / log
// Constants per precision. exp: x = n ln2 + r with |r| <= ln2/2 (Cody-Waite split ln2 so n*hi is
// exact), exp(r) by a polynomial, times 2^n. The clamps keep 2^n normal: below lo the result
// flushes to +0 (true values there are subnormal, < FLT_MIN / DBL_MIN); above hi it is +inf
// (true overflow is at 88.72 / 709.78; the small band in between saturates early).
template <typename S> struct ExpConst;
template <> struct ExpConst<float> {
  static constexpr float lo = -87.33654f, hi = 88.37626f;
  static constexpr float log2e = 1.44269504088896341f;
  static constexpr float ln2_hi = 0.693359375f, ln2_lo = -2.12194440e-4f;
};
template <> struct ExpConst<double> {
  static constexpr double lo = -708.3964185322641, hi = 709.43;
  static constexpr double log2e = 1.4426950408889634074;
  static constexpr double ln2_hi = 0.693147180369123816490, ln2_lo = 1.90821492927058770002e-10;
};

// exp(r) for |r| <= 0.3466 as 1 + r + r^2 q(r).
template <typename T>
inline typename T::V exp_poly(typename T::V r) {
  using V = typename T::V;
  if constexpr (sizeof(typename T::S) == 4) {
    // Cephes expf minimax coefficients.
    V q = T::set1(1.9875691500e-4f);
    q = T::fma(q, r, T::set1(1.3981999507e-3f));
    q = T::fma(q, r, T::set1(8.3334519073e-3f));
    q = T::fma(q, r, T::set1(4.1665795894e-2f));
    q = T::fma(q, r, T::set1(1.6666665459e-1f));
    q = T::fma(q, r, T::set1(5.0000001201e-1f));
    return T::add(T::fma(T::mul(r, r), q, r), T::set1(1.0f));
  } else {
    // Taylor to r^13: truncation |r|^14/14! < 4e-18, below half an ulp of exp(r) >= 0.7.
    constexpr double c[] = {1.0 / 6227020800.0, 1.0 / 479001600.0, 1.0 / 39916800.0,
                            1.0 / 3628800.0,    1.0 / 362880.0,    1.0 / 40320.0,
                            1.0 / 5040.0,       1.0 / 720.0,       1.0 / 120.0,
                            1.0 / 24.0,         1.0 / 6.0,         0.5};
    V q = T::set1(c[0]);
    for (int i = 1; i < 12; ++i) q = T::fma(q, r, T::set1(c[i]));
    return T::add(T::fma(T::mul(r, r), q, r), T::set1(1.0));
  }
}

template <typename T>
inline typename T::V vexp(typename T::V x) {
  using S = typename T::S;
  using C = ExpConst<S>;
  // Constant first: max/min return the second operand on NaN, so a NaN x flows through.
  const auto xc = T::min(T::set1(C::hi), T::max(T::set1(C::lo), x));
  const auto n = T::round(T::mul(xc, T::set1(C::log2e)));
  auto r = T::fma(n, T::set1(-C::ln2_hi), xc);
  r = T::fma(n, T::set1(-C::ln2_lo), r);
  auto y = T::ldexp(exp_poly<T>(r), n);
  y = T::select(T::lt(x, T::set1(C::lo)), T::zero(), y);
  return T::select(T::gt(x, T::set1(C::hi)), T::set1(std::numeric_limits<S>::infinity()), y);
}

// log(x): x = m 2^e with m in [sqrt(1/2), sqrt(2)), log m = 2 atanh(t), t = (m-1)/(m+1),
// |t| <= 0.1716, by its odd series (to t^9 in float, t^21 in double: truncation < 1e-9 / 1e-18
// relative). Subnormals are scaled up first; 0 -> -inf, < 0 -> NaN, inf -> inf, NaN -> NaN.
template <typename T>
inline typename T::V vlog(typename T::V x) {
  using S = typename T::S;
  using V = typename T::V;
  constexpr bool f32 = sizeof(S) == 4;
  const S min_normal = std::numeric_limits<S>::min();
  const S up = f32 ? S(16777216.0) : S(18014398509481984.0);  // 2^24 / 2^54
  const S up_log2 = f32 ? S(24) : S(54);
  const auto sub = T::lt(x, T::set1(min_normal));
  const V xs = T::select(sub, T::mul(x, T::set1(up)), x);
  V e;
  V m = T::frexp1(xs, &e);
  e = T::select(sub, T::sub(e, T::set1(up_log2)), e);
  const auto big = T::gt(m, T::set1(S(1.41421356237309504880)));
  m = T::select(big, T::mul(m, T::set1(S(0.5))), m);
  e = T::select(big, T::add(e, T::set1(S(1))), e);
  const V t = T::div(T::sub(m, T::set1(S(1))), T::add(m, T::set1(S(1))));
  const V s = T::mul(t, t);
  V q;
  if constexpr (f32) {
    q = T::set1(1.0f / 9.0f);
    q = T::fma(q, s, T::set1(1.0f / 7.0f));
    q = T::fma(q, s, T::set1(1.0f / 5.0f));
    q = T::fma(q, s, T::set1(1.0f / 3.0f));
  } else {
    q = T::set1(1.0 / 21.0);
    for (int k = 19; k >= 3; k -= 2) q = T::fma(q, s, T::set1(1.0 / k));
  }
  // log m = 2t + 2t s q
  const V two_t = T::add(t, t);
  const V logm = T::fma(T::mul(two_t, s), q, two_t);
  const S ln2_hi = f32 ? S(0.693359375) : S(0.693147180369123816490);
  const S ln2_lo = f32 ? S(-2.12194440e-4) : S(1.90821492927058770002e-10);
  V y = T::fma(e, T::set1(ln2_hi), T::fma(e, T::set1(ln2_lo), logm));
  const S inf = std::numeric_limits<S>::infinity();
  y = T::select(T::eq(x, T::zero()), T::set1(-inf), y);
  y = T::select(T::lt(x, T::zero()), T::set1(std::numeric_limits<S>::quiet_NaN()), y);
  y = T::select(T::eq(x, T::set1(inf)), T::set1(inf), y);
  return T::select(T::isnan(x), x, y);
}

// Array forms: full vectors, then the tail one lane at a time with the scalar traits (same
// polynomial, so the tail is not less accurate).
template <typename T, typename T1>
inline void vexp_array(size_t n, const typename T::S* x, typename T::S* y) {
  size_t i = 0;
  for (; i + T::N <= n; i += T::N) T::store(y + i, vexp<T>(T::load(x + i)));
  for (; i < n; ++i) y[i] = vexp<T1>(x[i]);
}
template <typename T, typename T1>
inline void vlog_array(size_t n, const typename T::S* x, typename T::S* y) {
  size_t i = 0;
  for (; i + T::N <= n; i += T::N) T::store(y + i, vlog<T>(T::load(x + i)));
  for (; i < n; ++i) y[i] = vlog<T1>(x[i]);
}

}  // namespace
}  // namespace osmi::kernels
