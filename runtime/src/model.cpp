// Model: owns (or borrows) the verified image; builds the tensor-name index once at load.
#include "osmi/model.h"

#include <fcntl.h>
#include <sys/mman.h>
#include <sys/stat.h>
#include <unistd.h>

#include <algorithm>
#include <atomic>
#include <cerrno>
#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <new>
#include <string>
#include <unordered_map>

#include "converted_weights.h"
#include "model_checks.h"

namespace osmi {

bool is_known_text_encoder(std::string_view name) {
  for (std::string_view k : kKnownTextEncoders)
    if (k == name) return true;
  return false;
}

std::string known_text_encoders() {
  std::string out;
  for (std::string_view k : kKnownTextEncoders) out += (out.empty() ? "" : ", ") + std::string(k);
  return out;
}

struct Model::Impl {
  // Mapping owned by this model (load); null for from_buffer.
  void* mapping = nullptr;
  size_t mapping_size = 0;
  const unsigned char* image = nullptr;
  size_t image_size = 0;
  detail::ContainerView view;
  size_t arena_bytes = 0;
  // Keys view the names inside the FlatBuffer, which lives as long as the model.
  std::unordered_map<std::string_view, int> tensor_index;
  // Converted weights shared by this model's Sessions (converted_weights.h).
  detail::ConvertedWeightCache converted_weights;
  std::atomic<int> live_sessions{0};  // Sessions (and so Pipelines) created from this model

