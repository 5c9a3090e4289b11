// mlock with the runtime's one error message, shared by the Session (weights, arena, scratch) and
// the converted-weight buffers that several Sessions of one Model hold together.
#pragma once

#include <cstddef>

#include "osmi/status.h"

namespace osmi::detail {

// Locks [p, p + bytes) into RAM; kResourceExhausted naming `what`, the size, errno and the fix
// (RLIMIT_MEMLOCK or no lock_memory) when the kernel refuses. Zero bytes is a no-op.
Status lock_region(const void* p, size_t bytes, const char* what);

}  // namespace osmi::detail
