// Persistent worker pool. One job at a time: run() publishes (fn, ctx) and a job word holding
// (generation, chunk count, next chunk); every participant (caller included) claims chunks by
// CAS on that word and counts them complete. run() returns when all chunks are complete, not
// when all workers have checked in, so a sleeping or descheduled worker never delays a job
// that the others already finished (see the job-word comment for why that is still safe).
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
#elif defined(__arm__) && defined(__ARM_FP)
  uint32_t fpscr;  // 32-bit ARM: FPSCR.FZ (bit 24); NEON arithmetic always flushes
  __asm__ volatile("vmrs %0, fpscr" : "=r"(fpscr));
  fpscr |= (1u << 24);
  __asm__ volatile("vmsr fpscr, %0" : : "r"(fpscr));
#endif
}

// The job word packs (generation : 24 | chunk count : 20 | next chunk : 20). A chunk is claimed
// by a CAS on the whole word, so a worker that wakes late, after its job finished and maybe a
// new one started, can never claim an index of the wrong job: its CAS sees another generation.
// fn/ctx are read only after a successful claim, and run() cannot return (and the next run()
// cannot overwrite them) before that claimed chunk is counted complete.
constexpr int kIndexBits = 20, kCountBits = 20;
constexpr uint64_t kIndexMask = (1ull << kIndexBits) - 1;
constexpr uint64_t kCountMask = (1ull << kCountBits) - 1;
constexpr int kMaxChunksPerJob = static_cast<int>(kIndexMask);

inline uint32_t word_gen(uint64_t w) { return static_cast<uint32_t>(w >> (kIndexBits + kCountBits)); }
inline uint32_t word_count(uint64_t w) { return static_cast<uint32_t>((w >> kIndexBits) & kCountMask); }
inline uint32_t word_index(uint64_t w) { return static_cast<uint32_t>(w & kIndexMask); }
inline uint64_t make_word(uint32_t gen, uint32_t count) {
  return (uint64_t(gen & 0xFFFFFFu) << (kIndexBits + kCountBits)) | (uint64_t(count) << kIndexBits);
}

struct ThreadPool::Impl {
  int threads = 1;
  int spin_us = 50;
  std::vector<std::thread> workers;

  // Current job; written by run() before the job word is published (release).
  void (*fn)(void*, int, int) = nullptr;
  void* ctx = nullptr;
  alignas(64) std::atomic<uint64_t> work{0};
  alignas(64) std::atomic<int> completed{0};  // chunks of the current job finished
  uint32_t gen = 0;                           // caller-side generation counter
  std::atomic<bool> stop{false};
  std::mutex mu;
  std::condition_variable cv;

  // Claims the next chunk of generation g, or returns -1 when there is none.
  int claim(uint32_t g) {
    uint64_t v = work.load(std::memory_order_acquire);
    for (;;) {
      if (word_gen(v) != (g & 0xFFFFFFu) || word_index(v) >= word_count(v)) return -1;
      if (work.compare_exchange_weak(v, v + 1, std::memory_order_acq_rel, std::memory_order_acquire))
        return static_cast<int>(word_index(v));
    }
  }

  void run_claims(uint32_t g, int thread) {
    for (int i = claim(g); i >= 0; i = claim(g)) {
      fn(ctx, i, thread);
      completed.fetch_add(1, std::memory_order_release);
    }
  }

  // Waits until the job word shows a generation other than `seen`; false on shutdown.
  bool wait_for_job(uint32_t seen) {
    const auto deadline = std::chrono::steady_clock::now() + std::chrono::microseconds(spin_us);
    for (int iter = 0;; ++iter) {
      if (stop.load(std::memory_order_acquire)) return false;
      if (word_gen(work.load(std::memory_order_acquire)) != seen) return true;
      // Reading the clock every iteration would dominate a short spin; every 64 is plenty.
      if ((iter & 63) == 63 && std::chrono::steady_clock::now() >= deadline) break;
      cpu_relax();
    }
    std::unique_lock<std::mutex> lock(mu);
    cv.wait(lock, [&] {
      return stop.load(std::memory_order_acquire) ||
             word_gen(work.load(std::memory_order_acquire)) != seen;
    });
    return !stop.load(std::memory_order_acquire);
  }

  void worker_main(int index, bool pin, int first_cpu) {
    set_flush_denormals();
    if (pin) pin_current_thread(first_cpu + index);
    uint32_t seen = 0;
    while (wait_for_job(seen)) {
      seen = word_gen(work.load(std::memory_order_acquire));
      run_claims(seen, index);
    }
  }

  void run_job(int n, void (*f)(void*, int, int), void* c) {
    fn = f;
    ctx = c;
    completed.store(0, std::memory_order_relaxed);
    gen = (gen + 1) & 0xFFFFFFu;
    {
      std::lock_guard<std::mutex> lock(mu);  // pairs with the predicate check in wait_for_job
      work.store(make_word(gen, static_cast<uint32_t>(n)), std::memory_order_release);
    }
    cv.notify_all();
    run_claims(gen, 0);
    // Only chunks are waited for, never idle workers: one that is asleep or descheduled (a
    // shared machine) costs nothing once the others have done its share.
    for (int iter = 0; completed.load(std::memory_order_acquire) != n; ++iter) {
      if (iter < 4096) cpu_relax();
      else std::this_thread::yield();
    }
  }
};

ThreadPool::ThreadPool(const ThreadPoolOptions& options) : impl_(new Impl) {
  impl_->threads = std::max(1, options.threads);
  impl_->spin_us = std::max(0, options.spin_us);
  impl_->workers.reserve(impl_->threads - 1);
  try {
    for (int i = 1; i < impl_->threads; ++i)
      impl_->workers.emplace_back(
          [this, i, options] { impl_->worker_main(i, options.pin, options.first_cpu); });
  } catch (...) {
    // A worker that failed to start (std::system_error, bad_alloc) must not leave the ones already
    // running joinable: destroying a joinable std::thread calls std::terminate.
    stop_and_join();
    throw;
  }
}

void ThreadPool::stop_and_join() {
  {
    std::lock_guard<std::mutex> lock(impl_->mu);
    impl_->stop.store(true, std::memory_order_release);
  }
  impl_->cv.notify_all();
  for (auto& t : impl_->workers) t.join();
  impl_->workers.clear();
}

ThreadPool::~ThreadPool() { stop_and_join(); }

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
  if (n <= kMaxChunksPerJob) {
    p.run_job(n, fn, ctx);
    return;
  }
  // More chunks than the job word can count: consecutive jobs over slices of the range.
  struct Slice {
    void (*fn)(void*, int, int);
    void* ctx;
    int base;
  } slice{fn, ctx, 0};
  for (; slice.base < n; slice.base += kMaxChunksPerJob)
    p.run_job(std::min(kMaxChunksPerJob, n - slice.base),
              [](void* c, int i, int t) {
                auto* sl = static_cast<Slice*>(c);
                sl->fn(sl->ctx, sl->base + i, t);
              },
              &slice);
}

}  // namespace osmi::kernels
