// ThreadPool::run allocates nothing: its own binary because it replaces the global operator new.
// Allocations are counted on every thread (workers included) during 1000 runs.
#include <gtest/gtest.h>

#include <atomic>
#include <cstdlib>
#include <new>

#include "osmi/kernels/thread_pool.h"

namespace {
std::atomic<bool> g_counting{false};
std::atomic<long> g_allocations{0};
}  // namespace

#pragma GCC diagnostic push
#pragma GCC diagnostic ignored "-Wmismatched-new-delete"
void* operator new(size_t n) {
  if (g_counting) ++g_allocations;
  if (void* p = std::malloc(n ? n : 1)) return p;
  throw std::bad_alloc();
}
void* operator new[](size_t n) { return operator new(n); }
void operator delete(void* p) noexcept { std::free(p); }
void operator delete[](void* p) noexcept { std::free(p); }
void operator delete(void* p, size_t) noexcept { std::free(p); }
void operator delete[](void* p, size_t) noexcept { std::free(p); }
#pragma GCC diagnostic pop

namespace k = osmi::kernels;

TEST(ThreadPoolAlloc, RunAllocatesNothing) {
  for (int threads : {1, 2, 3}) {
    for (int spin : {0, 50}) {
      k::ThreadPool pool({threads, spin});
      std::atomic<long> sum{0};
      pool.parallel_for(8, [&](int i) { sum += i; });  // warm-up: threads started
      g_allocations = 0;
      g_counting = true;
      for (int rep = 0; rep < 1000; ++rep) pool.parallel_for(8, [&](int i) { sum += i; });
      g_counting = false;
      EXPECT_EQ(g_allocations.load(), 0) << "threads " << threads << " spin " << spin;
      EXPECT_EQ(sum.load(), 1001L * 28);
    }
  }
}

TEST(ThreadPoolAlloc, CounterSeesAllocations) {
  // The counter itself works (otherwise the test above could not fail).
  g_allocations = 0;
  g_counting = true;
  int* p = new int(3);
  g_counting = false;
  delete p;
  EXPECT_EQ(g_allocations.load(), 1);
}
