#include "osmi/container_writer.h"

#include <unistd.h>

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

// Written to a temporary file beside `path` and renamed over it: a process that has the old file
// mapped (a robot running the model) keeps reading the old inode, where truncating in place would
// make its next read fault (SIGBUS); and a failed write leaves the old file as it was.
Status write_container(const std::string& path, const uint8_t* flatbuffer, size_t fb_size,
                       const uint8_t* data, size_t data_size) {
  const std::vector<uint8_t> image = build_container(flatbuffer, fb_size, data, data_size);
  const std::string tmp = path + ".tmp" + std::to_string(::getpid());
  std::FILE* f = std::fopen(tmp.c_str(), "wb");
  if (!f) {
    return Status(StatusCode::kIoError,
                  "cannot open '" + tmp + "' for writing: " + std::strerror(errno));
  }
  const size_t written = std::fwrite(image.data(), 1, image.size(), f);
  const int write_errno = errno;
  const bool closed = std::fclose(f) == 0;
  const int close_errno = errno;
  Status st;
  if (written != image.size()) {
    st = Status(StatusCode::kIoError, "short write to '" + tmp + "': " + std::strerror(write_errno));
  } else if (!closed) {
    st = Status(StatusCode::kIoError, "cannot close '" + tmp + "': " + std::strerror(close_errno));
  } else if (std::rename(tmp.c_str(), path.c_str()) != 0) {
    st = Status(StatusCode::kIoError, "cannot rename '" + tmp + "' to '" + path + "': " + std::strerror(errno));
  }
  if (!st.ok()) std::remove(tmp.c_str());
  return st;
}

}  // namespace osmi
