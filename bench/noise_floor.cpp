// The machine's own latency noise floor (issue 5): the same fixed amount of pure arithmetic
// (floor_work.h's RegisterWork), no memory traffic beyond registers, no allocation, no system
// calls, timed many times. Whatever spread p99/p50 shows here is the host's (shared vCPUs,
// frequency changes, interrupts, steal), not osmi's. This binary needs no model; beside a model,
// `osmi bench --host-floors` times this work and two other floors between inferences.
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
#include "../tools/stats/floor_work.h"

namespace {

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
  osmi::stats::RegisterWork work;
  const long reps = osmi::stats::calibrate_reps(work, target_ms, 10000, &sink);
  for (int w = 0; w < 20; ++w) osmi::stats::time_work_ms(work, reps, &sink);
  std::vector<double> ms(static_cast<size_t>(iters));
  for (long i = 0; i < iters; ++i) ms[size_t(i)] = osmi::stats::time_work_ms(work, reps, &sink);
  const double p50 = quantile(ms, 0.5), p99 = quantile(ms, 0.99), p999 = quantile(ms, 0.999);
  std::printf("{\"iters\": %ld, \"reps\": %ld, \"min_ms\": %.4f, \"p50_ms\": %.4f, \"p99_ms\": %.4f, "
              "\"p999_ms\": %.4f, \"max_ms\": %.4f, \"p99_over_p50\": %.4f, \"p999_over_p50\": %.4f, "
              "\"checksum\": %.6g}\n",
              iters, reps, *std::min_element(ms.begin(), ms.end()), p50, p99, p999,
              *std::max_element(ms.begin(), ms.end()), p99 / p50, p999 / p50, sink);
  return 0;
}
