// osmi bench --host-floors (host_floors.h).
#include "cli/host_floors.h"

#include <algorithm>
#include <cstdio>
#include <cstring>

#include "stats/floor_work.h"
#include "stats/percentile.h"

namespace osmi::cli {

HostFloors run_host_floors(long iters, double target_ms, size_t working_set_bytes,
                           const std::function<double()>& infer) {
  double sink = 0;
  stats::RegisterWork reg;
  stats::StreamWork stream(working_set_bytes);
  stats::GemmWork gemm;
  HostFloors h;
  h.stream_bytes = stream.bytes();
  std::vector<FloorSeries>& s = h.series;
  s.resize(4);
  s[0] = {"model", 1, {}};
  s[1] = {"register", stats::calibrate_reps(reg, target_ms, 10000, &sink), {}};
  s[2] = {"stream", stats::calibrate_reps(stream, target_ms, 1, &sink), {}};
  s[3] = {"gemm_l2", stats::calibrate_reps(gemm, target_ms, 10, &sink), {}};
  for (FloorSeries& f : s) f.ms.reserve(static_cast<size_t>(iters));  // no allocation in the loop
  for (long i = 0; i < iters; ++i) {
    const double t = infer();
    if (t < 0) break;
    s[0].ms.push_back(t);
    s[1].ms.push_back(stats::time_work_ms(reg, s[1].reps, &sink));
    s[2].ms.push_back(stats::time_work_ms(stream, s[2].reps, &sink));
    s[3].ms.push_back(stats::time_work_ms(gemm, s[3].reps, &sink));
  }
  h.checksum = sink;  // the floors' results leave the function, so their work cannot be dropped
  return h;
}

namespace {

std::vector<bool> slow_runs(const std::vector<double>& ms, double p50) {
  std::vector<bool> slow(ms.size());
  for (size_t i = 0; i < ms.size(); ++i) slow[i] = ms[i] > kSlowFactor * p50;
  return slow;
}

}  // namespace

nlohmann::json host_floors_json(const HostFloors& h, bool samples) {
  nlohmann::json out = {{"slow_factor", kSlowFactor}, {"stream_bytes", h.stream_bytes}, {"checksum", h.checksum}};
  nlohmann::json js = nlohmann::json::object();
  std::vector<bool> model_slow;
  for (const FloorSeries& f : h.series) {
    if (f.ms.empty()) continue;
    std::vector<double> sorted = f.ms;
    std::sort(sorted.begin(), sorted.end());
    const auto q = [&](double p) { return stats::percentile_sorted(sorted, p); };
    const double p50 = q(0.5);
    const std::vector<bool> slow = slow_runs(f.ms, p50);
    if (model_slow.empty()) model_slow = slow;  // the model's series comes first
    long n = 0, beside = 0;
    for (size_t i = 0; i < slow.size(); ++i) {
      n += slow[i];
      beside += slow[i] && i < model_slow.size() && model_slow[i];
    }
    nlohmann::json e = {{"runs", f.ms.size()}, {"reps", f.reps}, {"min_ms", sorted.front()}, {"p50_ms", p50}, {"p99_ms", q(0.99)},
                        {"p999_ms", q(0.999)}, {"max_ms", sorted.back()}, {"p99_over_p50", q(0.99) / p50},
                        {"p999_over_p50", q(0.999) / p50}, {"slow", n}, {"slow_beside_model", beside}};
    if (samples) e["samples_ms"] = f.ms;
    js[f.name] = e;
  }
  out["series"] = js;
  return out;
}

void print_host_floors(const nlohmann::json& j) {
  const nlohmann::json& s = j.at("series");
  if (!s.contains("model")) return;
  std::printf("host floors (%zu runs; each floor right after an inference, calibrated to its p50; slow: over %.1fx p50):\n",
              s.at("model").at("runs").get<size_t>(), kSlowFactor);
  for (const char* name : {"model", "register", "stream", "gemm_l2"}) {  // run order, not the JSON's
    if (!s.contains(name)) continue;
    const nlohmann::json& e = s.at(name);
    std::printf("  %-9s p50 %.3f  p99/p50 %.3f  p99.9/p50 %.3f  slow %ld", name, e.at("p50_ms").get<double>(),
                e.at("p99_over_p50").get<double>(), e.at("p999_over_p50").get<double>(), e.at("slow").get<long>());
    if (std::strcmp(name, "model") != 0) std::printf(", %ld of them beside a slow inference", e.at("slow_beside_model").get<long>());
    if (std::strcmp(name, "stream") == 0) std::printf("  (%zu B read per run)", j.at("stream_bytes").get<size_t>() * e.at("reps").get<size_t>());
    std::printf("\n");
  }
}

}  // namespace osmi::cli
