// The GEMM micro-kernels alone, with their operands placed where the GEMM driver finds them,
// one placement at a time: the evidence for the roofline argument in bench/README.md (why the
// model-shape GEMMs stop near 70% of peak while the kernel's inner loop goes further).
// Each benchmark calls the library's own main-tile kernel (AVX-512 12x32, AVX2 6x16) for
// kc = 256 steps, exactly as gemm_packed does, over the operands of one 300 x 2048 x 2048 GEMM
// (25 row tiles, 64 column tiles, 8 K blocks):
//   l1           x tile, W slice and C tile all in L1: the kernel's own ceiling
//   x_from_l2    the 25 packed x tiles (300 KiB) stream from L2, as in the driver
//   c_ld2048     + C rows 2048 floats apart (y of the model's n = 2048), K blocks back to back
//   w_from_dram  W slices walk the whole 16 MiB weight matrix (each used by 25 row tiles), C
//                contiguous: the weight stream without the driver's L2 prefetch
//   model        x from L2, strided C and the weight walk together (what the driver meets)
// Counters: GFLOPS and peak_GFLOPS, the FMA peak of the ISA measured in this binary.
// Single thread, thread CPU time (UseRealTime off): the ratios are what matter, not the times.
#include <benchmark/benchmark.h>

#include <cstdio>
#include <string>
#include <vector>

#include "osmi/kernels/dispatch.h"

#if OSMI_KERNELS_X86
#include "../kernels/src/gemm_ukernel.h"
#include "peak_fma.h"

namespace k = osmi::kernels;
namespace d = osmi::kernels::detail;

namespace {

constexpr int kKc = 256, kM = 300, kN = 2048, kK = 2048;
double g_peak[3] = {0, 0, 0};  // by Isa

enum class Place { L1, XFromL2, CLd2048, WFromDram, Model };

void bm_place(benchmark::State& st, k::Isa isa, Place place) {
  const d::UkTable& t = d::ukernels_for(isa);
  const int mr = t.mr_max, cols = t.np_max * 16, row_tiles = kM / mr;
  const int col_tiles = kN / cols, kblocks = kK / kKc;
  std::vector<float> x(size_t(kM) * kKc + 64, 0.001f);               // packed x, one K block
  std::vector<float> w(size_t(kN) * kK + 64, 0.001f);                // packed W, panel-16
  std::vector<float> y(size_t(kM) * kN, 0.0f), ctile(size_t(kM) * cols, 0.0f);
  const bool x_l2 = place != Place::L1, w_walk = place == Place::WFromDram || place == Place::Model;
  const bool c_strided = place == Place::CLd2048 || place == Place::Model;
  d::UkArgs g{};
  g.kc = kKc;
  g.a_stride = static_cast<size_t>(mr);
  g.b_panel = w_walk ? size_t(16) * kK : size_t(16) * kKc;
  g.ncols = cols;
  g.epilogue = false;
  g.act = k::Act::None;
  g.ldc = c_strided ? size_t(kN) : size_t(cols);
  g.pf = nullptr;
  g.pf_lines = 0;
  const d::UkFn fn = t.fn[t.np_max - 1][mr];
  double flops = 0;
  for (auto _ : st) {
    for (int ct = 0; ct < col_tiles; ++ct)
      for (int kb = 0; kb < kblocks; ++kb) {
        g.b = w_walk ? w.data() + size_t(ct) * t.np_max * 16 * kK + size_t(kb) * kKc * 16 : w.data();
        g.load_c = kb > 0;
        for (int rt = 0; rt < row_tiles; ++rt) {
          g.a = x.data() + (x_l2 ? size_t(rt) * mr * kKc : 0);
          g.c = c_strided ? y.data() + size_t(rt) * mr * kN + size_t(ct) * cols
                          : ctile.data() + (x_l2 ? size_t(rt) * mr * cols : 0);
          fn(g);
        }
      }
    benchmark::DoNotOptimize(y.data());
    benchmark::DoNotOptimize(ctile.data());
    flops += 2.0 * row_tiles * mr * col_tiles * cols * double(kK);
  }
  st.counters["GFLOPS"] = benchmark::Counter(flops * 1e-9, benchmark::Counter::kIsRate);
  st.counters["peak_GFLOPS"] = g_peak[static_cast<int>(isa)];
}

}  // namespace

int main(int argc, char** argv) {
  benchmark::Initialize(&argc, argv);
  const k::Isa isas[] = {k::Isa::Avx512, k::Isa::Avx2};
  if (k::isa_supported(k::Isa::Avx512)) g_peak[static_cast<int>(k::Isa::Avx512)] = osmi::bench::measure_fma_peak_gflops(true);
  if (k::isa_supported(k::Isa::Avx2)) g_peak[static_cast<int>(k::Isa::Avx2)] = osmi::bench::measure_fma_peak_gflops(false);
  benchmark::AddCustomContext("fma_peak_avx512_gflops_1core", std::to_string(g_peak[static_cast<int>(k::Isa::Avx512)]));
  benchmark::AddCustomContext("fma_peak_avx2_gflops_1core", std::to_string(g_peak[static_cast<int>(k::Isa::Avx2)]));
  const std::pair<Place, const char*> places[] = {{Place::L1, "l1"},
                                                  {Place::XFromL2, "x_from_l2"},
                                                  {Place::CLd2048, "c_ld2048"},
                                                  {Place::WFromDram, "w_from_dram"},
                                                  {Place::Model, "model"}};
  for (k::Isa isa : isas) {
    if (!k::isa_supported(isa)) continue;
    for (const auto& [place, name] : places)
      benchmark::RegisterBenchmark(("ukernel/" + std::string(k::isa_name(isa)) + "/" + name).c_str(),
                                   [isa, place = place](benchmark::State& st) { bm_place(st, isa, place); })
          ->Unit(benchmark::kMillisecond);
  }
  benchmark::RunSpecifiedBenchmarks();
  benchmark::Shutdown();
  return 0;
}

#else
int main() {
  std::puts("ukernel_bench: x86-64 only (it probes the AVX-512/AVX2 micro-kernels)");
  return 0;
}
#endif
