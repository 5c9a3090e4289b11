// Container-level checks. Order matters: each field is only used after the checks it depends on
// (e.g. flatbuffer_offset is range-checked before anything is read through it).
#include <cstdio>
#include <cstring>
#include <string>

#include "model_checks.h"

namespace osmi::detail {
namespace {

Status invalid(std::string msg) { return Status(StatusCode::kInvalidModel, std::move(msg)); }

// a + b without wrap-around; false when it would overflow.
bool add_ok(uint64_t a, uint64_t b, uint64_t* sum) { return !__builtin_add_overflow(a, b, sum); }

// The FlatBuffers verifier bounds: depth 64 is far beyond this schema's nesting (Model > Op >
// options), and the table budget allows ~100k ops/tensors while stopping pathological inputs.
constexpr flatbuffers::uoffset_t kMaxDepth = 64;
constexpr flatbuffers::uoffset_t kMaxTables = 1u << 20;

}  // namespace

Status check_container(const unsigned char* image, size_t size, bool verify_checksum,
                       ContainerView* out) {
  using namespace format;
  if (size < kHeaderSize) {
    return invalid("file is " + std::to_string(size) + " bytes, smaller than the " +
                   std::to_string(kHeaderSize) + "-byte header");
  }
  FileHeader h;
  std::memcpy(&h, image, sizeof(h));
  if (std::memcmp(h.magic, kMagic, sizeof(kMagic)) != 0) {
    return invalid("bad magic: not an .osmi model file");
  }
  if (h.container_version != kContainerVersion) {
    return invalid("container version " + std::to_string(h.container_version) +
                   " is not supported (this runtime reads version " +
                   std::to_string(kContainerVersion) + ")");
  }
  if (h.header_size != kHeaderSize) {
    return invalid("header_size is " + std::to_string(h.header_size) + ", expected " +
                   std::to_string(kHeaderSize));
  }
  if (h.file_size != size) {
    return invalid(h.file_size > size
                       ? "file is truncated: header says " + std::to_string(h.file_size) +
                             " bytes, file has " + std::to_string(size)
                       : "file has " + std::to_string(size - h.file_size) +
                             " trailing bytes after the " + std::to_string(h.file_size) +
                             " the header declares");
  }
  uint64_t fb_end = 0;
  if (h.flatbuffer_offset < kHeaderSize || h.flatbuffer_offset % 8 != 0 ||
      !add_ok(h.flatbuffer_offset, h.flatbuffer_size, &fb_end) || fb_end > size) {
    return invalid("flatbuffer range [" + std::to_string(h.flatbuffer_offset) + ", +" +
                   std::to_string(h.flatbuffer_size) + ") is not inside the " +
                   std::to_string(size) + "-byte file after the header");
  }
  if (h.data_offset % kDataAlignment != 0) {
    return invalid("data_offset " + std::to_string(h.data_offset) + " is not a multiple of " +
                   std::to_string(kDataAlignment));
  }
  if (h.data_offset < fb_end) {
    return invalid("data_offset " + std::to_string(h.data_offset) +
                   " overlaps the flatbuffer, which ends at " + std::to_string(fb_end));
  }
  uint64_t data_end = 0;
  if (!add_ok(h.data_offset, h.data_size, &data_end) || data_end != h.file_size) {
    return invalid("data section [" + std::to_string(h.data_offset) + ", +" +
                   std::to_string(h.data_size) + ") does not end at file_size " +
                   std::to_string(h.file_size));
  }
  if (verify_checksum) {
    const uint64_t actual = container_checksum(image, size);
    if (actual != h.checksum) {
      char buf[128];
      std::snprintf(buf, sizeof(buf), "checksum mismatch: header 0x%016llx, file 0x%016llx",
                    static_cast<unsigned long long>(h.checksum),
                    static_cast<unsigned long long>(actual));
      return invalid(buf);
    }
  }
  if (h.flatbuffer_size >= FLATBUFFERS_MAX_BUFFER_SIZE) {  // the verifier asserts on larger
    return invalid("flatbuffer_size " + std::to_string(h.flatbuffer_size) +
                   " exceeds the FlatBuffers limit of 2 GiB");
  }
  const unsigned char* fb = image + h.flatbuffer_offset;
  if (h.flatbuffer_size < 8 || !fb::ModelBufferHasIdentifier(fb)) {
    return invalid("flatbuffer lacks the \"OSMI\" file identifier");
  }
  flatbuffers::Verifier verifier(fb, h.flatbuffer_size, kMaxDepth, kMaxTables);
  if (!fb::VerifyModelBuffer(verifier)) {
    return invalid("flatbuffer failed the FlatBuffers verifier (corrupt or not this schema)");
  }
  const fb::Model* root = fb::GetModel(fb);
  if (root->schema_version() > kSchemaVersion) {
    return invalid("model schema version " + std::to_string(root->schema_version()) +
                   " is newer than this runtime's " + std::to_string(kSchemaVersion));
  }
  if (root->schema_version() != kSchemaVersion) {
    return invalid("model schema version " + std::to_string(root->schema_version()) +
                   " is not supported (this runtime reads " + std::to_string(kSchemaVersion) +
                   ")");
  }
  out->header = h;
  out->root = root;
  out->data = image + h.data_offset;
  return Status::Ok();
}

}  // namespace osmi::detail
