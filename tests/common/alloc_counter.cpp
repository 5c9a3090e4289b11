#include "alloc_counter.h"

#include <cstddef>
#include <cstdlib>
#include <new>

namespace osmi::test {
std::atomic<bool> g_counting{false};
std::atomic<long> g_allocations{0};
std::atomic<long> g_fail_at{0};
std::atomic<long> g_live_blocks{0};
}  // namespace osmi::test

namespace {
void* counted(size_t n, size_t align) {
  if (osmi::test::g_counting) {
    const long k = ++osmi::test::g_allocations;
    if (k == osmi::test::g_fail_at.load()) return nullptr;  // injected failure
  }
  void* p = nullptr;
  if (align <= alignof(std::max_align_t)) {
    p = std::malloc(n ? n : 1);
  } else if (posix_memalign(&p, align, n ? n : 1) != 0) {
    p = nullptr;
  }
  if (p) ++osmi::test::g_live_blocks;
  return p;
}
void release(void* p) {
  if (!p) return;
  --osmi::test::g_live_blocks;
  std::free(p);
}
void* or_throw(void* p) {
  if (!p) throw std::bad_alloc();
  return p;
}
}  // namespace

#pragma GCC diagnostic push
#pragma GCC diagnostic ignored "-Wmismatched-new-delete"
void* operator new(size_t n) { return or_throw(counted(n, 0)); }
void* operator new[](size_t n) { return or_throw(counted(n, 0)); }
void* operator new(size_t n, const std::nothrow_t&) noexcept { return counted(n, 0); }
void* operator new[](size_t n, const std::nothrow_t&) noexcept { return counted(n, 0); }
void* operator new(size_t n, std::align_val_t a) { return or_throw(counted(n, size_t(a))); }
void* operator new[](size_t n, std::align_val_t a) { return or_throw(counted(n, size_t(a))); }
void* operator new(size_t n, std::align_val_t a, const std::nothrow_t&) noexcept { return counted(n, size_t(a)); }
void* operator new[](size_t n, std::align_val_t a, const std::nothrow_t&) noexcept { return counted(n, size_t(a)); }
void operator delete(void* p) noexcept { release(p); }
void operator delete[](void* p) noexcept { release(p); }
void operator delete(void* p, size_t) noexcept { release(p); }
void operator delete[](void* p, size_t) noexcept { release(p); }
void operator delete(void* p, std::align_val_t) noexcept { release(p); }
void operator delete[](void* p, std::align_val_t) noexcept { release(p); }
void operator delete(void* p, size_t, std::align_val_t) noexcept { release(p); }
void operator delete[](void* p, size_t, std::align_val_t) noexcept { release(p); }
#pragma GCC diagnostic pop
