// The machine's own latency noise floor (issue 5): the same fixed amount of pure arithmetic, no
// memory traffic beyond registers, no allocation, no system calls, timed many times. Whatever
// spread p99/p50 shows here is the host's (shared vCPUs, frequency changes, interrupts, steal),
// not osmi's, so stability.sh reports it next to `osmi bench` for the same duration per run.
//   noise_floor [--ms M (2.6)] [--iters N (3000)]     prints one JSON object
#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <string>
#include <vector>

#include "../tools/stats/percentile.h"

namespace {

using Clock = std::chrono::steady_clock;

// Eight independent multiply-add chains; `volatile` seeds keep the compiler from folding them.
double work(long reps) {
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

double time_ms(long reps, double* sink) {
  const auto t0 = Clock::now();
  *sink += work(reps);
  return std::chrono::duration<double, std::milli>(Clock::now() - t0).count();
}

const auto quantile = osmi::stats::percentile;

bool parse(const char* flag, const char* text, double lo, double hi, double* out) {
  char* end = nullptr;
  const double v = std::strtod(text, &end);
  if (end == text || *end != '\0' || !std::isfinite(v) || v < lo || v > hi) {
    std::fprintf(stderr, "noise_floor: %s: expected a number in [%g, %g], got '%s'\n", flag, lo, hi, text);
    return false;
  }
  *out = v;
  return true;
}

}  // namespace

int main(int argc, char** argv) {
  double target_ms = 2.6, iters_d = 3000;
  for (int i = 1; i < argc; ++i) {
    const bool has_value = i + 1 < argc;
    if (!std::strcmp(argv[i], "--ms") && has_value) {
      if (!parse("--ms", argv[++i], 0.01, 1000, &target_ms)) return 2;
    } else if (!std::strcmp(argv[i], "--iters") && has_value) {
      if (!parse("--iters", argv[++i], 10, 1e7, &iters_d)) return 2;
    } else {
      std::fprintf(stderr, "noise_floor: unknown or incomplete argument '%s' (--ms M, --iters N)\n", argv[i]);
      return 2;
    }
  }
  const long iters = long(iters_d);
  double sink = 0;
  // Calibrate the repetition count to the target duration on the minimum of a few tries.
  long reps = 10000;
  for (int round = 0; round < 4; ++round) {
    double best = 1e30;
    for (int t = 0; t < 5; ++t) best = std::min(best, time_ms(reps, &sink));
    reps = std::max(1L, long(double(reps) * target_ms / best));
  }
  for (int w = 0; w < 20; ++w) time_ms(reps, &sink);
  std::vector<double> ms(static_cast<size_t>(iters));
  for (long i = 0; i < iters; ++i) ms[size_t(i)] = time_ms(reps, &sink);
  const double p50 = quantile(ms, 0.5), p99 = quantile(ms, 0.99), p999 = quantile(ms, 0.999);
  std::printf("{\"iters\": %ld, \"reps\": %ld, \"min_ms\": %.4f, \"p50_ms\": %.4f, \"p99_ms\": %.4f, "
              "\"p999_ms\": %.4f, \"max_ms\": %.4f, \"p99_over_p50\": %.4f, \"p999_over_p50\": %.4f, "
              "\"checksum\": %.6g}\n",
              iters, reps, *std::min_element(ms.begin(), ms.end()), p50, p99, p999,
              *std::max_element(ms.begin(), ms.end()), p99 / p50, p999 / p50, sink);
  return 0;
}
