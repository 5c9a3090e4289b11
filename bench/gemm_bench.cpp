// Packed GEMM (y = x·Wᵀ, x [m][k], W [n][k]) at the OSMI-3D shapes: ours per ISA against
// OpenBLAS cblas_sgemm, oneDNN dnnl_sgemm and Eigen, 1 and 2 threads, same inputs.
// Counters: GFLOPS (2·m·n·k per iteration) and pct_peak = GFLOPS / (threads x the single-core
// FMA peak measured in this binary for the ISA the implementation uses; peers use AVX-512).
// Peers are configured at their best: OpenBLAS threads via openblas_set_num_threads, oneDNN and
// Eigen via OpenMP (omp_set_num_threads / Eigen::setNbThreads), Eigen compiled -march=native
// (bench/peers); each warmed up before timing.
// Data stays in the (480 MiB) L3 between iterations: the numbers are warm-cache throughput.
#include <benchmark/benchmark.h>
#include <cblas.h>
#include <omp.h>
#include <oneapi/dnnl/dnnl.h>

#include <cstdio>
#include <iterator>
#include <memory>
#include <random>
#include <string>
#include <vector>

#include "osmi/kernels/dispatch.h"
#include "osmi/kernels/gemm.h"
#include "osmi/kernels/thread_pool.h"
#include "peak_fma.h"
#include "peers/eigen_peer.h"

extern "C" void openblas_set_num_threads(int);
extern "C" char* openblas_get_corename(void);

namespace k = osmi::kernels;

namespace {

double g_peak_avx512 = 0, g_peak_avx2 = 0;

struct Shape {
  int m, n, k;
  const char* what;
};
// SBAE/OTVP projections and FFNs (spec §8), the decoder's 10-query GEMM and a GEMV.
const Shape kShapes[] = {
    {300, 2048, 2048, "sbae_proj"}, {300, 1024, 2048, "sbae_half"}, {300, 6144, 2048, "sbae_qkv"},
    {300, 256, 2048, "sbae_to_otvp"}, {300, 768, 256, "otvp_qkv"},  {10, 256, 256, "otvp_dec"},
    {1, 2048, 2048, "gemv"},
};
// Cache-resident probes (not model shapes): x 300x256 in L2 and a 32-column W slice in L1 show
// what the micro-kernel alone reaches; the gap to the model shapes is memory traffic.
const Shape kProbeShapes[] = {{300, 32, 256, "probe_l1w"}, {300, 256, 256, "probe_l2"}};

std::vector<float> rnd(size_t n, uint32_t seed) {
  std::mt19937 rng(seed);
  std::uniform_real_distribution<float> d(-1, 1);
  std::vector<float> v(n);
  for (auto& x : v) x = d(rng);
  return v;
}

void set_counters(benchmark::State& st, const Shape& s, int threads, double peak1) {
  const double flops = 2.0 * s.m * s.n * s.k;
  st.counters["GFLOPS"] = benchmark::Counter(flops * 1e-9, benchmark::Counter::kIsIterationInvariantRate);
  st.counters["peak_GFLOPS"] = peak1 * threads;
  st.counters["threads"] = threads;
  // pct_peak is filled from the rate after the run (Counter cannot divide two counters); the
  // report script computes it from GFLOPS / peak_GFLOPS.
}

void bm_ours(benchmark::State& st, Shape s, int threads, k::Isa isa) {
  if (!k::set_isa(isa)) {
    st.SkipWithError("ISA not supported here");
    return;
  }
  auto x = rnd(size_t(s.m) * s.k, 1), w = rnd(size_t(s.n) * s.k, 2), b = rnd(s.n, 3);
  std::vector<float> packed(k::packed_weight_floats(s.n, s.k)), y(size_t(s.m) * s.n);
  k::pack_weight_nk(s.n, s.k, w.data(), packed.data());
  k::ThreadPool pool({threads, 50});
  std::vector<float> scratch(k::gemm_packed_scratch_floats(s.m, s.k, threads));
  k::GemmEpilogue ep;
  ep.bias = b.data();
  auto run = [&] {
    k::gemm_packed(s.m, s.n, s.k, x.data(), s.k, packed.data(), y.data(), s.n, ep, &pool,
                   scratch.data());
  };
  run();
  for (auto _ : st) {
    run();
    benchmark::DoNotOptimize(y.data());
  }
  set_counters(st, s, threads, isa == k::Isa::Avx512 ? g_peak_avx512 : g_peak_avx2);
  k::set_isa(k::best_isa());
}

void bm_openblas(benchmark::State& st, Shape s, int threads) {
  openblas_set_num_threads(threads);
  auto x = rnd(size_t(s.m) * s.k, 1), w = rnd(size_t(s.n) * s.k, 2);
  std::vector<float> y(size_t(s.m) * s.n);
  auto run = [&] {
    cblas_sgemm(CblasRowMajor, CblasNoTrans, CblasTrans, s.m, s.n, s.k, 1.0f, x.data(), s.k,
                w.data(), s.k, 0.0f, y.data(), s.n);
  };
  run();
  for (auto _ : st) {
    run();
    benchmark::DoNotOptimize(y.data());
  }
  set_counters(st, s, threads, g_peak_avx512);
}

void bm_onednn(benchmark::State& st, Shape s, int threads) {
  omp_set_num_threads(threads);
  auto x = rnd(size_t(s.m) * s.k, 1), w = rnd(size_t(s.n) * s.k, 2);
  std::vector<float> y(size_t(s.m) * s.n);
  auto run = [&] {
    dnnl_sgemm('N', 'T', s.m, s.n, s.k, 1.0f, x.data(), s.k, w.data(), s.k, 0.0f, y.data(), s.n);
  };
  run();
  for (auto _ : st) {
    run();
    benchmark::DoNotOptimize(y.data());
  }
  set_counters(st, s, threads, g_peak_avx512);
}

void bm_eigen(benchmark::State& st, Shape s, int threads) {
  osmi::bench::eigen_set_threads(threads);
  auto x = rnd(size_t(s.m) * s.k, 1), w = rnd(size_t(s.n) * s.k, 2);
  std::vector<float> y(size_t(s.m) * s.n);
  osmi::bench::eigen_gemm_nt(s.m, s.n, s.k, x.data(), w.data(), y.data());
  for (auto _ : st) {
    osmi::bench::eigen_gemm_nt(s.m, s.n, s.k, x.data(), w.data(), y.data());
    benchmark::DoNotOptimize(y.data());
  }
  set_counters(st, s, threads, g_peak_avx512);
}

}  // namespace

