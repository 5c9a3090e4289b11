#include "osmi/container_writer.h"

#include <sys/stat.h>
#include <unistd.h>

#include <cerrno>
#include <cstdio>
#include <cstdlib>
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

namespace {

// The process umask without changing it (umask(2) can only be read by setting it, which would race
// with other threads creating files): Linux reports it in /proc/self/status since 4.7.
mode_t current_umask() {
  mode_t mask = 022;
  if (std::FILE* f = std::fopen("/proc/self/status", "r")) {
    char line[256];
    while (std::fgets(line, sizeof(line), f)) {
      unsigned int m = 0;
      if (std::sscanf(line, "Umask: %o", &m) == 1) {
        mask = static_cast<mode_t>(m);
        break;
      }
    }
    std::fclose(f);
  }
  return mask;
}

}  // namespace

// Written to a temporary file beside `path` and renamed over it: a process that has the old file
// mapped (a robot running the model) keeps reading the old inode, where truncating in place would
// make its next read fault (SIGBUS); a failed or interrupted write leaves the old file as it was
// (the data is fsynced before the rename). A symlink at `path` is followed, so the link stays and
// its target is replaced; the new file gets the old one's permission bits, else 0644 under the
// umask, like a file fopen creates.
Status write_container(const std::string& path, const uint8_t* flatbuffer, size_t fb_size,
                       const uint8_t* data, size_t data_size) {
  const std::vector<uint8_t> image = build_container(flatbuffer, fb_size, data, data_size);
  std::string target = path;
  struct stat st_path;
  if (::lstat(path.c_str(), &st_path) == 0 && S_ISLNK(st_path.st_mode)) {
    if (char* real = ::realpath(path.c_str(), nullptr)) {
      target = real;
      std::free(real);
    }
  }
  mode_t mode;
  struct stat st_old;
  if (::stat(target.c_str(), &st_old) == 0) {
    mode = st_old.st_mode & 07777;
  } else {
    mode = 0666 & ~current_umask();
  }
  std::string tmp = target + ".XXXXXX";
  const int fd = ::mkstemp(tmp.data());
  if (fd < 0) {
    return Status(StatusCode::kIoError, "cannot write '" + path + "': cannot create a temporary file beside it (" +
                                            std::strerror(errno) + ")");
  }
  Status st;
  size_t done = 0;
  while (done < image.size()) {
    const ssize_t n = ::write(fd, image.data() + done, image.size() - done);
    if (n < 0 && errno == EINTR) continue;
    if (n <= 0) {
      st = Status(StatusCode::kIoError, "short write to '" + path + "' (temporary " + tmp + "): " + std::strerror(errno));
      break;
    }
    done += static_cast<size_t>(n);
  }
  if (st.ok() && ::fchmod(fd, mode) != 0)
    st = Status(StatusCode::kIoError, "cannot set the mode of '" + path + "': " + std::strerror(errno));
  if (st.ok() && ::fsync(fd) != 0)
    st = Status(StatusCode::kIoError, "cannot sync '" + path + "': " + std::strerror(errno));
  if (::close(fd) != 0 && st.ok())
    st = Status(StatusCode::kIoError, "cannot close '" + path + "': " + std::strerror(errno));
  if (st.ok() && std::rename(tmp.c_str(), target.c_str()) != 0)
    st = Status(StatusCode::kIoError, "cannot write '" + path + "': rename from " + tmp + " failed: " + std::strerror(errno));
  if (!st.ok()) std::remove(tmp.c_str());
  return st;
}

}  // namespace osmi
