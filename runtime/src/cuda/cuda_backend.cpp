// CUDA backend (issue 9). prepare() uploads the mapped data section once, as stored (the kernels
// read the packed layouts in place), allocates one device arena of model.arena_bytes() addressed
// with the converter's frozen offsets plus one scratch buffer for the expanded composite ops,
// binds the plan (cuda_plan.h), page-locks the host arena's input/output pages and captures the
// whole run into a CUDA graph: input copies, every op's kernels with a timing event at each
// stage boundary, output copies. run() is one cudaGraphLaunch and one stream synchronisation:
// no allocation, no per-op host work.
#include <unistd.h>

#include <algorithm>
#include <chrono>
#include <memory>
#include <cstring>
#include <string>
#include <vector>

#include <cuda_runtime_api.h>

#include "backend.h"
#include "cuda/cuda_plan.h"
#include "cuda/device_kernels.h"
#include "model_checks.h"

namespace osmi::detail {
namespace {

using namespace osmi::cuda;

Status cuda_error(cudaError_t err, const std::string& what) {
  return Status(StatusCode::kInternal, "CUDA error in " + what + ": " + cudaGetErrorString(err));
}
#define OSMI_CUDA_TRY(call, what)                              \
  do {                                                         \
    const cudaError_t osmi_cuda_err_ = (call);                 \
    if (osmi_cuda_err_ != cudaSuccess) return cuda_error(osmi_cuda_err_, what); \
  } while (0)

class CudaBackend final : public Backend {
 public:
  ~CudaBackend() override { release(); }
  Status prepare(const Model& model, unsigned char* arena, const BackendOptions& options) override;
  Status run(RunStats* stats) override;
  size_t extra_scratch_bytes() const override { return plan_.scratch_bytes; }
  size_t converted_weight_bytes() const override { return 0; }  // weights used as stored
  // Device memory is not host memory: nothing for mlock or pre-faulting.
  std::vector<std::pair<void*, size_t>> scratch_regions() const override { return {}; }
  // The device holds its own copy; the host's mapped weights are read only by the upload.
  std::vector<std::pair<size_t, size_t>> mapped_weight_ranges(const Model&) const override { return {}; }
  Device device() const override { return Device::kCuda; }

 private:
  Status enqueue_all();
  // External: captured as an event-record node of the graph (a plain cudaEventRecord during
  // capture only orders streams), so each replay timestamps the stage boundaries.
  cudaError_t record(cudaEvent_t e) { return cudaEventRecordWithFlags(e, stream_, cudaEventRecordExternal); }
  Status enqueue(const Step& s);
  void release();

