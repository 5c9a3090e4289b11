// mlock with the runtime's one error message (and its munlock), shared by the Session (weights,
// arena, scratch) and the converted-weight buffers that several Sessions of one Model hold
// together.
#pragma once

#include <cstddef>

#include "osmi/status.h"

namespace osmi::detail {

// Locks [p, p + bytes) into RAM; kResourceExhausted naming `what`, the size, errno and the fix
// (RLIMIT_MEMLOCK or no lock_memory) when the kernel refuses. Zero bytes is a no-op.
Status lock_region(const void* p, size_t bytes, const char* what);

// Undoes lock_region on memory about to be freed. Locks do not nest, so one call unlocks however
// many lock_region calls covered the range. Zero bytes is a no-op; munlock can fail only for
// an unmapped range, which a caller freeing its own live allocation never passes, so there is no
// error to return.
void unlock_region(const void* p, size_t bytes);

}  // namespace osmi::detail
