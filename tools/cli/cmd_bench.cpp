// osmi bench --model M.osmi [--iters N] [--warmup N] [--threads N] [--budget-ms B] [--rate HZ] [--json]
//            [--reference-kernels] [--pin] [--direct-conv] [--lock-memory] [--prefault] [--host-floors]
//            [--device cpu|cuda|auto] [--precision tf32|fp32]
// Latency as a real-time user needs it (issue 5, spec §16): init, first run, warm-up, then the
// steady-state distribution (min/p50/p90/p99/p99.9/max/std), the fraction within the budget,
// per-stage p50s, memory (arena, weights, peak RSS, minor-fault growth in steady state), threads,
// CPU affinity and the build; the device that ran (auto says which it picked and why). Inputs are deterministic pseudo-random values of the right shapes.
// --json adds every steady-state run's total and per-stage times. --host-floors then times the
// host's noise floors between as many more inferences (host_floors.h).
#include <sched.h>
#include <sys/resource.h>

#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <nlohmann/json.hpp>
#include <random>
#include <stdexcept>
#include <thread>
#include <utility>

#include "cli/args.h"
#include "cli/commands.h"
#include "cli/device_flag.h"
#include "cli/host_floors.h"
#include "osmi/model.h"
#include "osmi/osmi_model_generated.h"
#include "osmi/kernels/dispatch.h"
#include "osmi/session.h"
#include "stats/percentile.h"

#include "osmi_build_commit.h"  // generated at build time: OSMI_BUILD_COMMIT

