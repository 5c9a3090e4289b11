// Persistent worker pool for intra-op parallelism. Workers are created once; run() hands them
// chunk indices through an atomic counter and blocks until every chunk is done. No allocation
// per run. With threads == 1 there are no workers and run() is a plain loop on the caller.
// Workers spin for a bounded time after a job, then block on a condition variable, so an idle
// pool burns no CPU (knob: spin_us). Denormals are flushed to zero on every worker (FTZ/DAZ).
#pragma once
#include <cstdint>
#include <memory>
#include <type_traits>

namespace osmi::kernels {

struct ThreadPoolOptions {
  int threads = 1;          // total, including the calling thread
  int spin_us = 50;         // busy-wait this long for the next job before sleeping
  bool pin = false;         // pin worker i to CPU (first_cpu + i), caller untouched
  int first_cpu = 0;
};

class ThreadPool {
 public:
  explicit ThreadPool(const ThreadPoolOptions& options);
  ~ThreadPool();
  ThreadPool(const ThreadPool&) = delete;
  ThreadPool& operator=(const ThreadPool&) = delete;

  int threads() const;
  // Calls fn(ctx, chunk) for every chunk in [0, n), the caller participating. Not reentrant.
  void run(int n, void (*fn)(void* ctx, int chunk), void* ctx);
  // Same, and also passes the index in [0, threads()) of the thread running the chunk (caller =
  // 0), so a kernel can give each thread its own slice of a caller-provided scratch buffer.
  void run_indexed(int n, void (*fn)(void* ctx, int chunk, int thread), void* ctx);

  // f is called as f(chunk); it is used by reference and must outlive the call (it does).
  template <class F>
  void parallel_for(int n, F&& f) {
    using Fn = std::remove_reference_t<F>;
    run(n, [](void* c, int i) { (*static_cast<Fn*>(c))(i); }, const_cast<void*>(static_cast<const void*>(&f)));
  }

 private:
  void stop_and_join();  // stops and joins every started worker; idempotent
  struct Impl;
  std::unique_ptr<Impl> impl_;
};

// Flush-to-zero and denormals-are-zero on the calling thread (x86 MXCSR / aarch64 FPCR).
void set_flush_denormals();

}  // namespace osmi::kernels
