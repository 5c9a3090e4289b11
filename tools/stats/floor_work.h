// Fixed work for the latency noise floors (`osmi bench --host-floors`, bench/noise_floor): the same
// amount of work every run, no allocation, no system call, so the spread of its run times is
// the host's. Each kind sees a different part of the host's noise:
//   RegisterWork  eight scalar multiply-add chains, nothing beyond registers: the CPU's share
//                 (frequency, interrupts, steal).
//   StreamWork    read passes over a buffer the size of a model's per-run working set: what the
//                 shared cache and memory add for that footprint.
//   GemmWork      the runtime's own GEMM (gemm_packed, active ISA, one thread) on 64x256x256
//                 operands that stay in a 512 KiB L2: vector loads and FMAs as the model's
//                 kernels issue them, with no memory traffic to blame.
// Each is a callable `double operator()(long reps)`; calibrate_reps sizes reps to a duration.
#pragma once
#include <algorithm>
#include <chrono>
#include <cmath>
#include <vector>

#include "osmi/kernels/gemm.h"

namespace osmi::stats {

using FloorClock = std::chrono::steady_clock;

struct RegisterWork {
  // `volatile` seeds keep the compiler from folding the chains.
  double operator()(long reps) const {
    volatile double seed = 1.0000001;
    double a[8];
    for (int i = 0; i < 8; ++i) a[i] = seed + i * 1e-9;
    const double m = 0.9999999, c = 1e-7;
    for (long r = 0; r < reps; ++r)
      for (int i = 0; i < 8; ++i) a[i] = a[i] * m + c;
    double s = 0;
    for (double v : a) s += v;
    return s;
  }
};

struct StreamWork {
  std::vector<float> buf;  // value-initialised: every page is touched before timing
  explicit StreamWork(size_t bytes) : buf(std::max<size_t>(16, bytes / 64 * 16), 1.0f) {}
  size_t bytes() const { return buf.size() * sizeof(float); }
  // 16 independent sums, one per float of a 64-byte line: bound by the loads, not an add chain.
  double operator()(long reps) const {
    double s = 0;
    for (long r = 0; r < reps; ++r) {
      float acc[16] = {};
      for (size_t i = 0; i < buf.size(); i += 16)
        for (int j = 0; j < 16; ++j) acc[j] += buf[i + j];
      for (float v : acc) s += v;
    }
    return s;
  }
};

struct GemmWork {
  static constexpr int kM = 64, kN = 256, kK = 256;
  std::vector<float> x, packed, y;
  GemmWork() : x(size_t(kM) * kK, 0.5f), packed(kernels::packed_weight_floats(kN, kK)), y(size_t(kM) * kN) {
    const std::vector<float> w(size_t(kN) * kK, 1.0f / kK);
    kernels::pack_weight_nk(kN, kK, w.data(), packed.data());
  }
  double operator()(long reps) {
    for (long r = 0; r < reps; ++r)
      kernels::gemm_packed(kM, kN, kK, x.data(), kK, packed.data(), y.data(), kN, kernels::GemmEpilogue{},
                           nullptr);
    return y[0];
  }
};

template <class Work>
double time_work_ms(Work& work, long reps, double* sink) {
  const auto t0 = FloorClock::now();
  *sink += work(reps);
  return std::chrono::duration<double, std::milli>(FloorClock::now() - t0).count();
}

// The repetition count whose fastest of 5 runs takes target_ms (at least 1), refined 4 times
// from `start`.
template <class Work>
long calibrate_reps(Work& work, double target_ms, long start, double* sink) {
  long reps = start;
  for (int round = 0; round < 4; ++round) {
    double best = 1e30;
    for (int t = 0; t < 5; ++t) best = std::min(best, time_work_ms(work, reps, sink));
    reps = std::max(1L, std::lround(double(reps) * target_ms / best));
  }
  return reps;
}

}  // namespace osmi::stats
