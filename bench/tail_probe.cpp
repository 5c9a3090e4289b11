// Whose tail is it (issue 5)? Alternates, run by run, one inference of a model with one run of
// each noise floor of floor_work.h (register-only arithmetic, a read stream over the session's
// per-run working set, an L2-resident GEMM on the runtime's own kernels), each calibrated to the
// inference's p50. A disturbance of the host lasts longer than one run, so if the slow
// inferences have slow floor runs beside them the tail is the host's; the floor that shares
// them names the resource. A floor timed in another stretch of time (noise_floor after osmi
// bench) cannot tell, on a host whose noise comes and goes in bursts.
//   tail_probe MODEL.osmi [--iters N (3000)] [--warmup N (20)] [--threads T (1)]
// The floors always run on one thread: at T > 1 they still mark the host's slow moments, but
// no longer measure the same kind of load.
// Prints one JSON object: per series the run-time statistics, `slow` (runs over 1.3x the
// series' p50) and `slow_beside_model` (of the model's slow runs, how many have this floor's
// run right after them slow too), and every run's time (samples_ms).
#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <cstring>
#include <memory>
#include <string>
#include <vector>

#include "../tools/stats/percentile.h"
#include "floor_work.h"
#include "osmi/model.h"
#include "osmi/osmi_model_generated.h"
#include "osmi/session.h"

namespace {

using osmi::bench::FloorClock;
constexpr double kSlow = 1.3;  // a run this many times its series' p50 counts as slow
constexpr int kSeries = 4;
const char* const kNames[kSeries] = {"model", "register", "stream", "gemm_l2"};

int fail(const std::string& what) {
  std::fprintf(stderr, "tail_probe: %s\n", what.c_str());
  return 1;
}

double ms_since(FloorClock::time_point t0) {
  return std::chrono::duration<double, std::milli>(FloorClock::now() - t0).count();
}

// Deterministic inputs in [-1, 1) (images [0, 1)): the run time does not depend on the values.
void fill_inputs(const osmi::Model& model, osmi::Session& s) {
  uint32_t state = 12345;
  for (int t : *model.graph().inputs()) {
    const std::string name = model.graph().tensors()->Get(t)->name()->str();
    size_t n = 0;
    float* p = s.input_data(name, &n);
    const bool image = name == "img" || name == "seg";
    for (size_t i = 0; p && i < n; ++i) {
      state = state * 1664525u + 1013904223u;  // LCG: no allocation, same on every host
      const float u = float(state >> 8) / float(1u << 24);
      p[i] = image ? u : 2 * u - 1;
    }
  }
}

struct Stats {
  double min, p50, p99, p999, max;
  int slow;
};

Stats stats_of(const std::vector<double>& v, std::vector<bool>* slow) {
  std::vector<double> s = v;
  std::sort(s.begin(), s.end());
  const auto q = [&](double f) { return osmi::stats::percentile_sorted(s, f); };
  Stats st{s.front(), q(0.5), q(0.99), q(0.999), s.back(), 0};
  slow->assign(v.size(), false);
  for (size_t i = 0; i < v.size(); ++i) st.slow += ((*slow)[i] = v[i] > kSlow * st.p50);
  return st;
}

}  // namespace

