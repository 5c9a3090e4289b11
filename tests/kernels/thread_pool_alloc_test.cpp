// ThreadPool::run, gemm_packed and conv2d_packed allocate nothing: its own binary because it
// replaces the global operator new. Allocations are counted on every thread (workers included).
#include <gtest/gtest.h>

#include "alloc_counter.h"

#include <atomic>
#include <cstdlib>
#include <new>

#include <vector>

#include "osmi/kernels/conv.h"
#include "osmi/kernels/gemm.h"
#include "osmi/kernels/thread_pool.h"

using osmi::test::g_allocations;
using osmi::test::g_counting;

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

TEST(ThreadPoolAlloc, GemmAndConvAllocateNothing) {
  k::ThreadPool pool({2, 50});
  const int m = 30, n = 70, kk = 300;
  std::vector<float> x(m * kk, 0.5f), w(k::packed_weight_floats(n, kk), 0.25f), y(m * n);
  std::vector<float> gs(k::gemm_packed_scratch_floats(m, kk, 2));
  const k::Conv2dShape s{8, 19, 21, 20, 3, 2};
  std::vector<float> cx(8 * 19 * 21, 1.0f), cw(k::conv_weight_floats(s), 0.1f);
  std::vector<float> cy(20 * s.out_h() * s.out_w()), cs(k::conv2d_scratch_floats(s, 2));
  k::GemmEpilogue ep;
  g_allocations = 0;
  g_counting = true;
  for (int rep = 0; rep < 20; ++rep) {
    k::gemm_packed(m, n, kk, x.data(), kk, w.data(), y.data(), n, ep, &pool);
    k::gemm_packed(m, n, kk, x.data(), kk, w.data(), y.data(), n, ep, &pool, gs.data());
    k::conv2d_packed(s, cx.data(), cw.data(), nullptr, nullptr, k::Act::LeakyReLU, 0.1f, cy.data(),
                     cs.data(), &pool);
  }
  g_counting = false;
  EXPECT_EQ(g_allocations.load(), 0);
}