int main(int argc, char** argv) {
  benchmark::Initialize(&argc, argv);
  const bool has512 = k::isa_supported(k::Isa::Avx512), has2 = k::isa_supported(k::Isa::Avx2);
  if (has512) g_peak_avx512 = osmi::bench::measure_fma_peak_gflops(true);
  if (has2) g_peak_avx2 = osmi::bench::measure_fma_peak_gflops(false);
  if (!has512) g_peak_avx512 = g_peak_avx2;  // peers then run AVX2 code too
  benchmark::AddCustomContext("fma_peak_avx512_gflops_1core", std::to_string(g_peak_avx512));
  benchmark::AddCustomContext("fma_peak_avx2_gflops_1core", std::to_string(g_peak_avx2));
  benchmark::AddCustomContext("eigen_simd", osmi::bench::eigen_simd());
  // Which kernels OpenBLAS's DYNAMIC_ARCH picked (an inherited OPENBLAS_CORETYPE overrides its
  // detection; bench/openblas_env.sh): the reports show it next to the peer's numbers.
  benchmark::AddCustomContext("openblas_core", openblas_get_corename());
  std::fprintf(stderr, "openblas core: %s\n", openblas_get_corename());
  if (has512)
    std::fprintf(stderr, "measured single-core FMA peak: avx512 %.1f GFLOP/s, avx2 %.1f GFLOP/s\n",
                 g_peak_avx512, g_peak_avx2);
  else  // the avx512 context key then holds the AVX2 peak, which the peers' rows divide by
    std::fprintf(stderr, "measured single-core FMA peak: avx2 %.1f GFLOP/s (no AVX-512 on this CPU)\n",
                 g_peak_avx2);
  std::vector<Shape> shapes(std::begin(kShapes), std::end(kShapes));
  shapes.insert(shapes.end(), std::begin(kProbeShapes), std::end(kProbeShapes));
  for (const Shape& s : shapes) {
    for (int t : {1, 2}) {
      const std::string shape = std::to_string(s.m) + "x" + std::to_string(s.n) + "x" +
                                std::to_string(s.k) + "/threads:" + std::to_string(t);
      auto reg = [&](const std::string& impl, auto fn) {
        benchmark::RegisterBenchmark(("gemm/" + impl + "/" + shape).c_str(), fn)
            ->Unit(benchmark::kMillisecond)
            ->UseRealTime();
      };
      if (has512) reg("ours_avx512", [=](benchmark::State& st) { bm_ours(st, s, t, k::Isa::Avx512); });
      if (has2) reg("ours_avx2", [=](benchmark::State& st) { bm_ours(st, s, t, k::Isa::Avx2); });
      reg("openblas", [=](benchmark::State& st) { bm_openblas(st, s, t); });
      reg("onednn", [=](benchmark::State& st) { bm_onednn(st, s, t); });
      reg("eigen", [=](benchmark::State& st) { bm_eigen(st, s, t); });
    }
  }
  benchmark::RunSpecifiedBenchmarks();
  benchmark::Shutdown();
  return 0;
}
