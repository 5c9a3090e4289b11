// `osmi bench --host-floors`: whose tail is it? After the steady-state runs, `iters` more
// inferences, each followed by one run of each fixed-work floor of stats/floor_work.h
// (register-only arithmetic, a read stream over the session's per-run working set, an
// L2-resident GEMM on the runtime's kernels), every floor calibrated to the steady-state p50. A
// host disturbance lasts longer than one run, so a slow floor run right after a slow inference
// marks a slow moment of the host, not of the runtime; a floor timed in another stretch of time
// cannot tell, on a host whose noise comes and goes in bursts. The floors run on the calling
// thread only: with more threads they still mark the host's slow moments, but do not measure
// the same kind of load. The loop is not paced (--rate applies to the steady-state runs only),
// and on a CUDA session the floors still run on the CPU.
#pragma once
#include <functional>
#include <nlohmann/json.hpp>
#include <string>
#include <vector>

namespace osmi::cli {

inline constexpr double kSlowFactor = 1.3;  // a run over this times its series' p50 is slow

struct FloorSeries {
  std::string name;  // "model", "register", "stream", "gemm_l2"
  long reps = 1;     // the floor's repetitions per run (1 for the model)
  std::vector<double> ms;
};

struct HostFloors {
  std::vector<FloorSeries> series;  // the model's first
  size_t stream_bytes = 0;          // the stream floor's buffer (the working set, whole lines)
  double checksum = 0;              // the floors' combined results, reported so no work is dropped
};

// Runs the interleaved loop: `infer` returns one inference's time in ms, or a negative value to
// stop (a failed run; the series then hold the runs so far).
HostFloors run_host_floors(long iters, double target_ms, size_t working_set_bytes,
                           const std::function<double()>& infer);

// {"slow_factor", "stream_bytes", "checksum", "series": {name: {runs, reps, min_ms, p50_ms,
// p99_ms, p999_ms, max_ms, p99_over_p50, p999_over_p50, slow, slow_beside_model[, samples_ms]}}}.
// slow_beside_model: the runs slow in both this series and the model's, at the same index.
nlohmann::json host_floors_json(const HostFloors& h, bool samples);

// One line per series for the human report.
void print_host_floors(const nlohmann::json& j);

}  // namespace osmi::cli
