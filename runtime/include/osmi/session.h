// One inference context over a loaded Model: owns (or borrows) one activation arena sized by the
// frozen memory plan, binds inputs/outputs by name and runs the op list. Session::run performs
// no heap allocation. A Session is not thread-safe; use one Session per thread (they may share a
// Model). A run() while another run of the same Session is in progress returns kInvalidArgument
// instead of racing on the arena. The Model must outlive its Sessions (model.h).
//
// Memory: the arena (Model::arena_bytes(), planned by the converter with each op's scratch sized
// for one thread) plus, allocated once at create and reported by extra_scratch_bytes() /
// converted_weight_bytes(): the scratch the packed kernels need beyond that plan at threads > 1
// (they keep one slice per thread) and, when a weight's stored layout is not the one the chosen
// kernels read, a converted copy (reference_kernels on a packed file: unpacked; a row-major file
// on the optimized kernels: packed). Nothing is allocated after create. Converted weights are
// the same bits for every Session of a Model, so live Sessions of one Model share one copy
// (shared_converted_weight_bytes()); it is freed with the last of them.
#pragma once
#include <cstddef>
#include <cstdint>
#include <memory>
#include <string>
#include <string_view>

#include "osmi/model.h"
#include "osmi/status.h"

namespace osmi {

enum class Device { kCpu = 0, kCuda = 1, kAuto = 2 };
// CUDA backend arithmetic for convolutions and GEMMs (docs/cuda.md): TF32 tensor cores with FP32
// accumulation, or FP32 CUDA cores. Every other op is FP32 (Sinkhorn float64) in both.
enum class CudaPrecision { kTf32 = 0, kFp32 = 1 };

struct SessionOptions {
  // kAuto: CUDA when the backend is built and a device is visible, else the CPU; device() and
  // device_note() say which was picked and why.
  Device device = Device::kCpu;
  CudaPrecision cuda_precision = CudaPrecision::kTf32;
  // Caller-provided arena (TFLite Micro style): must be 64-byte aligned and at least
  // Model::arena_bytes(); else create() fails with "need N bytes, have M". Null: Session owns one.
  void* arena = nullptr;
  size_t arena_size = 0;
  // Threads of the Session's pool, the caller included; 1 = no pool, run() stays on the caller.
  int threads = 1;
  // Scalar reference kernels for every op, single-threaded (bisecting a numerical difference);
  // packed weights are unpacked once at create. Default: the optimized packed SIMD kernels.
  bool reference_kernels = false;
  // Worker threads busy-wait this long for the next job, then block (no idle burn); 0 = block
  // at once (lowest CPU use, a wake-up latency per parallel region).
  int spin_us = 50;
  // Pin the pool's worker i to CPU first_cpu + i (kernels ThreadPoolOptions); the calling
  // thread is not touched (pin it yourself, e.g. to first_cpu). A hint: a CPU the process may not
  // run on (absent, outside its affinity mask) leaves that worker unpinned, without an error.
  bool pin_threads = false;
  int first_cpu = 0;
  // Flush denormals to zero (FTZ/DAZ) on the calling thread while run() executes (the previous
  // mode is restored after); workers always flush. Off: results on the caller's chunks may
  // differ from the workers' where denormals occur.
  bool flush_denormals = true;
  // mlock the weights the runs read (mapped_weight_bytes_read()), the arena and every
  // session-owned buffer at create; failure is an error naming RLIMIT_MEMLOCK. Weights stay
  // locked for the process's life (locks do not nest and a Model may be shared by several
  // Sessions). Converted weights shared with other Sessions stay locked until the last Session
  // that locked them is destroyed (the locks are counted).
  bool lock_memory = false;
  // Touch every page of the mapped weights the runs read at create, so the first run takes no
  // page faults (the arena and session buffers are always written at create).
  bool prefault = false;
  // Runs at create on the zeroed arena (the arena is zeroed again afterwards); warmup_stats()
  // reports the first run and the steady-state (median of the rest) latency.
  int warmup_runs = 0;
  // Default budget of run(stats) in ms (0: none); RunOptions::budget_ms overrides it per run.
  double budget_ms = 0;
  // A run over its budget returns kDeadlineExceeded ("deadline missed"; the numbers are in
  // RunStats) instead of only clearing RunStats::deadline_met. Outputs are still written.
  bool deadline_is_error = false;
  // CPU, threads == 2: run the image and the segmentation DarkNet side by side, one thread
  // each, when the model file's arena plan keeps their buffers apart (osmi-convert's default
  // plan; checked at create, see concurrent_branches()). With more threads they run one after
  // the other on all of them. Outputs are identical either way; the other ops use every thread.
  bool concurrent_branches = true;
  // CPU, optimized kernels: run the 3x3 stride-1 convolutions (most of the two DarkNets and the
  // fusions) as Winograd F(2x2, 3x3) (kernels/conv_winograd.h): 2.25x fewer multiplies, rounding
  // within a small multiple of the direct convolution's; and the 3x3 stride-2 ones with >= 64
  // input channels (DarkNet's last four downsamplings) by its stride-2 variant, 1.44x fewer.
  // Their weights are transformed at create into memory shared by the Model's Sessions, 16/9
  // (stride 2: 25/9) of their size (converted_weight_bytes()), while the file's copies stay
  // untouched. Off: the direct implicit-GEMM convolution on the file's weights.
  bool winograd_convs = true;
};

struct RunOptions {
  double budget_ms = -1;  // < 0: SessionOptions::budget_ms; 0: no budget; > 0: budget in ms
};

// Per-stage wall times of one run, in milliseconds, indexed by fb::Stage. With concurrent
// branches the two DarkNet stages overlap in time, so the stages can sum to more than total_ms.
inline constexpr int kNumStages = 7;
struct RunStats {
  double total_ms = 0;
  double stage_ms[kNumStages] = {};
  double budget_ms = 0;      // the budget this run was held to (0: none)
  bool deadline_met = true;  // total_ms <= budget_ms, or no budget
};

struct WarmupStats {
  int runs = 0;
  double first_ms = 0;   // the first run (cold caches, first page touches)
  double steady_ms = 0;  // median of runs 2..N (0 when runs < 2)
};

class Session {
 public:
  static Status create(const Model& model, const SessionOptions& options,
                       std::unique_ptr<Session>* out);
  ~Session();
  Session(const Session&) = delete;
  Session& operator=(const Session&) = delete;