namespace osmi::cli {
namespace {

using Clock = std::chrono::steady_clock;

// The process's locked memory (VmLck in /proc/self/status), or -1 where there is none to read.
long long locked_bytes() {
  std::FILE* f = std::fopen("/proc/self/status", "r");
  if (!f) return -1;
  char line[256];
  long long kib = -1;
  while (std::fgets(line, sizeof line, f))
    if (std::sscanf(line, "VmLck: %lld kB", &kib) == 1) break;
  std::fclose(f);
  return kib < 0 ? -1 : kib * 1024;
}
double ms_between(Clock::time_point a, Clock::time_point b) {
  return std::chrono::duration<double, std::milli>(b - a).count();
}

const auto percentile = stats::percentile_sorted;

struct Usage {
  long max_rss_kb;
  long minor_faults;
  long major_faults;
};
Usage usage() {
  rusage ru{};
  getrusage(RUSAGE_SELF, &ru);
  return {ru.ru_maxrss, ru.ru_minflt, ru.ru_majflt};
}

std::vector<int> affinity() {
  std::vector<int> cpus;
  cpu_set_t set;
  CPU_ZERO(&set);
  if (sched_getaffinity(0, sizeof(set), &set) == 0)
    for (int c = 0; c < CPU_SETSIZE; ++c)
      if (CPU_ISSET(c, &set)) cpus.push_back(c);
  return cpus;
}

void fill_inputs(const Model& model, Session& s) {
  std::mt19937 gen(1234);
  std::uniform_real_distribution<float> unit(0.0f, 1.0f), sym(-1.0f, 1.0f);
  const fb::Model& g = model.graph();
  for (int t : *g.inputs()) {
    const std::string name = g.tensors()->Get(t)->name()->str();
    size_t n = 0;
    float* p = s.input_data(name, &n);
    if (!p) throw std::runtime_error("input '" + name + "' has no arena view");
    const bool image = name == "img" || name == "seg";
    for (size_t i = 0; i < n; ++i) p[i] = image ? unit(gen) : sym(gen);
  }
}

}  // namespace

int cmd_bench(const std::vector<std::string>& argv) {
  Args args(argv, {"--model", "--iters", "--warmup", "--threads", "--budget-ms", "--rate", kDeviceFlag, kPrecisionFlag}, {"--json", "--reference-kernels", "--pin", "--direct-conv", "--lock-memory", "--prefault", "--host-floors"});
  if (!args.positional().empty()) throw ArgError("unexpected argument '" + args.positional()[0] + "'");
  const std::string path = args.str("--model");
  const long iters = args.integer("--iters", 100, 1, 10000000);
  const long warmup = args.integer("--warmup", 5, 0, 1000000);
  const int threads = static_cast<int>(args.integer("--threads", 1, 1, 256));
  const bool has_budget = args.has("--budget-ms");
  const double budget = args.number("--budget-ms", 0.0, 0.0, 1e7);
  const double rate = args.number("--rate", 0.0, 0.0, 100000.0);
  if (args.has("--rate") && rate <= 0) throw ArgError("--rate: must be > 0 Hz");
  const Device device = parse_device(args);
  const CudaPrecision precision = parse_precision(args);

  const Usage u0 = usage();
  const auto t0 = Clock::now();
  std::unique_ptr<Model> model;
  Status st = Model::load(path, LoadOptions{}, &model);
  if (!st.ok()) throw std::runtime_error(st.message());
  SessionOptions so;
  so.threads = threads;
  so.reference_kernels = args.has("--reference-kernels");
  so.pin_threads = args.has("--pin");
  so.winograd_convs = !args.has("--direct-conv");
  so.lock_memory = args.has("--lock-memory");  // an mlock failure names RLIMIT_MEMLOCK
  so.prefault = args.has("--prefault");
  so.device = device;
  so.cuda_precision = precision;
  std::unique_ptr<Session> session;
  st = Session::create(*model, so, &session);
  if (!st.ok()) throw std::runtime_error(st.message());
  fill_inputs(*model, *session);
  const auto t1 = Clock::now();
  const double init_ms = ms_between(t0, t1);

  RunStats rs;
  st = session->run(&rs);
  if (!st.ok()) throw std::runtime_error(st.message());
  const double first_ms = ms_between(t1, Clock::now());
  // One timed run: its wall time in ms, or -1 with st holding the failure.
  const auto timed_run = [&] {
    const auto a = Clock::now();
    st = session->run(&rs);
    return st.ok() ? ms_between(a, Clock::now()) : -1.0;
  };
  std::vector<double> warm(static_cast<size_t>(warmup));
  for (auto& w : warm)
    if ((w = timed_run()) < 0) throw std::runtime_error(st.message());

  // Steady state: every buffer is allocated up front so the measured loop itself allocates
  // nothing and the minor-fault delta reflects the runtime alone.
  std::vector<double> samples(static_cast<size_t>(iters));
  std::vector<std::array<double, kNumStages>> stage(static_cast<size_t>(iters));
  const Usage u1 = usage();
  const auto period = rate > 0 ? std::chrono::duration<double>(1.0 / rate) : std::chrono::duration<double>(0);
  auto next = Clock::now();
  for (long i = 0; i < iters; ++i) {
    if (rate > 0) {
      std::this_thread::sleep_until(next);
      next += std::chrono::duration_cast<Clock::duration>(period);
    }
    if ((samples[static_cast<size_t>(i)] = timed_run()) < 0) throw std::runtime_error(st.message());
    for (int s = 0; s < kNumStages; ++s) stage[static_cast<size_t>(i)][s] = rs.stage_ms[s];
  }
  const Usage u2 = usage();

  std::vector<double> sorted = samples;
  std::sort(sorted.begin(), sorted.end());
  double mean = 0;
  for (double v : samples) mean += v;
  mean /= double(samples.size());
  double var = 0;
  for (double v : samples) var += (v - mean) * (v - mean);
  const double stdev = samples.size() > 1 ? std::sqrt(var / double(samples.size() - 1)) : 0.0;
  size_t within = 0;
  for (double v : samples) within += !has_budget || v <= budget;
  const double p50 = percentile(sorted, 0.50);

  // Per stage, its time in every run (run order) and its p50; a stage this model does not run
  // (all zero) is left out of both.
  nlohmann::json stage_p50 = nlohmann::json::object(), stage_samples = nlohmann::json::object();
  for (int s = 0; s < kNumStages; ++s) {
    std::vector<double> v(samples.size());
    for (size_t i = 0; i < v.size(); ++i) v[i] = stage[i][s];
    std::vector<double> sorted_v = v;
    std::sort(sorted_v.begin(), sorted_v.end());
    if (sorted_v.back() <= 0) continue;
    stage_p50[stage_name(s)] = percentile(sorted_v, 0.5);
    stage_samples[stage_name(s)] = std::move(v);
  }
  const std::vector<int> cpus = affinity();
  const bool on_cuda = session->device() == Device::kCuda;
  const std::string isa = on_cuda ? std::string("cuda")
                          : so.reference_kernels ? std::string("scalar-reference")
                                                 : kernels::isa_name(kernels::active_isa());
  nlohmann::json j = {
      {"model", path},
      {"build_commit", OSMI_BUILD_COMMIT},
      {"isa", isa},
      {"kernels", so.reference_kernels ? "reference" : "optimized"},
      // winograd: F(2x2, 3x3), F(4x4, 3x3) on wide maps, the stride-2 form (conv_winograd_tile).
      {"conv3x3", on_cuda || so.reference_kernels || !so.winograd_convs ? "direct" : "winograd"},
      {"device", device_name(session->device())},
      {"device_requested", device_name(device)},
      {"device_note", session->device_note()},
      {"precision", on_cuda ? (precision == CudaPrecision::kTf32 ? "tf32" : "fp32") : "fp32"},
      {"threads", threads},
      {"pinned_workers", so.pin_threads},
      {"concurrent_branches", session->concurrent_branches()},
      {"affinity", cpus},
      {"iters", iters},
      {"warmup", warmup},
      {"rate_hz", rate > 0 ? nlohmann::json(rate) : nlohmann::json(nullptr)},
      {"init_ms", init_ms},
      {"first_run_ms", first_ms},
      {"warmup_ms", warm},
      {"steady_ms", {{"min", sorted.front()}, {"p50", p50}, {"p90", percentile(sorted, 0.90)},
                     {"p99", percentile(sorted, 0.99)}, {"p99_9", percentile(sorted, 0.999)},
                     {"max", sorted.back()}, {"mean", mean}, {"std", stdev}}},
      {"p99_over_p50", p50 > 0 ? percentile(sorted, 0.99) / p50 : 0.0},
      {"p999_over_p50", p50 > 0 ? percentile(sorted, 0.999) / p50 : 0.0},
      {"budget_ms", has_budget ? nlohmann::json(budget) : nlohmann::json(nullptr)},
      {"within_budget_fraction", double(within) / double(samples.size())},
      {"stage_p50_ms", stage_p50},
      {"arena_bytes", session->arena_bytes()},
      {"session_extra_scratch_bytes", session->extra_scratch_bytes()},
      {"session_converted_weight_bytes", session->converted_weight_bytes()},
      {"weights_bytes", model->data_size()},
      {"weights_read_bytes", session->mapped_weight_bytes_read()},
      {"lock_memory", so.lock_memory},
      {"prefault", so.prefault},
      {"locked_bytes", locked_bytes()},
      {"peak_rss_bytes", u2.max_rss_kb * 1024},
      {"rss_growth_init_bytes", (u1.max_rss_kb - u0.max_rss_kb) * 1024},
      {"steady_minor_faults", u2.minor_faults - u1.minor_faults},
      {"steady_major_faults", u2.major_faults - u1.major_faults},
  };
  if (args.has("--host-floors")) {
    // After the steady-state figures are taken, so they are those of the model alone.
    const HostFloors h = run_host_floors(iters, p50,
                                         session->mapped_weight_bytes_read() + session->converted_weight_bytes() +
                                             session->arena_bytes() + session->extra_scratch_bytes(),
                                         timed_run);
    if (!st.ok()) throw std::runtime_error(st.message());
    j["host_floors"] = host_floors_json(h, args.has("--json"));
  }
  if (args.has("--json")) {
    j["samples_ms"] = samples;
    j["stage_samples_ms"] = stage_samples;  // which stage a slow run lost its time in
    std::printf("%s\n", j.dump().c_str());
    return 0;
  }
  std::printf("model %s  (build %s, isa %s, %d thread(s), %zu cpu(s) in affinity mask)\n", path.c_str(),
              OSMI_BUILD_COMMIT, isa.c_str(), threads, cpus.size());
  if (session->concurrent_branches()) std::printf("the two DarkNets run side by side, one thread each\n");
  std::printf("3x3 convs: %s\n", j["conv3x3"] == "direct"
                                    ? "direct (implicit GEMM)"
                                    : "Winograd (F(4x4, 3x3) on stride-1 maps from 30x40, F(2x2, 3x3) below; "
                                      "stride 2 from 64 input channels)");
  std::printf("device %s%s%s\n", device_name(session->device()),
              on_cuda ? (precision == CudaPrecision::kTf32 ? " (tf32)" : " (fp32)") : "",
              device == Device::kAuto ? ("   [" + session->device_note() + "]").c_str() : "");
  std::printf("init %.2f ms   first run %.2f ms   warm-up %ld runs\n", init_ms, first_ms, warmup);
  std::printf("steady (%ld runs%s): min %.3f  p50 %.3f  p90 %.3f  p99 %.3f  p99.9 %.3f  max %.3f  std %.3f ms\n",
              iters, rate > 0 ? (", paced at " + std::to_string(rate) + " Hz").c_str() : "", sorted.front(), p50,
              percentile(sorted, 0.9), percentile(sorted, 0.99), percentile(sorted, 0.999), sorted.back(), stdev);
  std::printf("p99/p50 %.3f   p99.9/p50 %.3f\n", j["p99_over_p50"].get<double>(), j["p999_over_p50"].get<double>());
  if (has_budget) std::printf("within %.1f ms budget: %.2f%%\n", budget, 100.0 * double(within) / double(samples.size()));
  std::printf("stage p50 (ms):");
  for (auto it = stage_p50.begin(); it != stage_p50.end(); ++it) std::printf(" %s %.3f", it.key().c_str(), it.value().get<double>());
  // On CUDA the arena is mirrored on the device and the extra scratch is device memory.
  std::printf("\nmemory: arena %zu B (+%zu B %s scratch, +%zu B converted weights), weights %zu B (%zu B read by runs), peak RSS %ld KiB, steady-state minor faults %ld\n",
              session->arena_bytes(), session->extra_scratch_bytes(), on_cuda ? "device" : "per-thread",
              session->converted_weight_bytes(), model->data_size(), session->mapped_weight_bytes_read(),
              u2.max_rss_kb, u2.minor_faults - u1.minor_faults);
  if (so.lock_memory) std::printf("locked (mlock, VmLck): %lld B\n", locked_bytes());
  if (j.contains("host_floors")) print_host_floors(j["host_floors"]);
  return 0;
}

}  // namespace osmi::cli