int main(int argc, char** argv) {
  if (argc < 2 || argv[1][0] == '-')
    return std::fprintf(stderr, "tail_probe: usage: tail_probe MODEL.osmi [--iters N] [--warmup N] [--threads T]\n"), 2;
  double iters_d = 3000, warmup_d = 20, threads_d = 1;
  for (int i = 2; i < argc; ++i) {
    const bool has_value = i + 1 < argc;
    double* out = !std::strcmp(argv[i], "--iters")    ? &iters_d
                  : !std::strcmp(argv[i], "--warmup") ? &warmup_d
                  : !std::strcmp(argv[i], "--threads") ? &threads_d
                                                       : nullptr;
    if (!out || !has_value)
      return std::fprintf(stderr, "tail_probe: unknown or incomplete argument '%s' (--iters N, --warmup N, --threads T)\n",
                          argv[i]),
             2;
    const double lo = out == &warmup_d ? 0 : 1, hi = out == &threads_d ? 256 : 1e7;
    if (!osmi::bench::parse_number("tail_probe", argv[i], argv[i + 1], lo, hi, out)) return 2;
    ++i;
  }
  const long iters = long(iters_d), warmup = long(warmup_d);

  std::unique_ptr<osmi::Model> model;
  osmi::Status st = osmi::Model::load(argv[1], osmi::LoadOptions{}, &model);
  if (!st.ok()) return fail(st.message());
  osmi::SessionOptions so;
  so.threads = int(threads_d);
  std::unique_ptr<osmi::Session> session;
  if (!(st = osmi::Session::create(*model, so, &session)).ok()) return fail(st.message());
  fill_inputs(*model, *session);
  osmi::RunStats rs;
  const auto infer = [&] {  // the run's time in ms, or -1 with st holding the failure
    const auto t0 = FloorClock::now();
    st = session->run(&rs);
    const double t = ms_since(t0);
    return st.ok() ? t : -1.0;
  };
  for (long w = 0; w < warmup; ++w)
    if (infer() < 0) return fail("run failed: " + st.message());
  std::vector<double> probe(30);
  for (double& t : probe)
    if ((t = infer()) < 0) return fail("run failed: " + st.message());
  const double target = osmi::stats::percentile(probe, 0.5);

  double sink = 0;
  osmi::bench::RegisterWork reg;
  osmi::bench::StreamWork stream(session->mapped_weight_bytes_read() + session->converted_weight_bytes() +
                                 session->arena_bytes() + session->extra_scratch_bytes());
  osmi::bench::GemmWork gemm;
  const long reps[kSeries] = {1, osmi::bench::calibrate_reps(reg, target, 10000, &sink),
                              osmi::bench::calibrate_reps(stream, target, 1, &sink),
                              osmi::bench::calibrate_reps(gemm, target, 10, &sink)};

  std::vector<double> ms[kSeries];
  for (auto& v : ms) v.resize(size_t(iters));
  for (long i = 0; i < iters; ++i) {
    const size_t k = size_t(i);
    if ((ms[0][k] = infer()) < 0) return fail("run failed: " + st.message());
    ms[1][k] = osmi::bench::time_work_ms(reg, reps[1], &sink);
    ms[2][k] = osmi::bench::time_work_ms(stream, reps[2], &sink);
    ms[3][k] = osmi::bench::time_work_ms(gemm, reps[3], &sink);
  }

  std::vector<bool> slow[kSeries];
  Stats s[kSeries];
  for (int j = 0; j < kSeries; ++j) s[j] = stats_of(ms[j], &slow[j]);
  std::printf("{\"model\": \"%s\", \"threads\": %d, \"iters\": %ld, \"slow_factor\": %.2f, \"stream_bytes\": %zu, "
              "\"checksum\": %.6g, \"series\": {",
              argv[1], so.threads, iters, kSlow, stream.bytes(), sink);
  for (int j = 0; j < kSeries; ++j) {
    int beside = 0;
    for (size_t i = 0; i < slow[0].size(); ++i) beside += slow[0][i] && slow[j][i];
    std::printf("%s\"%s\": {\"reps\": %ld, \"min_ms\": %.4f, \"p50_ms\": %.4f, \"p99_ms\": %.4f, \"p999_ms\": %.4f, "
                "\"max_ms\": %.4f, \"p99_over_p50\": %.4f, \"p999_over_p50\": %.4f, \"slow\": %d, "
                "\"slow_beside_model\": %d, \"samples_ms\": [",
                j ? ", " : "", kNames[j], reps[j], s[j].min, s[j].p50, s[j].p99, s[j].p999, s[j].max,
                s[j].p99 / s[j].p50, s[j].p999 / s[j].p50, s[j].slow, beside);
    for (size_t i = 0; i < ms[j].size(); ++i) std::printf("%s%.4f", i ? ", " : "", ms[j][i]);
    std::printf("]}");
  }
  std::printf("}}\n");
  return 0;
}