  const Model* model_ = nullptr;
  unsigned char* host_arena_ = nullptr;
  bool tf32_ = true;
  Plan plan_;
  std::vector<StageMark> marks_;
  void* d_weights_ = nullptr;
  void* d_arena_ = nullptr;
  void* d_scratch_ = nullptr;
  cudaStream_t stream_ = nullptr;
  cudaGraph_t graph_ = nullptr;
  cudaGraphExec_t exec_ = nullptr;
  std::vector<cudaEvent_t> events_;  // marks_.size() + 1
  std::vector<void*> registered_;    // host pages page-locked with cudaHostRegister
};

void CudaBackend::release() {
  if (exec_) cudaGraphExecDestroy(exec_);
  if (graph_) cudaGraphDestroy(graph_);
  for (cudaEvent_t e : events_) cudaEventDestroy(e);
  for (void* p : registered_) cudaHostUnregister(p);
  if (stream_) cudaStreamDestroy(stream_);
  if (d_scratch_) cudaFree(d_scratch_);
  if (d_arena_) cudaFree(d_arena_);
  if (d_weights_) cudaFree(d_weights_);
  exec_ = nullptr; graph_ = nullptr; stream_ = nullptr;
  d_scratch_ = d_arena_ = d_weights_ = nullptr;
  events_.clear();
  registered_.clear();
}

Status CudaBackend::enqueue(const Step& s) {
  const auto name = [&] {
    const fb::Op& op = *model_->graph().ops()->Get(s.op);
    return "op '" + (op.name() ? op.name()->str() : std::to_string(s.op)) + "'";
  };
  cudaError_t err = cudaSuccess;
  if (const auto* g = std::get_if<GemmStep>(&s.args)) err = launch_gemm(*g, tf32_, stream_);
  else if (const auto* c = std::get_if<Copy2DStep>(&s.args))
    err = cudaMemcpy2DAsync(c->dst, c->dpitch, c->src, c->spitch, c->width, c->height,
                            cudaMemcpyDeviceToDevice, stream_);
  else if (const auto* a = std::get_if<AvgPoolStep>(&s.args)) err = launch_avgpool(*a, stream_);
  else if (const auto* t = std::get_if<ToTokensStep>(&s.args)) err = launch_to_tokens(*t, stream_);
  else if (const auto* l = std::get_if<LayerNormStep>(&s.args)) err = launch_layernorm(*l, stream_);
  else if (const auto* gn = std::get_if<GroupNormStep>(&s.args)) err = launch_groupnorm(*gn, stream_);
  else if (const auto* at = std::get_if<AttentionStep>(&s.args)) err = launch_attention(*at, stream_);
  else if (const auto* p = std::get_if<PosEncStep>(&s.args)) err = launch_posenc(*p, stream_);
  else if (const auto* sg = std::get_if<SigmoidStep>(&s.args)) err = launch_sigmoid(*sg, stream_);
  else if (const auto* mx = std::get_if<MaxStep>(&s.args)) err = launch_max(*mx, stream_);
  else if (const auto* f = std::get_if<FillStep>(&s.args)) err = launch_fill(*f, stream_);
  else if (const auto* sk = std::get_if<SinkhornStep>(&s.args)) err = launch_sinkhorn(*sk, stream_);
  if (err != cudaSuccess) return cuda_error(err, name());
  return Status::Ok();
}

Status CudaBackend::enqueue_all() {
  unsigned char* d_arena = static_cast<unsigned char*>(d_arena_);
  for (const IoCopy& c : plan_.inputs)
    OSMI_CUDA_TRY(cudaMemcpyAsync(d_arena + c.offset, host_arena_ + c.offset, c.bytes,
                                  cudaMemcpyHostToDevice, stream_), "input copy");
  size_t mark = 0;
  for (size_t i = 0; i < plan_.steps.size(); ++i) {
    if (mark < marks_.size() && marks_[mark].first_step == i)
      OSMI_CUDA_TRY(record(events_[mark++]), "stage event");
    OSMI_RETURN_IF_ERROR(enqueue(plan_.steps[i]));
  }
  if (!events_.empty()) OSMI_CUDA_TRY(record(events_.back()), "stage event");
  for (const IoCopy& c : plan_.outputs)
    OSMI_CUDA_TRY(cudaMemcpyAsync(host_arena_ + c.offset, d_arena + c.offset, c.bytes,
                                  cudaMemcpyDeviceToHost, stream_), "output copy");
  return Status::Ok();
}

Status CudaBackend::prepare(const Model& model, unsigned char* arena, const BackendOptions& options) {
  if (options.reference) {
    return Status(StatusCode::kInvalidArgument,
                  "reference_kernels run on the CPU backend only; use device cpu to bisect");
  }
  release();
  model_ = &model;
  host_arena_ = arena;
  tf32_ = options.cuda_tf32;
  OSMI_CUDA_TRY(cudaStreamCreateWithFlags(&stream_, cudaStreamNonBlocking), "cudaStreamCreate");
  // Bind once against null bases (offsets only, nothing is dereferenced) to learn the scratch
  // and the data-section prefix the steps read, then allocate and bind for real.
  OSMI_RETURN_IF_ERROR(build_plan(model, Bases{}, &plan_));
  const size_t scratch_bytes = plan_.scratch_bytes, weight_bytes = plan_.weight_bytes;
  if (weight_bytes > model.data_size())
    return Status(StatusCode::kInternal, "CUDA plan reads weights past the data section");
  // Weights: that prefix of the data section, exactly as stored in the file, uploaded once.
  OSMI_CUDA_TRY(cudaMalloc(&d_weights_, std::max<size_t>(weight_bytes, 1)), "cudaMalloc (weights)");
  OSMI_CUDA_TRY(cudaMemcpy(d_weights_, model.data_section(), weight_bytes, cudaMemcpyHostToDevice),
                "weight upload");
  OSMI_CUDA_TRY(cudaMalloc(&d_arena_, model.arena_bytes()), "cudaMalloc (arena)");
  OSMI_CUDA_TRY(cudaMemset(d_arena_, 0, model.arena_bytes()), "cudaMemset (arena)");
  Bases bases{reinterpret_cast<uintptr_t>(d_arena_), reinterpret_cast<uintptr_t>(d_weights_), 0};
  if (scratch_bytes) {
    OSMI_CUDA_TRY(cudaMalloc(&d_scratch_, scratch_bytes), "cudaMalloc (scratch)");
    OSMI_CUDA_TRY(cudaMemset(d_scratch_, 0, scratch_bytes), "cudaMemset (scratch)");
    bases.scratch = reinterpret_cast<uintptr_t>(d_scratch_);
  }
  OSMI_RETURN_IF_ERROR(build_plan(model, bases, &plan_));
  if (plan_.scratch_bytes != scratch_bytes || plan_.weight_bytes != weight_bytes)
    return Status(StatusCode::kInternal, "CUDA plan changed between bindings");
  // Pinned I/O: page-lock the host arena's input and output pages (the graph's copies must
  // read pinned memory). A page that another session already registered is pinned already.
  std::vector<IoCopy> io = plan_.inputs;
  io.insert(io.end(), plan_.outputs.begin(), plan_.outputs.end());
  const long page = ::sysconf(_SC_PAGESIZE);
  for (const auto& r : pinned_page_ranges(reinterpret_cast<uintptr_t>(arena), io,
                                          page > 0 ? static_cast<size_t>(page) : 4096)) {
    void* p = reinterpret_cast<void*>(r.first);
    const cudaError_t err = cudaHostRegister(p, r.second, cudaHostRegisterDefault);
    if (err == cudaSuccess) registered_.push_back(p);
    else if (err == cudaErrorHostMemoryAlreadyRegistered) (void)cudaGetLastError();
    else return cuda_error(err, "cudaHostRegister (input/output pages)");
  }
  marks_ = stage_marks(plan_);
  events_.assign(marks_.empty() ? 0 : marks_.size() + 1, nullptr);
  for (cudaEvent_t& e : events_) OSMI_CUDA_TRY(cudaEventCreate(&e), "cudaEventCreate");
  // Capture once; every run replays the instantiated graph.
  OSMI_CUDA_TRY(cudaStreamBeginCapture(stream_, cudaStreamCaptureModeThreadLocal), "graph capture");
  const Status enq = enqueue_all();
  const cudaError_t end = cudaStreamEndCapture(stream_, &graph_);
  if (!enq.ok()) return enq;
  OSMI_CUDA_TRY(end, "graph capture");
  OSMI_CUDA_TRY(cudaGraphInstantiate(&exec_, graph_, 0), "cudaGraphInstantiate");
  OSMI_CUDA_TRY(cudaGraphUpload(exec_, stream_), "cudaGraphUpload");
  OSMI_CUDA_TRY(cudaStreamSynchronize(stream_), "prepare");
  return Status::Ok();
}

Status CudaBackend::run(RunStats* stats) {
  using Clock = std::chrono::steady_clock;
  const Clock::time_point start = Clock::now();
  OSMI_CUDA_TRY(cudaGraphLaunch(exec_, stream_), "cudaGraphLaunch");
  OSMI_CUDA_TRY(cudaStreamSynchronize(stream_), "run");
  if (!stats) return Status::Ok();
  stats->total_ms = std::chrono::duration<double, std::milli>(Clock::now() - start).count();
  for (double& t : stats->stage_ms) t = 0;
  // Device time per stage from the graph's events; the copies and the launch overhead are in
  // total_ms only.
  for (size_t i = 0; i < marks_.size(); ++i) {
    float ms = 0;
    OSMI_CUDA_TRY(cudaEventElapsedTime(&ms, events_[i], events_[i + 1]), "stage timing");
    const int stage = marks_[i].stage;
    if (stage >= 0 && stage < kNumStages) stats->stage_ms[stage] += ms;
  }
  return Status::Ok();
}

}  // namespace

Status make_cuda_backend(Device device, std::unique_ptr<Backend>* out, std::string* note) {
  int count = 0;
  const cudaError_t err = cudaGetDeviceCount(&count);
  if (err != cudaSuccess || count == 0) {
    const std::string why = err != cudaSuccess ? cudaGetErrorString(err) : "cudaGetDeviceCount found 0 devices";
    (void)cudaGetLastError();  // clear the sticky error state
    if (device == Device::kAuto) {
      *out = make_cpu_backend();
      if (note) *note = "auto: no CUDA device visible (" + why + "); running on the CPU";
      return Status::Ok();
    }
    return Status(StatusCode::kUnimplemented, "no CUDA device visible: " + why);
  }
  int dev = 0;
  cudaDeviceProp prop{};
  if (cudaGetDevice(&dev) == cudaSuccess && cudaGetDeviceProperties(&prop, dev) == cudaSuccess && note) {
    *note = std::string(device == Device::kAuto ? "auto: " : "") + "CUDA device " +
            std::to_string(dev) + " (" + prop.name + ", sm_" + std::to_string(prop.major) +
            std::to_string(prop.minor) + ")";
  }
  *out = std::make_unique<CudaBackend>();
  return Status::Ok();
}

}  // namespace osmi::detail
