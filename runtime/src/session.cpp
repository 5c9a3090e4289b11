// Session: one arena (owned or borrowed) + one prepared backend over a shared, verified Model.
#include "osmi/session.h"

#include <algorithm>
#include <cmath>
#include <cstring>
#include <new>
#include <string>

#include "backend.h"
#include "model_checks.h"
#include "osmi/format.h"

namespace osmi {

struct Session::Impl {
  const Model* model = nullptr;
  unsigned char* arena = nullptr;
  size_t arena_size = 0;
  size_t arena_alignment = 0;
  bool owns_arena = false;
  std::unique_ptr<detail::Backend> backend;

  ~Impl() {
    backend.reset();
    if (owns_arena) ::operator delete(arena, std::align_val_t(arena_alignment));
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

Status Session::create(const Model& model, const SessionOptions& options,
                       std::unique_ptr<Session>* out) {
  if (options.threads < 1) {
    return Status(StatusCode::kInvalidArgument,
                  "threads must be >= 1, got " + std::to_string(options.threads));
  }
  // threads > 1 is accepted: the reference backend is single-threaded and ignores it.
  std::unique_ptr<Session> s(new Session());
  Impl& impl = *s->impl_;
  OSMI_RETURN_IF_ERROR(detail::make_backend(options.device, &impl.backend));
  impl.model = &model;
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
    impl.arena = static_cast<unsigned char*>(
        ::operator new(need, std::align_val_t(impl.arena_alignment), std::nothrow));
    if (!impl.arena) {
      return Status(StatusCode::kResourceExhausted,
                    "cannot allocate the " + std::to_string(need) + "-byte arena");
    }
    impl.owns_arena = true;
    impl.arena_size = need;
  }
  // Defined contents: unset inputs read as zeros and the over-read pad is never garbage.
  std::memset(impl.arena, 0, need);
  Status st = impl.backend->prepare(model, impl.arena);
  if (!st.ok()) return st;
  *out = std::move(s);
  return Status::Ok();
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

Status Session::run(RunStats* stats) { return impl_->backend->run(stats); }

size_t Session::arena_bytes() const { return impl_->arena_size; }
const Model& Session::model() const { return *impl_->model; }

const char* stage_name(int stage) {
  static constexpr const char* kNames[kNumStages] = {
      "darknet_img", "darknet_seg", "fusion", "language", "sbae", "otvp", "other"};
  return stage >= 0 && stage < kNumStages ? kNames[stage] : "unknown";
}

}  // namespace osmi
