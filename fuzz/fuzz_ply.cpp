// libFuzzer: the PLY point-cloud reader (--points). It reads files via mmap, so each input is
// written to an in-memory file (memfd) and read back through /proc/self/fd.
#include <sys/mman.h>
#include <unistd.h>

#include <string>

#include "io/ply.h"

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  static int fd = memfd_create("osmi_fuzz_ply", 0);
  if (fd < 0) return 0;
  if (ftruncate(fd, 0) != 0 || pwrite(fd, data, size, 0) != static_cast<ssize_t>(size)) return 0;
  const std::string path = "/proc/self/fd/" + std::to_string(fd);
  const double cam[3] = {0.1, 0.2, 0.3};
  osmi::io::PlyNearest near;
  (void)osmi::io::read_ply_nearest(path, cam, 3, 2, &near);
  return 0;
}
