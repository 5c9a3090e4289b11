// Session: one arena (owned or borrowed) + one ThreadPool (threads > 1) + one prepared backend
// over a shared, verified Model; real-time options (budget, warm-up, mlock, pre-fault, pinning).
#include "osmi/session.h"

#include <sys/mman.h>

#include <algorithm>
#include <atomic>
#include <chrono>
#include <cmath>
#include <cstring>
#include <new>
#include <string>
#include <system_error>
#include <vector>

#if defined(__x86_64__) || defined(__i386__)
#include <xmmintrin.h>
#endif

#include "backend.h"
#include "memory_lock.h"
#include "model_checks.h"
#include "osmi/format.h"
#include "osmi/kernels/thread_pool.h"

namespace osmi {
namespace {

// FTZ/DAZ on the calling thread for the scope of one run; the previous mode is restored.
class DenormalScope {
 public:
  explicit DenormalScope(bool on) : on_(on) {
    if (!on_) return;
#if defined(__x86_64__) || defined(__i386__)
    saved_ = _mm_getcsr();
    _mm_setcsr(saved_ | 0x8040u);  // FTZ (bit 15) | DAZ (bit 6)
#elif defined(__aarch64__)
    uint64_t fpcr;
    __asm__ volatile("mrs %0, fpcr" : "=r"(fpcr));
    saved_ = fpcr;
    __asm__ volatile("msr fpcr, %0" ::"r"(fpcr | (uint64_t{1} << 24)));  // FZ
#endif
  }
  ~DenormalScope() {
    if (!on_) return;
#if defined(__x86_64__) || defined(__i386__)
    _mm_setcsr(static_cast<unsigned>(saved_));
#elif defined(__aarch64__)
    __asm__ volatile("msr fpcr, %0" ::"r"(saved_));
#endif
  }
  DenormalScope(const DenormalScope&) = delete;
  DenormalScope& operator=(const DenormalScope&) = delete;

 private:
  bool on_;
  uint64_t saved_ = 0;
};

}  // namespace

struct Session::Impl {
  const Model* model = nullptr;
  bool attached = false;             // counted in the model's users (detach_session in ~Impl)
  std::atomic<bool> running{false};  // a run() is in progress (Session::run refuses a second)
  unsigned char* arena = nullptr;
  size_t arena_size = 0;
  size_t arena_alignment = 0;
  size_t owned_alignment = 0;  // what an arena this session allocated was aligned to
  bool owns_arena = false;
  bool locked_arena = false;
  SessionOptions options;
  std::unique_ptr<kernels::ThreadPool> pool;
  std::unique_ptr<detail::Backend> backend;
  WarmupStats warmup;
  std::string device_note;  // make_backend's line on which device runs the ops
  std::vector<std::pair<size_t, size_t>> weight_ranges;  // mapped weights the runs read

