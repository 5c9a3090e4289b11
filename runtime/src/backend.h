// Backend seam: the graph code (Model, Session) knows nothing about how ops execute. A backend
// binds the verified op list to one arena once (prepare) and then executes it (run). The CPU
// backend (cpu_backend.cpp) calls the optimized packed kernels, or the scalar reference kernels
// when asked to (bisecting); the CUDA backend (cuda/cuda_backend.cpp, built with OSMI_CUDA=ON)
// implements the same interface on a device arena.
#pragma once
#include <cstddef>
#include <memory>
#include <string>
#include <utility>
#include <vector>

#include "osmi/model.h"
#include "osmi/osmi_model_generated.h"
#include "osmi/session.h"
#include "osmi/status.h"

namespace osmi::kernels { class ThreadPool; }

namespace osmi::detail {

struct BackendOptions {
  bool reference = false;               // scalar reference kernels instead of the packed ones
  kernels::ThreadPool* pool = nullptr;  // null: one thread (the caller's)
  bool cuda_tf32 = true;                // CUDA: TF32 tensor cores for GEMMs/convs (else FP32)
  // CPU, 2 pool threads: run the two DarkNets side by side when the file's plan allows it
  // (branch_plan.h); off, or a plan that does not allow it, runs them one after the other.
  bool concurrent_branches = true;
  // CPU, optimized mode: 3x3 stride-1 (and wide stride-2) convs on conv2d_winograd (SessionOptions::winograd_convs).
  bool winograd_convs = true;
};

class Backend {
 public:
  virtual ~Backend() = default;
  // Resolves every tensor index to an arena/weight pointer and every op to its kernel argument
  // struct. Called once per Session; may allocate. `arena` is 64-byte aligned and at least
  // model.arena_bytes() long, and must outlive the backend; so must options.pool.
  virtual Status prepare(const Model& model, unsigned char* arena, const BackendOptions& options) = 0;
  // Executes the prepared op list in order. Performs no heap allocation. `stats` may be null.
  virtual Status run(RunStats* stats) = 0;
  // Memory the backend allocated at prepare, beyond the arena: scratch the kernels need at this
  // thread count above what the file planned (bytes), and weights converted to the layout the
  // chosen kernels read (unpacked for the reference kernels, packed for a row-major file).
  virtual size_t extra_scratch_bytes() const = 0;
  virtual size_t converted_weight_bytes() const = 0;
  // Of the converted weights, the bytes other live Sessions of the same Model hold too (they
  // share one copy: converted_weights.h). A snapshot: it changes as those Sessions come and go.
  virtual size_t shared_converted_weight_bytes() const { return 0; }
  // The ranges of the mapped data section its runs read, as (offset, bytes) sorted and disjoint:
  // what lock_memory locks and prefault touches. Weights converted at prepare are read no more
  // (their copies are locked through lock_converted_weights), nor are weights no bound kernel
  // reads.
  virtual std::vector<std::pair<size_t, size_t>> mapped_weight_ranges(const Model& model) const = 0;
  // The scratch allocations as (address, bytes), for mlock (this backend's alone).
  virtual std::vector<std::pair<void*, size_t>> scratch_regions() const = 0;
  // lock_memory for the converted weights, which may be shared: counted per buffer, so one
  // Session's unlock does not unlock another's. unlock undoes exactly what lock did.
  virtual Status lock_converted_weights() { return Status::Ok(); }
  virtual void unlock_converted_weights() {}
  // Whether run() executes the two DarkNet branches side by side.
  virtual bool concurrent_branches() const { return false; }
  // The device the ops run on (kCpu or kCuda; never kAuto).
  virtual Device device() const { return Device::kCpu; }
};

std::unique_ptr<Backend> make_cpu_backend();


// The one place that maps a Device to a backend (defined in cpu_backend.cpp). kCpu: the CPU
// backend. kCuda: the CUDA backend when built (OSMI_HAVE_CUDA) and a device is visible, else an
// error ("CUDA backend not built" / "no CUDA device visible: <cudaGetErrorString>"). kAuto: CUDA
// when available, else the CPU backend. `note` (nullable) gets a line saying what was picked
// and, for kAuto, why.
Status make_backend(Device device, std::unique_ptr<Backend>* out, std::string* note = nullptr);
#ifdef OSMI_HAVE_CUDA
Status make_cuda_backend(Device device, std::unique_ptr<Backend>* out, std::string* note);
#endif

// Pointer resolution shared by every backend; indices and offsets were verified at load.
inline const float* weight_data(const Model& model, int tensor) {
  const fb::Tensor& t = *model.graph().tensors()->Get(tensor);
  return reinterpret_cast<const float*>(model.data_section() + t.offset());
}
inline float* arena_data(const Model& model, unsigned char* arena, int tensor) {
  const fb::Tensor& t = *model.graph().tensors()->Get(tensor);
  return reinterpret_cast<float*>(arena + t.offset());
}
// Op inputs may be arena tensors or Weight constants (schema; always row-major, verified).
inline const float* input_data(const Model& model, unsigned char* arena, int tensor) {
  const fb::Tensor& t = *model.graph().tensors()->Get(tensor);
  return t.kind() == fb::TensorKind::Weight ? weight_data(model, tensor)
                                            : arena_data(model, arena, tensor);
}
// Logical element count (product of the shape), also for packed weights.
inline size_t element_count(const Model& model, int tensor) {
  size_t n = 1;
  for (int64_t d : *model.graph().tensors()->Get(tensor)->shape()) n *= static_cast<size_t>(d);
  return n;
}

}  // namespace osmi::detail
