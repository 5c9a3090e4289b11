// One inference context over a loaded Model: owns (or borrows) one activation arena sized by the
// frozen memory plan, binds inputs/outputs by name and runs the op list. Session::run performs
// no heap allocation. A Session is not thread-safe; use one Session per thread (they may share a
// Model).
#pragma once
#include <cstddef>
#include <cstdint>
#include <memory>
#include <string_view>

#include "osmi/model.h"
#include "osmi/status.h"

namespace osmi {

enum class Device { kCpu = 0, kCuda = 1, kAuto = 2 };

struct SessionOptions {
  Device device = Device::kCpu;
  // Caller-provided arena (TFLite Micro style): must be 64-byte aligned and at least
  // Model::arena_bytes(); else create() fails with "need N bytes, have M". Null: Session owns one.
  void* arena = nullptr;
  size_t arena_size = 0;
  int threads = 1;
};

// Per-stage wall times of one run, in milliseconds, indexed by fb::Stage.
inline constexpr int kNumStages = 7;
struct RunStats {
  double total_ms = 0;
  double stage_ms[kNumStages] = {};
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

  size_t arena_bytes() const;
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
