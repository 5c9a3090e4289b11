// Persistent worker pool. One job at a time: run() publishes (fn, ctx, n), bumps a generation
// counter, and every participant (caller included) claims chunk indices from one atomic counter
// until it passes n. run() returns only after every worker has reported back for this
// generation, so no worker can still touch the job (or claim an index of the next one) after
// the caller moves on: the per-run cost is one barrier, which is what makes reuse of job fields
// and the chunk counter safe without allocation.
//
// Waiting: a worker spins (with a pause hint) for spin_us after its last job, then sleeps on a
// condition variable; the generation bump happens under the mutex, so a wake-up cannot be lost.
#include "osmi/kernels/thread_pool.h"

#include <algorithm>
#include <atomic>
#include <chrono>
#include <condition_variable>
#include <mutex>
#include <thread>
#include <vector>

#if defined(__x86_64__) || defined(__i386__)
#include <immintrin.h>
#endif
#if defined(__linux__)
#include <pthread.h>
#include <sched.h>
#endif

namespace osmi::kernels {
namespace {

inline void cpu_relax() {
#if defined(__x86_64__) || defined(__i386__)
  _mm_pause();
#elif defined(__aarch64__)
  __asm__ volatile("yield");
#endif
}

void pin_current_thread(int cpu) {
#if defined(__linux__)
  const int ncpu = static_cast<int>(std::thread::hardware_concurrency());
  if (cpu < 0 || (ncpu > 0 && cpu >= ncpu)) return;  // pinning is a hint; never fail the pool
  cpu_set_t set;
  CPU_ZERO(&set);
  CPU_SET(cpu, &set);
  pthread_setaffinity_np(pthread_self(), sizeof(set), &set);
#else
  (void)cpu;
#endif
}

}  // namespace

void set_flush_denormals() {
#if defined(__x86_64__) || defined(__i386__)
  _mm_setcsr(_mm_getcsr() | 0x8040u);  // FTZ (bit 15) | DAZ (bit 6)
#elif defined(__aarch64__)
  uint64_t fpcr;
  __asm__ volatile("mrs %0, fpcr" : "=r"(fpcr));
  fpcr |= (1ull << 24);  // FZ
  __asm__ volatile("msr fpcr, %0" : : "r"(fpcr));
#endif
}

struct ThreadPool::Impl {
  int threads = 1;
  int spin_us = 50;
  std::vector<std::thread> workers;

  // Current job; written by run() before the generation bump (release), read after (acquire).
  // run() is run_indexed() with a trampoline that drops the thread index.
  void (*fn)(void*, int, int) = nullptr;
  void* ctx = nullptr;
  int n = 0;
  alignas(64) std::atomic<int> next{0};            // next unclaimed chunk
  alignas(64) std::atomic<int> workers_done{0};    // workers finished with this generation
  alignas(64) std::atomic<uint64_t> generation{0};
  bool stop = false;  // guarded by mu
  std::mutex mu;
  std::condition_variable cv;

  void claim_chunks(int thread) {
    const int count = n;
    for (int i = next.fetch_add(1, std::memory_order_relaxed); i < count;
         i = next.fetch_add(1, std::memory_order_relaxed))
      fn(ctx, i, thread);
  }

  // Returns false when the pool is shutting down.
  bool wait_for_job(uint64_t seen) {
    const auto deadline = std::chrono::steady_clock::now() + std::chrono::microseconds(spin_us);
    for (int iter = 0;; ++iter) {
      if (generation.load(std::memory_order_acquire) != seen) return true;
      // Reading the clock every iteration would dominate a short spin; every 64 is plenty.
      if ((iter & 63) == 63 && std::chrono::steady_clock::now() >= deadline) break;
      cpu_relax();
    }
    std::unique_lock<std::mutex> lock(mu);
    cv.wait(lock, [&] { return stop || generation.load(std::memory_order_acquire) != seen; });
    return !stop;
  }

  void worker_main(int index, bool pin, int first_cpu) {
    set_flush_denormals();
    if (pin) pin_current_thread(first_cpu + index);
    uint64_t seen = 0;
    while (wait_for_job(seen)) {
      seen = generation.load(std::memory_order_acquire);
      claim_chunks(index);
      workers_done.fetch_add(1, std::memory_order_acq_rel);
    }
  }
};

ThreadPool::ThreadPool(const ThreadPoolOptions& options) : impl_(new Impl) {
  impl_->threads = std::max(1, options.threads);
  impl_->spin_us = std::max(0, options.spin_us);
  impl_->workers.reserve(impl_->threads - 1);
  for (int i = 1; i < impl_->threads; ++i)
    impl_->workers.emplace_back(
        [this, i, options] { impl_->worker_main(i, options.pin, options.first_cpu); });
}

ThreadPool::~ThreadPool() {
  {
    std::lock_guard<std::mutex> lock(impl_->mu);
    impl_->stop = true;
  }
  impl_->cv.notify_all();
  for (auto& t : impl_->workers) t.join();
}

int ThreadPool::threads() const { return impl_->threads; }

namespace {
struct PlainJob {
  void (*fn)(void*, int);
  void* ctx;
};
}  // namespace

void ThreadPool::run(int n, void (*fn)(void* ctx, int chunk), void* ctx) {
  PlainJob job{fn, ctx};
  run_indexed(
      n, [](void* c, int i, int) { static_cast<PlainJob*>(c)->fn(static_cast<PlainJob*>(c)->ctx, i); },
      &job);
}

void ThreadPool::run_indexed(int n, void (*fn)(void* ctx, int chunk, int thread), void* ctx) {
  if (n <= 0) return;
  Impl& p = *impl_;
  if (p.workers.empty() || n == 1) {
    for (int i = 0; i < n; ++i) fn(ctx, i, 0);
    return;
  }
  p.fn = fn;
  p.ctx = ctx;
  p.n = n;
  p.next.store(0, std::memory_order_relaxed);
  p.workers_done.store(0, std::memory_order_relaxed);
  {
    std::lock_guard<std::mutex> lock(p.mu);  // pairs with the predicate check in wait_for_job
    p.generation.fetch_add(1, std::memory_order_acq_rel);
  }
  p.cv.notify_all();
  p.claim_chunks(0);
  const int expected = static_cast<int>(p.workers.size());
  for (int iter = 0; p.workers_done.load(std::memory_order_acquire) != expected; ++iter) {
    // On an oversubscribed machine a descheduled worker must get the core back: yield, not spin.
    if (iter < 4096) cpu_relax();
    else std::this_thread::yield();
  }
}

}  // namespace osmi::kernels
