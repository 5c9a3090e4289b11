// Backend seam: the graph code (Model, Session) knows nothing about how ops execute. A backend
// binds the verified op list to one arena once (prepare) and then executes it (run). The CPU
// reference backend calls the scalar kernels; a CUDA backend implements the same interface.
#pragma once
#include <memory>

#include "osmi/model.h"
#include "osmi/osmi_model_generated.h"
#include "osmi/session.h"
#include "osmi/status.h"

namespace osmi::detail {

class Backend {
 public:
  virtual ~Backend() = default;
  // Resolves every tensor index to an arena/weight pointer and every op to its kernel argument
  // struct. Called once per Session; may allocate. `arena` is 64-byte aligned and at least
  // model.arena_bytes() long, and must outlive the backend.
  virtual Status prepare(const Model& model, unsigned char* arena) = 0;
  // Executes the prepared op list in order. Performs no heap allocation. `stats` may be null.
  virtual Status run(RunStats* stats) = 0;
};

std::unique_ptr<Backend> make_cpu_reference_backend();

// The one place that maps a Device to a backend: kCpu and kAuto give the CPU reference backend;
// kCuda is kUnimplemented until a CUDA backend is compiled in (it would be added here only).
Status make_backend(Device device, std::unique_ptr<Backend>* out);

// Pointer resolution shared by every backend; indices and offsets were verified at load.
inline const float* weight_data(const Model& model, int tensor) {
  const fb::Tensor& t = *model.graph().tensors()->Get(tensor);
  return reinterpret_cast<const float*>(model.data_section() + t.offset());
}
inline float* arena_data(const Model& model, unsigned char* arena, int tensor) {
  const fb::Tensor& t = *model.graph().tensors()->Get(tensor);
  return reinterpret_cast<float*>(arena + t.offset());
}
// Op inputs may be arena tensors or Weight constants (schema).
inline const float* input_data(const Model& model, unsigned char* arena, int tensor) {
  const fb::Tensor& t = *model.graph().tensors()->Get(tensor);
  return t.kind() == fb::TensorKind::Weight ? weight_data(model, tensor)
                                            : arena_data(model, arena, tensor);
}
inline size_t element_count(const Model& model, int tensor) {
  return model.graph().tensors()->Get(tensor)->size() / sizeof(float);  // F32 only (verified)
}

}  // namespace osmi::detail
