#include "alloc_counter.h"

#include <cstddef>
#include <cstdlib>
#include <new>

namespace osmi::test {
std::atomic<bool> g_counting{false};
std::atomic<long> g_allocations{0};
}  // namespace osmi::test

namespace {
void* counted(size_t n, size_t align) {
  if (osmi::test::g_counting) ++osmi::test::g_allocations;
  void* p = nullptr;
  if (align <= alignof(std::max_align_t)) return std::malloc(n ? n : 1);
  return posix_memalign(&p, align, n ? n : 1) == 0 ? p : nullptr;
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
void operator delete(void* p) noexcept { std::free(p); }
void operator delete[](void* p) noexcept { std::free(p); }
void operator delete(void* p, size_t) noexcept { std::free(p); }
void operator delete[](void* p, size_t) noexcept { std::free(p); }
void operator delete(void* p, std::align_val_t) noexcept { std::free(p); }
void operator delete[](void* p, std::align_val_t) noexcept { std::free(p); }
void operator delete(void* p, size_t, std::align_val_t) noexcept { std::free(p); }
void operator delete[](void* p, size_t, std::align_val_t) noexcept { std::free(p); }
#pragma GCC diagnostic pop
