#include "memory_lock.h"

#include <sys/mman.h>

#include <cerrno>
#include <cstring>
#include <string>

namespace osmi::detail {

Status lock_region(const void* p, size_t bytes, const char* what) {
  if (bytes == 0) return Status::Ok();
  if (::mlock(p, bytes) != 0) {
    const int err = errno;
    return Status(StatusCode::kResourceExhausted,
                  std::string("mlock of the ") + what + " (" + std::to_string(bytes) +
                      " bytes) failed: " + std::strerror(err) +
                      "; raise RLIMIT_MEMLOCK (ulimit -l) or create the session without lock_memory");
  }
  return Status::Ok();
}

void unlock_region(const void* p, size_t bytes) {
  if (bytes != 0) (void)::munlock(p, bytes);
}

}  // namespace osmi::detail
