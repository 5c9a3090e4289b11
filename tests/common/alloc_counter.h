// Heap-allocation counting for the "no allocation" tests: linking alloc_counter.cpp (CMake object
// library osmi_test_alloc_counter) replaces the global operator new/delete of that test binary.
// While g_counting is true every operator new (any form, any thread) increments g_allocations.
#pragma once
#include <atomic>

namespace osmi::test {
extern std::atomic<bool> g_counting;
extern std::atomic<long> g_allocations;
}  // namespace osmi::test
