// Memory bandwidth of this host at 1 and 2 threads (STREAM-style read / copy / triad), the
// bandwidth side of the roofline that bench/README.md uses for the high-resolution DarkNet
// layers, whose activations (up to 39 MB at 480×640×32) do not fit in the caches.
//
// Two working sets: arrays of 4 MiB (three of them fit in this host's 32 MiB L3) and 128 MiB
// (DRAM). Bytes counted as STREAM does: read = 1 array, copy = 2, triad = 3 per element (a store
// also reads its line for ownership, which STREAM does not count, so DRAM-level traffic of copy
// and triad is 1.5x and 1.33x what is reported). Threads run on osmi's own ThreadPool, each over
// a contiguous share, as the kernels' chunks do.
#include <benchmark/benchmark.h>

#include <algorithm>
#include <cstdint>
#include <cstdlib>
#include <memory>
#include <string>

#include "osmi/kernels/thread_pool.h"

namespace {

using osmi::kernels::ThreadPool;
using osmi::kernels::ThreadPoolOptions;

struct AlignedFree {
  void operator()(float* p) const { std::free(p); }
};
using Buffer = std::unique_ptr<float, AlignedFree>;

Buffer make_buffer(size_t n, float value) {
  auto* p = static_cast<float*>(std::aligned_alloc(64, (n * sizeof(float) + 63) / 64 * 64));
  if (!p) std::abort();
  std::fill(p, p + n, value);  // first touch here, not in the timed loop
  return Buffer(p);
}

enum class Op { Read, Copy, Triad };

struct Job {
  Op op;
  size_t n;
  int chunks;
  float* a;
  const float* b;
  const float* c;
  float sums[64];  // one per chunk (the read kernel's result, kept so it is not optimised out)
};

void run_chunk(void* ctx, int chunk) {
  auto& j = *static_cast<Job*>(ctx);
  const size_t i0 = j.n * chunk / j.chunks, i1 = j.n * (chunk + 1) / j.chunks;
  switch (j.op) {
    case Op::Read: {
      // 8 partial sums: the compiler vectorises the reduction without -ffast-math.
      float s[8] = {};
      size_t i = i0;
      for (; i + 8 <= i1; i += 8)
        for (int l = 0; l < 8; ++l) s[l] += j.b[i + l];
      for (; i < i1; ++i) s[0] += j.b[i];
      float t = 0;
      for (float v : s) t += v;
      j.sums[chunk] = t;
      break;
    }
    case Op::Copy:
      for (size_t i = i0; i < i1; ++i) j.a[i] = j.b[i];
      break;
    case Op::Triad:
      for (size_t i = i0; i < i1; ++i) j.a[i] = j.b[i] + 3.0f * j.c[i];
      break;
  }
}

void bm_stream(benchmark::State& st, Op op, size_t mib, int threads) {
  const size_t n = mib * 1024 * 1024 / sizeof(float);
  Buffer a = make_buffer(n, 0.0f), b = make_buffer(n, 1.0f), c = make_buffer(n, 2.0f);
  ThreadPool pool(ThreadPoolOptions{threads});
  Job job{op, n, threads, a.get(), b.get(), c.get(), {}};
  for (auto _ : st) {
    pool.run(threads, run_chunk, &job);
    benchmark::DoNotOptimize(job.sums);
    benchmark::ClobberMemory();
  }
  const double arrays = op == Op::Read ? 1 : op == Op::Copy ? 2 : 3;
  st.counters["GBps"] = benchmark::Counter(arrays * n * sizeof(float) * 1e-9 * st.iterations(),
                                           benchmark::Counter::kIsRate);
  st.counters["threads"] = threads;
}

}  // namespace

int main(int argc, char** argv) {
  const struct {
    Op op;
    const char* name;
  } ops[] = {{Op::Read, "read"}, {Op::Copy, "copy"}, {Op::Triad, "triad"}};
  for (size_t mib : {size_t{4}, size_t{128}})
    for (const auto& o : ops)
      for (int t : {1, 2})
        benchmark::RegisterBenchmark(
            ("stream/" + std::string(o.name) + "/" + std::to_string(mib) + "MiB/threads:" + std::to_string(t)).c_str(),
            [=](benchmark::State& st) { bm_stream(st, o.op, mib, t); })
            ->UseRealTime()
            ->Unit(benchmark::kMillisecond);
  benchmark::Initialize(&argc, argv);
  if (benchmark::ReportUnrecognizedArguments(argc, argv)) return 1;
  benchmark::RunSpecifiedBenchmarks();
  benchmark::Shutdown();
  return 0;
}
