// ThreadPool: every chunk runs exactly once for many (n, threads) pairs, repeated runs reuse the
// same workers, FTZ/DAZ is active on workers, and a chunked reduction whose per-chunk order is
// fixed gives bit-identical results for 1, 2 and 3 threads.
#include <gtest/gtest.h>

#include <algorithm>
#include <atomic>
#include <chrono>
#include <mutex>
#include <cmath>
#include <cstring>
#include <thread>
#include <vector>

#include "osmi/kernels/thread_pool.h"

namespace k = osmi::kernels;

TEST(ThreadPool, EveryChunkRunsExactlyOnce) {
  for (int threads : {1, 2, 3, 4, 7}) {
    k::ThreadPool pool({threads, 20});
    EXPECT_EQ(pool.threads(), threads);
    for (int n : {0, 1, 2, 3, 5, 16, 17, 100, 1000}) {
      for (int rep = 0; rep < 20; ++rep) {
        std::vector<std::atomic<int>> hits(n);
        for (auto& h : hits) h = 0;
        pool.parallel_for(n, [&](int i) { hits[i].fetch_add(1); });
        for (int i = 0; i < n; ++i)
          ASSERT_EQ(hits[i].load(), 1) << "threads " << threads << " n " << n << " chunk " << i;
      }
    }
  }
}

TEST(ThreadPool, WorkersActuallyParticipate) {
  // With slow chunks and 3 threads, more than one OS thread must have run chunks (the pool is
  // not secretly serial). Chunks sleep so that the caller cannot finish them all alone.
  k::ThreadPool pool({3, 1000});
  std::mutex mu;
  std::vector<std::thread::id> ids;
  pool.parallel_for(12, [&](int) {
    std::this_thread::sleep_for(std::chrono::milliseconds(5));
    std::lock_guard<std::mutex> lock(mu);
    ids.push_back(std::this_thread::get_id());
  });
  std::sort(ids.begin(), ids.end());
  const auto distinct = std::unique(ids.begin(), ids.end()) - ids.begin();
  EXPECT_GE(distinct, 2);
}

TEST(ThreadPool, SurvivesSleepingWorkers) {
  // spin_us = 0: workers go to the condition variable between runs; no wake-up may be lost.
  k::ThreadPool pool({3, 0});
  std::atomic<long> sum{0};
  for (int rep = 0; rep < 2000; ++rep) pool.parallel_for(4, [&](int i) { sum += i + 1; });
  EXPECT_EQ(sum.load(), 2000L * 10);
}

TEST(ThreadPool, WorkersFlushDenormals) {
  k::ThreadPool pool({2, 1000});
  std::atomic<int> flushed{0}, ran{0};
  volatile float tiny = 1e-39f;  // subnormal
  pool.parallel_for(64, [&](int) {
    // Under DAZ the subnormal input reads as 0; under FTZ the product underflows to 0.
    const float r = tiny * 1.0f;
    ++ran;
    if (r == 0.0f) ++flushed;
    std::this_thread::sleep_for(std::chrono::microseconds(200));
  });
  // The caller's MXCSR is not touched by the pool, so only the worker's chunks must be flushed.
  EXPECT_EQ(ran.load(), 64);
  EXPECT_GT(flushed.load(), 0);
}

TEST(ThreadPool, ChunkedReductionIsIdenticalForAnyThreadCount) {
  // Each chunk sums a fixed slice in a fixed order; partials are combined in chunk order. The
  // result must be bit-identical for 1, 2 and 3 threads (which thread runs a chunk is irrelevant).
  const int n = 100003, chunks = 37;
  std::vector<float> x(n);
  for (int i = 0; i < n; ++i) x[i] = std::sin(0.37f * i) * (1.0f + i % 13);
  float results[3];
  for (int t = 1; t <= 3; ++t) {
    k::ThreadPool pool({t, 20});
    std::vector<float> partial(chunks);
    pool.parallel_for(chunks, [&](int c) {
      const int lo = static_cast<int>(static_cast<long>(n) * c / chunks);
      const int hi = static_cast<int>(static_cast<long>(n) * (c + 1) / chunks);
      float s = 0;
      for (int i = lo; i < hi; ++i) s += x[i];
      partial[c] = s;
    });
    float total = 0;
    for (float p : partial) total += p;
    results[t - 1] = total;
  }
  EXPECT_EQ(std::memcmp(&results[0], &results[1], sizeof(float)), 0);
  EXPECT_EQ(std::memcmp(&results[0], &results[2], sizeof(float)), 0);
}

TEST(ThreadPool, PinningIsHarmless) {
  k::ThreadPool pool({2, 20, true, 0});
  std::atomic<int> s{0};
  pool.parallel_for(10, [&](int i) { s += i; });
  EXPECT_EQ(s.load(), 45);
}

TEST(ThreadPool, ParallelForTakesLvalueAndConstCallables) {
  k::ThreadPool pool({2, 20});
  std::atomic<int> s{0};
  auto add = [&](int i) { s += i; };
  pool.parallel_for(10, add);  // lvalue
  const auto add_const = [&](int i) { s += 2 * i; };
  pool.parallel_for(10, add_const);  // const lvalue
  EXPECT_EQ(s.load(), 45 * 3);
}

TEST(ThreadPool, RunIndexedGivesEachThreadItsOwnIndex) {
  // A thread index is never used by two chunks at the same time, and stays in [0, threads).
  for (int threads : {1, 2, 3}) {
    k::ThreadPool pool({threads, 20});
    std::vector<std::atomic<int>> busy(threads);
    for (auto& b : busy) b = 0;
    struct Ctx {
      std::vector<std::atomic<int>>* busy;
      int threads;
      std::atomic<int> bad{0}, ran{0};
    } ctx{&busy, threads};
    pool.run_indexed(
        200,
        [](void* c, int, int t) {
          auto& x = *static_cast<Ctx*>(c);
          if (t < 0 || t >= x.threads) {
            ++x.bad;
            return;
          }
          if ((*x.busy)[t].exchange(1) != 0) ++x.bad;
          std::this_thread::sleep_for(std::chrono::microseconds(20));
          (*x.busy)[t] = 0;
          ++x.ran;
        },
        &ctx);
    EXPECT_EQ(ctx.bad.load(), 0);
    EXPECT_EQ(ctx.ran.load(), 200);
  }
}

TEST(ThreadPool, MoreChunksThanOneJobWordHolds) {
  // run() splits n beyond 2^20 - 1 chunks into consecutive jobs; every index still runs once.
  k::ThreadPool pool({2, 20});
  const int n = (1 << 20) + 77;
  std::atomic<long long> sum{0};
  std::atomic<int> count{0};
  pool.parallel_for(n, [&](int i) {
    sum += i;
    ++count;
  });
  EXPECT_EQ(count.load(), n);
  EXPECT_EQ(sum.load(), static_cast<long long>(n) * (n - 1) / 2);
}