  ~Impl() {
    if (mapping) munmap(mapping, mapping_size);
  }
  Status verify(const unsigned char* image, size_t size, const LoadOptions& options);
};

Model::Model() : impl_(std::make_unique<Impl>()) {}

detail::ConvertedWeightCache& detail::converted_weight_cache(const Model& model) {
  return model.impl_->converted_weights;
}
Model::~Model() {
  const int live = impl_ ? impl_->live_sessions.load() : 0;
  if (live > 0) {
    // Every one of them holds references into this model; going on would be a use-after-free
    // at their next run or destruction (model.h: the Model must outlive its Sessions).
    std::fprintf(stderr,
                 "osmi: a Model was destroyed while %d Session(s)/Pipeline(s) created from it are alive; "
                 "destroy those first\n", live);
    std::abort();
  }
}

namespace detail {
void attach_session(const Model& model) { model.impl_->live_sessions.fetch_add(1); }
void detach_session(const Model& model) { model.impl_->live_sessions.fetch_sub(1); }
}  // namespace detail

// Function-try-blocks: an allocation failure anywhere in loading (the Model, its name index, an
// error message) becomes a Status instead of escaping the API.
Status Model::from_buffer(const void* data, size_t size, const LoadOptions& options,
                          std::unique_ptr<Model>* out) try {
  if (!data) return Status(StatusCode::kInvalidArgument, "model buffer is null");
  if (reinterpret_cast<uintptr_t>(data) % format::kDataAlignment != 0) {
    return Status(StatusCode::kInvalidArgument, "model buffer is not 64-byte aligned");
  }
  std::unique_ptr<Model> m(new Model());
  OSMI_RETURN_IF_ERROR(m->impl_->verify(static_cast<const unsigned char*>(data), size, options));
  *out = std::move(m);
  return Status::Ok();
} catch (const std::bad_alloc&) {
  return detail::out_of_memory("loading a model from memory", {}, 0);
}

Status Model::load(const std::string& path, const LoadOptions& options,
                   std::unique_ptr<Model>* out) try {
  // O_NONBLOCK: opening a FIFO for reading would otherwise wait for a writer forever; the
  // S_ISREG check below then refuses it. (No effect on a regular file's reads.)
  const int fd = ::open(path.c_str(), O_RDONLY | O_CLOEXEC | O_NONBLOCK);
  if (fd < 0) {
    return Status(StatusCode::kIoError, "cannot open '" + path + "': " + std::strerror(errno));
  }
  struct stat st;
  if (::fstat(fd, &st) != 0) {
    const int e = errno;
    ::close(fd);
    return Status(StatusCode::kIoError, "cannot stat '" + path + "': " + std::strerror(e));
  }
  if (!S_ISREG(st.st_mode)) {
    ::close(fd);
    return Status(StatusCode::kIoError, "'" + path + "' is not a regular file");
  }
  const size_t size = static_cast<size_t>(st.st_size);
  if (size < format::kHeaderSize) {
    ::close(fd);
    return Status(StatusCode::kInvalidModel,
                  "'" + path + "': file is " + std::to_string(size) +
                      " bytes, smaller than the 64-byte header");
  }
  void* map = ::mmap(nullptr, size, PROT_READ, MAP_PRIVATE, fd, 0);
  const int map_errno = errno;
  ::close(fd);  // the mapping keeps the file referenced
  if (map == MAP_FAILED) {
    return Status(StatusCode::kIoError, "cannot mmap '" + path + "': " + std::strerror(map_errno));
  }
  std::unique_ptr<Model> m;
  try {
    m.reset(new Model());
  } catch (const std::bad_alloc&) {
    ::munmap(map, size);  // not yet owned by a Model
    throw;
  }
  m->impl_->mapping = map;
  m->impl_->mapping_size = size;
  Status s = m->impl_->verify(static_cast<const unsigned char*>(map), size, options);
  if (!s.ok()) return Status(s.code(), "'" + path + "': " + s.message());
  *out = std::move(m);
  return Status::Ok();
} catch (const std::bad_alloc&) {
  return detail::out_of_memory("loading model", path, 0);
}

namespace detail {
Status out_of_memory(const char* what, std::string_view name, size_t arena_bytes) noexcept {
  try {
    std::string m = std::string("out of memory while ") + what;
    if (!name.empty()) m += " '" + std::string(name) + "'";
    if (arena_bytes) m += " (" + std::to_string(arena_bytes) + "-byte arena)";
    return Status(StatusCode::kResourceExhausted, std::move(m));
  } catch (const std::bad_alloc&) {
    return Status(StatusCode::kResourceExhausted, "out of memory");
  }
}
}  // namespace detail

Status Model::Impl::verify(const unsigned char* img, size_t size, const LoadOptions& options) {
  OSMI_RETURN_IF_ERROR(detail::check_container(img, size, options.verify_checksum, &view));
  const fb::Model& root = *view.root;
  OSMI_RETURN_IF_ERROR(detail::check_graph(root, view.header.data_size));
  OSMI_RETURN_IF_ERROR(detail::check_config(root));
  OSMI_RETURN_IF_ERROR(detail::check_winograd_weights(root, view.data));
  // A model trained with a text encoder this build lacks would embed texts wrongly; refuse it
  // here rather than at the first text.
  if (root.text_encoder() && root.text_encoder()->size() > 0 &&
      !is_known_text_encoder(root.text_encoder()->string_view()))
    return Status(StatusCode::kInvalidModel, "model needs text encoder '" + root.text_encoder()->str() +
                                                 "', this runtime knows: " + known_text_encoders());
  image = img;
  image_size = size;
  const uint64_t align = std::max<uint64_t>(root.plan()->alignment(), format::kArenaAlignment);
  arena_bytes = static_cast<size_t>(
      format::align_up(root.plan()->arena_bytes() + format::kArenaOverreadPad, align));
  const auto& tensors = *root.tensors();
  tensor_index.reserve(tensors.size());
  for (uint32_t i = 0; i < tensors.size(); ++i) {
    tensor_index.emplace(tensors.Get(i)->name()->string_view(), static_cast<int>(i));
  }
  return Status::Ok();
}

const fb::Model& Model::graph() const { return *impl_->view.root; }
const unsigned char* Model::data_section() const { return impl_->view.data; }
size_t Model::data_size() const { return static_cast<size_t>(impl_->view.header.data_size); }
size_t Model::file_size() const { return impl_->image_size; }
size_t Model::arena_bytes() const { return impl_->arena_bytes; }

std::string_view Model::text_encoder() const {
  const auto* t = impl_->view.root->text_encoder();
  return t ? t->string_view() : std::string_view();
}

int Model::find_tensor(std::string_view name) const {
  const auto it = impl_->tensor_index.find(name);
  return it == impl_->tensor_index.end() ? -1 : it->second;
}

}  // namespace osmi