  ~Impl() {
    // Unlock what this session locked and will free (weights stay locked: see session.h).
    if (backend && options.lock_memory) {
      for (const auto& r : backend->scratch_regions()) detail::unlock_region(r.first, r.second);
      backend->unlock_converted_weights();  // counted: other Sessions' locks on shared ones stay
    }
    backend.reset();
    pool.reset();
    if (locked_arena) detail::unlock_region(arena, arena_size);
    if (owns_arena) ::operator delete(arena, std::align_val_t(owned_alignment));
    if (attached) detail::detach_session(*model);  // last: the backend above used the model
  }
  // Tensor index of `name` if it is an arena tensor of `kind`, else -1.
  int find(std::string_view name, fb::TensorKind kind) const {
    const int idx = model->find_tensor(name);
    if (idx < 0 || model->graph().tensors()->Get(idx)->kind() != kind) return -1;
    return idx;
  }
};

Session::Session() : impl_(std::make_unique<Impl>()) {}
Session::~Session() = default;

// Function-try-block: an allocation failure (session state, backend buffers, pool threads) or a
// thread that cannot be started becomes a Status; everything built so far is freed by unwinding.
Status Session::create(const Model& model, const SessionOptions& options,
                       std::unique_ptr<Session>* out) try {
  if (options.threads < 1) {
    return Status(StatusCode::kInvalidArgument,
                  "threads must be >= 1, got " + std::to_string(options.threads));
  }
  if (options.spin_us < 0) {
    return Status(StatusCode::kInvalidArgument,
                  "spin_us must be >= 0, got " + std::to_string(options.spin_us));
  }
  if (options.first_cpu < 0) {
    return Status(StatusCode::kInvalidArgument,
                  "first_cpu must be >= 0, got " + std::to_string(options.first_cpu));
  }
  if (options.warmup_runs < 0) {
    return Status(StatusCode::kInvalidArgument,
                  "warmup_runs must be >= 0, got " + std::to_string(options.warmup_runs));
  }
  if (!(options.budget_ms >= 0) || !std::isfinite(options.budget_ms)) {
    return Status(StatusCode::kInvalidArgument, "budget_ms must be a finite number >= 0");
  }
  if (options.arena_size && !options.arena)
    return Status(StatusCode::kInvalidArgument, "arena_size is set but arena is null (give both, or neither)");
  if (options.cuda_precision != CudaPrecision::kTf32 && options.cuda_precision != CudaPrecision::kFp32)
    return Status(StatusCode::kInvalidArgument, "cuda_precision " + std::to_string(int(options.cuda_precision)) +
                                                    " is not a CudaPrecision");
  if (options.reference_kernels && options.threads > 1) {
    return Status(StatusCode::kInvalidArgument,
                  "reference_kernels are single-threaded; use threads = 1 (got " +
                      std::to_string(options.threads) + ")");
  }
  std::unique_ptr<Session> s(new Session());
  Impl& impl = *s->impl_;
  impl.options = options;
  OSMI_RETURN_IF_ERROR(detail::make_backend(options.device, &impl.backend, &impl.device_note));
  impl.model = &model;
  detail::attach_session(model);
  impl.attached = true;
  const size_t need = model.arena_bytes();
  impl.arena_alignment =
      std::max<size_t>(format::kArenaAlignment, model.graph().plan()->alignment());
  if (options.arena) {
    if (reinterpret_cast<uintptr_t>(options.arena) % impl.arena_alignment != 0) {
      return Status(StatusCode::kInvalidArgument,
                    "caller arena is not " + std::to_string(impl.arena_alignment) +
                        "-byte aligned");
    }
    if (options.arena_size < need) {
      return Status(StatusCode::kResourceExhausted, "need " + std::to_string(need) +
                                                        " bytes, have " +
                                                        std::to_string(options.arena_size));
    }
    impl.arena = static_cast<unsigned char*>(options.arena);
    impl.arena_size = options.arena_size;
  } else {
    // An arena of 2 MiB or more is 2 MiB-aligned and advised for transparent huge pages (THP
    // in "madvise" mode, Debian's default, backs only advised regions). The kernels walk
    // activations with row strides of KiBs to hundreds of KiBs (a convolution's output rows
    // are oh*ow floats apart), so with 4 KiB pages each micro-kernel call met a new page per
    // row: 1-7% on the DarkNet convs, side by side. Advice only: without THP nothing changes.
    constexpr size_t kHugePage = size_t(2) << 20;
    const bool huge = need >= kHugePage;
    impl.owned_alignment = huge ? std::max(impl.arena_alignment, kHugePage) : impl.arena_alignment;
    impl.arena = static_cast<unsigned char*>(
        ::operator new(need, std::align_val_t(impl.owned_alignment), std::nothrow));
    if (!impl.arena) {
      return Status(StatusCode::kResourceExhausted,
                    "cannot allocate the " + std::to_string(need) + "-byte arena");
    }
    impl.owns_arena = true;
    impl.arena_size = need;
#if defined(MADV_HUGEPAGE)
    if (huge) (void)::madvise(impl.arena, need, MADV_HUGEPAGE);
#endif
  }
  // Defined contents: unset inputs read as zeros and the over-read pad is never garbage. This
  // also touches (pre-faults) every arena page.
  std::memset(impl.arena, 0, need);
  if (options.threads > 1) {
    kernels::ThreadPoolOptions po;
    po.threads = options.threads;
    po.spin_us = options.spin_us;
    po.pin = options.pin_threads;
    po.first_cpu = options.first_cpu;
    impl.pool = std::make_unique<kernels::ThreadPool>(po);
  }
  detail::BackendOptions bo;
  bo.reference = options.reference_kernels;
  bo.pool = impl.pool.get();
  bo.cuda_tf32 = options.cuda_precision == CudaPrecision::kTf32;
  bo.concurrent_branches = options.concurrent_branches;
  bo.winograd_convs = options.winograd_convs;
  OSMI_RETURN_IF_ERROR(impl.backend->prepare(model, impl.arena, bo));

  // Only the mapped weights the runs read are touched and locked: not those converted at create
  // (their copies are locked below), not a stored Winograd transform the direct convolution
  // does not read, nor weight 0 of a conv that reads its stored transform, nothing on a device.
  impl.weight_ranges = impl.backend->mapped_weight_ranges(model);
  if (options.prefault) {
    // One read per page of those weights (the backend's own buffers were written).
    const unsigned char* w = model.data_section();
    unsigned sum = 0;
    for (const auto& [off, bytes] : impl.weight_ranges) {
      for (size_t i = 0; i < bytes; i += 4096) sum += w[off + i];
      sum += w[off + bytes - 1];
    }
    volatile unsigned sink = sum;
    (void)sink;
  }
  if (options.lock_memory) {
    for (const auto& [off, bytes] : impl.weight_ranges)
      OSMI_RETURN_IF_ERROR(detail::lock_region(model.data_section() + off, bytes, "weights"));
    OSMI_RETURN_IF_ERROR(detail::lock_region(impl.arena, impl.arena_size, "arena"));
    impl.locked_arena = true;
    for (const auto& r : impl.backend->scratch_regions()) {
      OSMI_RETURN_IF_ERROR(detail::lock_region(r.first, r.second, "session buffers"));
    }
    OSMI_RETURN_IF_ERROR(impl.backend->lock_converted_weights());
  }
  if (options.warmup_runs > 0) {
    std::vector<double> ms;
    for (int i = 0; i < options.warmup_runs; ++i) {
      RunStats rs;
      RunOptions ro;
      ro.budget_ms = 0;
      OSMI_RETURN_IF_ERROR(s->run(ro, &rs));
      ms.push_back(rs.total_ms);
    }
    impl.warmup.runs = options.warmup_runs;
    impl.warmup.first_ms = ms[0];
    if (ms.size() >= 2) {
      std::vector<double> rest(ms.begin() + 1, ms.end());
      std::sort(rest.begin(), rest.end());
      const size_t n = rest.size();
      impl.warmup.steady_ms = n % 2 ? rest[n / 2] : 0.5 * (rest[n / 2 - 1] + rest[n / 2]);
    }
    std::memset(impl.arena, 0, need);  // back to "unset inputs read as zeros"
  }
  *out = std::move(s);
  return Status::Ok();
} catch (const std::bad_alloc&) {
  return detail::out_of_memory("creating a session", {}, model.arena_bytes());
} catch (const std::system_error& e) {
  return Status(StatusCode::kResourceExhausted,
                std::string("cannot start the session's worker threads: ") + e.what());
}

Status Session::set_input(std::string_view name, const float* data, size_t count) {
  const int idx = impl_->find(name, fb::TensorKind::Input);
  if (idx < 0) {
    return Status(StatusCode::kInvalidArgument, "'" + std::string(name) + "' is not a model input");
  }
  const size_t want = detail::element_count(*impl_->model, idx);
  if (count != want) {
    return Status(StatusCode::kInvalidArgument,
                  "input '" + std::string(name) + "' expects " + std::to_string(want) +
                      " floats, got " + std::to_string(count));
  }
  if (!data) return Status(StatusCode::kInvalidArgument, "input '" + std::string(name) + "' data is null");
  for (size_t i = 0; i < count; ++i) {
    if (!std::isfinite(data[i])) {
      return Status(StatusCode::kInvalidArgument,
                    "input '" + std::string(name) + "' has " +
                        (std::isnan(data[i]) ? "NaN" : "Inf") + " at index " + std::to_string(i));
    }
  }
  std::memcpy(detail::arena_data(*impl_->model, impl_->arena, idx), data, count * sizeof(float));
  return Status::Ok();
}

float* Session::input_data(std::string_view name, size_t* count) {
  const int idx = impl_->find(name, fb::TensorKind::Input);
  if (idx < 0) return nullptr;
  if (count) *count = detail::element_count(*impl_->model, idx);
  return detail::arena_data(*impl_->model, impl_->arena, idx);
}

const float* Session::output_data(std::string_view name, size_t* count) const {
  const int idx = impl_->find(name, fb::TensorKind::Output);
  if (idx < 0) return nullptr;
  if (count) *count = detail::element_count(*impl_->model, idx);
  return detail::arena_data(*impl_->model, impl_->arena, idx);
}

Status Session::run(RunStats* stats) { return run(RunOptions{}, stats); }

Status Session::run(const RunOptions& options, RunStats* stats) {
  if (std::isnan(options.budget_ms) || std::isinf(options.budget_ms))
    return Status(StatusCode::kInvalidArgument, "RunOptions::budget_ms must be finite");
  // A Session is single-threaded (session.h): a second run() meanwhile would share the arena and
  // return a mix of two runs. Refuse it instead. (Uncontended: one exchange per run.)
  if (impl_->running.exchange(true, std::memory_order_acquire))
    return Status(StatusCode::kInvalidArgument,
                  "Session::run called while another run of this Session is in progress (one Session per thread)");
  struct Release {
    std::atomic<bool>& flag;
    ~Release() { flag.store(false, std::memory_order_release); }
  } release{impl_->running};
  const double budget = options.budget_ms < 0 ? impl_->options.budget_ms : options.budget_ms;
  if (!stats && budget <= 0) {
    DenormalScope ftz(impl_->options.flush_denormals);
    return impl_->backend->run(nullptr);
  }
  RunStats local;
  RunStats* rs = stats ? stats : &local;
  {
    DenormalScope ftz(impl_->options.flush_denormals);
    Status st = impl_->backend->run(rs);
    if (!st.ok()) return st;
  }
  rs->budget_ms = budget > 0 ? budget : 0;
  rs->deadline_met = budget <= 0 || rs->total_ms <= budget;
  if (!rs->deadline_met && impl_->options.deadline_is_error) {
    // 15 characters: fits the std::string small buffer, so even a miss allocates nothing.
    return Status(StatusCode::kDeadlineExceeded, "deadline missed");
  }
  return Status::Ok();
}

size_t Session::arena_bytes() const { return impl_->arena_size; }
size_t Session::extra_scratch_bytes() const { return impl_->backend->extra_scratch_bytes(); }
size_t Session::converted_weight_bytes() const { return impl_->backend->converted_weight_bytes(); }
size_t Session::mapped_weight_bytes_read() const {
  size_t b = 0;
  for (const auto& r : impl_->weight_ranges) b += r.second;
  return b;
}
size_t Session::shared_converted_weight_bytes() const {
  return impl_->backend->shared_converted_weight_bytes();
}
int Session::threads() const { return impl_->options.threads; }
bool Session::reference_kernels() const { return impl_->options.reference_kernels; }
const WarmupStats& Session::warmup_stats() const { return impl_->warmup; }
const Model& Session::model() const { return *impl_->model; }
Device Session::device() const { return impl_->backend->device(); }
bool Session::concurrent_branches() const { return impl_->backend->concurrent_branches(); }
const std::string& Session::device_note() const { return impl_->device_note; }

const char* stage_name(int stage) {
  static constexpr const char* kNames[kNumStages] = {
      "darknet_img", "darknet_seg", "fusion", "language", "sbae", "otvp", "other"};
  return stage >= 0 && stage < kNumStages ? kNames[stage] : "unknown";
}

}  // namespace osmi
