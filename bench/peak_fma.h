// Measured FMA throughput of the core this benchmark runs on, per ISA: independent accumulator
// chains (more than latency x ports, so the FMA units, not the dependency, bind), run for a
// fixed time, best of several tries. Used to express every kernel as a % of what the silicon
// actually delivers here (turbo, AVX-512 licence and all), not a datasheet number.
#pragma once
#include <immintrin.h>

#include <algorithm>
#include <time.h>

namespace osmi::bench {

__attribute__((target("avx512f,fma"))) inline float fma_loop_avx512(long iters) {
  __m512 acc[16];
  for (int i = 0; i < 16; ++i) acc[i] = _mm512_set1_ps(0.001f * i);
  const __m512 m = _mm512_set1_ps(0.999999f), c = _mm512_set1_ps(1e-6f);
  for (long it = 0; it < iters; ++it)
    for (int i = 0; i < 16; ++i) acc[i] = _mm512_fmadd_ps(acc[i], m, c);
  __m512 s = acc[0];
  for (int i = 1; i < 16; ++i) s = _mm512_add_ps(s, acc[i]);
  alignas(64) float out[16];
  _mm512_store_ps(out, s);
  return out[0] + out[15];
}

__attribute__((target("avx2,fma"))) inline float fma_loop_avx2(long iters) {
  __m256 acc[12];
  for (int i = 0; i < 12; ++i) acc[i] = _mm256_set1_ps(0.001f * i);
  const __m256 m = _mm256_set1_ps(0.999999f), c = _mm256_set1_ps(1e-6f);
  for (long it = 0; it < iters; ++it)
    for (int i = 0; i < 12; ++i) acc[i] = _mm256_fmadd_ps(acc[i], m, c);
  __m256 s = acc[0];
  for (int i = 1; i < 12; ++i) s = _mm256_add_ps(s, acc[i]);
  alignas(32) float out[8];
  _mm256_store_ps(out, s);
  return out[0] + out[7];
}

inline double thread_cpu_seconds() {
  timespec ts;
  clock_gettime(CLOCK_THREAD_CPUTIME_ID, &ts);
  return double(ts.tv_sec) + 1e-9 * double(ts.tv_nsec);
}

// Single-core peak in GFLOP/s (2 flops per FMA lane) for 512- or 256-bit FMAs. Timed in thread
// CPU time: on a shared machine, time slices lost to other processes do not lower the peak.
inline double measure_fma_peak_gflops(bool avx512) {
  const int lanes = avx512 ? 16 : 8, chains = avx512 ? 16 : 12;
  const long iters = 20'000'000;
  double best = 0;
  volatile float sink = 0;
  for (int rep = 0; rep < 5; ++rep) {
    const double t0 = thread_cpu_seconds();
    sink = sink + (avx512 ? fma_loop_avx512(iters) : fma_loop_avx2(iters));
    const double s = thread_cpu_seconds() - t0;
    best = std::max(best, 2.0 * lanes * chains * double(iters) / s * 1e-9);
  }
  return best;
}

}  // namespace osmi::bench
