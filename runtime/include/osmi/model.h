// A loaded, fully verified .osmi model. Immutable after load and shareable between sessions
// (and threads): weights are used in place from the read-only mapping.
//
// Lifetime: the Model must outlive every Session and Pipeline created from it (they read its
// weights and plan in place). Destroying it while one is alive is a programming error that ~Model
// reports on stderr and stops the process for (abort), instead of leaving dangling references.
// The mapped file must not change while the model is loaded: truncating it makes later reads
// fault (SIGBUS). osmi-convert writes a new file and renames it over the old path, so converting
// again to the path a running robot has loaded is safe: the robot keeps the old file.
#pragma once
#include <cstddef>
#include <cstdint>
#include <memory>
#include <string>
#include <string_view>

#include "osmi/status.h"

namespace osmi {
namespace fb { struct Model; }
class Model;
namespace detail {
class ConvertedWeightCache;  // runtime-internal: weights Sessions convert, shared among them
ConvertedWeightCache& converted_weight_cache(const Model& model);
// Session::create / ~Session count the live Sessions of a model (see ~Model).
void attach_session(const Model& model);
void detach_session(const Model& model);
}  // namespace detail

// Text encoders this runtime implements (text_embedder.h), by the name a model records in its
// `text_encoder` field: the one list the converter and the loader check names against.
inline constexpr std::string_view kKnownTextEncoders[] = {"osmi-hash-v1"};
bool is_known_text_encoder(std::string_view name);
std::string known_text_encoders();  // the names, comma-separated, for error messages

struct LoadOptions {
  // Verify the whole-file XXH64 checksum (reads every byte once). Skip only for a file that was
  // verified before and cannot have changed.
  bool verify_checksum = true;
};

class Model {
 public:
  // mmaps `path`, checks header, checksum, FlatBuffers verifier and the semantic checks
  // (offsets/sizes inside file and arena, op arity and shapes, def-before-use, plan overlaps).
  static Status load(const std::string& path, const LoadOptions& options,
                     std::unique_ptr<Model>* out);
  // Same checks on a caller-owned image (must stay alive and 64-byte aligned).
  static Status from_buffer(const void* data, size_t size, const LoadOptions& options,
                            std::unique_ptr<Model>* out);
  ~Model();
  Model(const Model&) = delete;
  Model& operator=(const Model&) = delete;

  const fb::Model& graph() const;           // the verified FlatBuffer root
  const unsigned char* data_section() const;  // weights, 64-byte aligned
  size_t data_size() const;
  size_t file_size() const;
  // Bytes a Session needs for its arena (plan + overread pad), rounded to the alignment.
  size_t arena_bytes() const;
  int find_tensor(std::string_view name) const;  // -1 when absent
  // The offline text encoder the model was trained with (one of kKnownTextEncoders; load refuses
  // any other name), or empty when the model has none and needs h_llp/h_vci vectors.
  std::string_view text_encoder() const;

 private:
  Model();
  friend detail::ConvertedWeightCache& detail::converted_weight_cache(const Model& model);
  friend void detail::attach_session(const Model& model);
  friend void detail::detach_session(const Model& model);
  struct Impl;
  std::unique_ptr<Impl> impl_;
};

}  // namespace osmi
