#include "osmi/container_writer.h"

#include <cerrno>
#include <cstdio>
#include <cstring>

#include "osmi/format.h"

namespace osmi {

std::vector<uint8_t> build_container(const uint8_t* flatbuffer, size_t fb_size,
                                     const uint8_t* data, size_t data_size) {
  using namespace format;
  const uint64_t data_offset = align_up(kHeaderSize + fb_size, kDataAlignment);
  const uint64_t file_size = data_offset + data_size;

  FileHeader h{};
  std::memcpy(h.magic, kMagic, sizeof(kMagic));
  h.container_version = kContainerVersion;
  h.header_size = static_cast<uint32_t>(kHeaderSize);
  h.flatbuffer_offset = kHeaderSize;
  h.flatbuffer_size = fb_size;
  h.data_offset = data_offset;
  h.data_size = data_size;
  h.file_size = file_size;
  h.checksum = 0;

  // value-initialised: padding between the FlatBuffer and the data section is zero
  std::vector<uint8_t> image(file_size);
  std::memcpy(image.data(), &h, sizeof(h));
  if (fb_size) std::memcpy(image.data() + kHeaderSize, flatbuffer, fb_size);
  if (data_size) std::memcpy(image.data() + data_offset, data, data_size);
  const uint64_t sum = container_checksum(image.data(), image.size());
  std::memcpy(image.data() + kChecksumFieldOffset, &sum, sizeof(sum));
  return image;
}

Status write_container(const std::string& path, const uint8_t* flatbuffer, size_t fb_size,
                       const uint8_t* data, size_t data_size) {
  const std::vector<uint8_t> image = build_container(flatbuffer, fb_size, data, data_size);
  std::FILE* f = std::fopen(path.c_str(), "wb");
  if (!f) {
    return Status(StatusCode::kIoError,
                  "cannot open '" + path + "' for writing: " + std::strerror(errno));
  }
  const size_t written = std::fwrite(image.data(), 1, image.size(), f);
  const int write_errno = errno;
  const bool closed = std::fclose(f) == 0;
  if (written != image.size()) {
    return Status(StatusCode::kIoError,
                  "short write to '" + path + "': " + std::strerror(write_errno));
  }
  if (!closed) {
    return Status(StatusCode::kIoError, "cannot close '" + path + "': " + std::strerror(errno));
  }
  return Status::Ok();
}

}  // namespace osmi