  // Copies `count` floats into the named input; count must equal the input's element count and
  // every value must be finite (else kInvalidArgument naming the input).
  Status set_input(std::string_view name, const float* data, size_t count);
  // Direct views into the arena (valid until the next run); null when the name is unknown.
  float* input_data(std::string_view name, size_t* count);
  const float* output_data(std::string_view name, size_t* count) const;

  Status run(RunStats* stats = nullptr);
  Status run(const RunOptions& options, RunStats* stats = nullptr);

  size_t arena_bytes() const;
  // Session-owned memory beyond the arena (see the top of this file).
  size_t extra_scratch_bytes() const;
  size_t converted_weight_bytes() const;
  // Of those, the bytes held in common with other live Sessions of the same Model (counted once
  // in the process's memory). A snapshot: it changes as those Sessions are created or destroyed.
  size_t shared_converted_weight_bytes() const;
  // Bytes of the model file's mapped weights that this Session's runs read (alignment padding
  // between them included): what lock_memory locks and prefault touches. Weights converted at
  // create are not read again (their copies count in converted_weight_bytes()), nor a stored
  // Winograd transform the direct convolution does not use, nor weight 0 of a conv that reads
  // its stored transform; on a CUDA device, none (the device has its copy).
  size_t mapped_weight_bytes_read() const;
  int threads() const;
  bool reference_kernels() const;
  // Whether run() executes the two DarkNets side by side (SessionOptions::concurrent_branches,
  // exactly 2 threads, the CPU backend, and a plan that keeps their bytes apart).
  bool concurrent_branches() const;
  const WarmupStats& warmup_stats() const;
  Device device() const;                   // the backend's device: kCpu or kCuda
  const std::string& device_note() const;  // e.g. "auto: no CUDA device visible (...); running on the CPU"
  const Model& model() const;

 private:
  Session();
  struct Impl;
  std::unique_ptr<Impl> impl_;
};

// Human-readable name of a stage index ("darknet_img", "darknet_seg", "fusion", "language",
// "sbae", "otvp", "other"), used for JSON timing keys.
const char* stage_name(int stage);

}  // namespace osmi
