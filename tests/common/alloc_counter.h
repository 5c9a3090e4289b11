// Heap-allocation counting for the "no allocation" tests: linking alloc_counter.cpp (CMake object
// library osmi_test_alloc_counter) replaces the global operator new/delete of that test binary.
// While g_counting is true every operator new (any form, any thread) increments g_allocations.
//
// Failure injection (issue 8, allocation-failure tests): while g_counting is true and g_fail_at
// is k > 0, the allocation that makes g_allocations equal to k fails as if the heap were full
// (the throwing forms throw std::bad_alloc, the nothrow forms return null); the others succeed.
// g_live_blocks counts blocks handed out minus blocks freed, always (not only while counting),
// so a scenario that leaves it changed leaked (or freed something it did not own). Only operator
// new/delete are replaced (malloc is not), so this also works under ASan/TSan, which own malloc.
#pragma once
#include <atomic>

namespace osmi::test {
extern std::atomic<bool> g_counting;
extern std::atomic<long> g_allocations;
extern std::atomic<long> g_fail_at;
extern std::atomic<long> g_live_blocks;

}  // namespace osmi::test
