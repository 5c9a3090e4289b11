// Fused MHA, the attention core and the packed transformer layers at the OSMI-3D shapes (spec
// §4.6-4.7), per ISA, 1 and 2 threads. Counters: GFLOPS (model FLOPs: 2 per MAC of the PyTorch
// module, spec §8 counts) and peak_GFLOPS = threads x the single-core FMA peak measured in this
// binary (bench/peak_fma.h) for the ISA used; pct_peak = GFLOPS / peak_GFLOPS (the report script
// divides). The SBAE cross-attention (one memory token) is counted at its nominal 2.5 GMAC
// although the lk = 1 shortcut (attention.h) does 8 MMAC: its GFLOPS is "effective".
// PyTorch 1.13 peers for the same layers: bench/transformer_bench.py.
#include <benchmark/benchmark.h>

#include <cmath>
#include <cstdio>
#include <random>
#include <string>
#include <vector>

#include "osmi/kernels/attention.h"
#include "osmi/kernels/dispatch.h"
#include "osmi/kernels/gemm.h"
#include "osmi/kernels/thread_pool.h"
#include "osmi/kernels/transformer.h"
#if defined(__x86_64__) && __has_include("peak_fma.h")
#include "peak_fma.h"
#define OSMI_HAVE_PEAK 1
#endif

namespace k = osmi::kernels;

namespace {

double g_peak[3] = {0, 0, 0};  // per Isa (scalar: not measured)

std::vector<float> rnd(size_t n, uint32_t seed, float amp) {
  std::mt19937 rng(seed);
  std::uniform_real_distribution<float> d(-amp, amp);
  std::vector<float> v(n);
  for (auto& x : v) x = d(rng);
  return v;
}

std::vector<float> packed(int n, int kk, uint32_t seed) {
  const auto w = rnd(size_t(n) * kk, seed, 1.0f / std::sqrt(float(kk)));
  std::vector<float> p(k::packed_weight_floats(n, kk));
  k::pack_weight_nk(n, kk, w.data(), p.data());
  return p;
}

struct PackedMha {
  std::vector<float> in_w, in_b, out_w, out_b;
  explicit PackedMha(int e)
      : in_w(packed(3 * e, e, 1)), in_b(rnd(3 * e, 2, 0.1f)), out_w(packed(e, e, 3)),
        out_b(rnd(e, 4, 0.1f)) {}
  k::MhaPackedWeights w() const { return {in_w.data(), in_b.data(), out_w.data(), out_b.data()}; }
};
struct PackedFfn {
  std::vector<float> w1, b1, w2, b2;
  PackedFfn(int e, int ff) : w1(packed(ff, e, 5)), b1(rnd(ff, 6, 0.1f)), w2(packed(e, ff, 7)), b2(rnd(e, 8, 0.1f)) {}
  k::FfnPackedWeights w() const { return {w1.data(), b1.data(), w2.data(), b2.data()}; }
};
struct PackedLn {
  std::vector<float> g, b;
  explicit PackedLn(int e) : g(rnd(e, 9, 0.2f)), b(rnd(e, 10, 0.1f)) {
    for (auto& x : g) x += 1.0f;
  }
  k::LnWeights w() const { return {g.data(), b.data()}; }
};

// Model FLOPs of nn.MultiheadAttention: projections 2 (lq + 2 lk) e^2 + out 2 lq e^2, core 4 lq lk e.
double mha_flops(int lq, int lk, int e) {
  return 2.0 * (2.0 * lq + 2.0 * lk) * e * e + 4.0 * lq * lk * e;
}

bool setup(benchmark::State& st, k::Isa isa, int threads, double flops) {
  if (!k::set_isa(isa)) {
    st.SkipWithError("ISA not supported here");
    return false;
  }
  st.counters["GFLOPS"] = benchmark::Counter(flops * 1e-9, benchmark::Counter::kIsIterationInvariantRate);
  st.counters["peak_GFLOPS"] = g_peak[static_cast<int>(isa) < 3 ? static_cast<int>(isa) : 0] * threads;
  st.counters["threads"] = threads;
  return true;
}

struct MhaShape {
  const char* name;
  int lq, lk, e, heads;
  bool pos;
};
const MhaShape kMha[] = {
    {"sbae_self_300x300_e2048", 300, 300, 2048, 8, false},
    {"sbae_cross_300x1_e2048", 300, 1, 2048, 8, false},
    {"otvp_enc_self_300x300_e256", 300, 300, 256, 8, true},
    {"otvp_dec_self_10x10_e256", 10, 10, 256, 8, true},
    {"otvp_dec_cross_10x300_e256", 10, 300, 256, 8, true},
};

void bm_mha(benchmark::State& st, MhaShape s, k::Isa isa, int threads) {
  if (!setup(st, isa, threads, mha_flops(s.lq, s.lk, s.e))) return;
  const PackedMha w(s.e);
  const auto xq = rnd(size_t(s.lq) * s.e, 11, 1.0f), xk = rnd(size_t(s.lk) * s.e, 12, 1.0f);
  const auto pq = rnd(size_t(s.lq) * s.e, 13, 1.0f), pk = rnd(size_t(s.lk) * s.e, 14, 1.0f);
  const bool self = s.lq == s.lk;
  std::vector<float> out(size_t(s.lq) * s.e), scratch(k::mha_packed_scratch_floats({s.lq, s.lk, s.e, s.heads}, threads));
  k::ThreadPool pool({threads, 50});
  const float* qp = s.pos ? pq.data() : nullptr;
  const float* kp = s.pos ? (self ? qp : pk.data()) : nullptr;
  const float* kv = self ? xq.data() : xk.data();
  for (auto _ : st) {
    k::mha_packed({s.lq, s.lk, s.e, s.heads}, w.w(), xq.data(), qp, kv, kp, nullptr, out.data(),
                  scratch.data(), &pool);
    benchmark::DoNotOptimize(out.data());
  }
}

// The attention core alone (QK^T, softmax, xV for all heads): 4 lq lk e FLOPs.
void bm_core(benchmark::State& st, int l, int e, int heads, k::Isa isa, int threads) {
  if (!setup(st, isa, threads, 4.0 * l * l * e)) return;
  const auto qkv = rnd(size_t(l) * 3 * e, 15, 1.0f);
  std::vector<float> o(size_t(l) * e), scratch(k::attention_heads_scratch_floats(l, e));
  k::ThreadPool pool({threads, 50});
  for (auto _ : st) {
    k::attention_heads(l, l, e, heads, qkv.data(), 3 * e, qkv.data() + e, 3 * e, qkv.data() + 2 * e,
                       3 * e, o.data(), e, scratch.data(), &pool);
    benchmark::DoNotOptimize(o.data());
  }
}

// OTVP encoder layer (300 tokens, e 256, 8 heads, ff 1024, with positions).
void bm_encoder(benchmark::State& st, k::Isa isa, int threads) {
  const int l = 300, e = 256, h = 8, ff = 1024;
  if (!setup(st, isa, threads, mha_flops(l, l, e) + 4.0 * l * e * ff)) return;
  const PackedMha sa(e);
  const PackedFfn f(e, ff);
  const PackedLn n1(e), n2(e);
  const auto x = rnd(size_t(l) * e, 16, 1.0f), pos = rnd(size_t(l) * e, 17, 1.0f);
  std::vector<float> y(x.size()), scratch(k::encoder_layer_packed_scratch_floats(l, e, h, ff, threads));
  k::ThreadPool pool({threads, 50});
  const k::EncoderLayerPacked w{sa.w(), f.w(), n1.w(), n2.w()};
  for (auto _ : st) {
    k::encoder_layer_packed(l, e, h, ff, 1e-5f, w, x.data(), pos.data(), y.data(), scratch.data(), &pool);
    benchmark::DoNotOptimize(y.data());
  }
}

// Decoder layers: OTVP (10 queries over 300 memory tokens, e 256, positions) and SBAE (300
// queries over 1 memory token, e 2048, ff 1024, no positions).
void bm_decoder(benchmark::State& st, int lq, int lk, int e, int ff, bool pos, k::Isa isa, int threads) {
  const int h = 8;
  if (!setup(st, isa, threads, mha_flops(lq, lq, e) + mha_flops(lq, lk, e) + 4.0 * lq * e * ff)) return;
  const PackedMha sa(e), ca(e);
  const PackedFfn f(e, ff);
  const PackedLn n1(e), n2(e), n3(e);
  const auto t = rnd(size_t(lq) * e, 18, 1.0f), mem = rnd(size_t(lk) * e, 19, 1.0f);
  const auto qpos = rnd(size_t(lq) * e, 20, 1.0f), mpos = rnd(size_t(lk) * e, 21, 1.0f);
  std::vector<float> y(t.size()), scratch(k::decoder_layer_packed_scratch_floats(lq, lk, e, h, ff, threads));
  k::ThreadPool pool({threads, 50});
  const k::DecoderLayerPacked w{sa.w(), ca.w(), f.w(), n1.w(), n2.w(), n3.w()};
  for (auto _ : st) {
    k::decoder_layer_packed(lq, lk, e, h, ff, 1e-5f, w, t.data(), mem.data(), pos ? qpos.data() : nullptr,
                            pos ? mpos.data() : nullptr, y.data(), scratch.data(), &pool);
    benchmark::DoNotOptimize(y.data());
  }
}

}  // namespace

int main(int argc, char** argv) {
#if defined(OSMI_HAVE_PEAK)
  if (k::isa_supported(k::Isa::Avx512)) g_peak[2] = osmi::bench::measure_fma_peak_gflops(true);
  if (k::isa_supported(k::Isa::Avx2)) g_peak[1] = osmi::bench::measure_fma_peak_gflops(false);
  benchmark::AddCustomContext("fma_peak_avx512_gflops_1core", std::to_string(g_peak[2]));
  benchmark::AddCustomContext("fma_peak_avx2_gflops_1core", std::to_string(g_peak[1]));
  std::fprintf(stderr, "measured single-core FMA peak: avx512 %.1f, avx2 %.1f GFLOP/s\n", g_peak[2], g_peak[1]);
#endif
  const std::pair<k::Isa, const char*> isas[] = {{k::Isa::Avx512, "avx512"}, {k::Isa::Avx2, "avx2"}};
  for (const auto& [isa, iname] : isas)
    for (int t : {1, 2}) {
      const std::string suffix = std::string("/") + iname + "/t" + std::to_string(t);
      for (const auto& s : kMha)
        benchmark::RegisterBenchmark(("mha/" + std::string(s.name) + suffix).c_str(), bm_mha, s, isa, t)
            ->Unit(benchmark::kMillisecond)->UseRealTime();
      benchmark::RegisterBenchmark(("core/300x300_h8_dh256" + suffix).c_str(), bm_core, 300, 2048, 8, isa, t)
          ->Unit(benchmark::kMillisecond)->UseRealTime();
      benchmark::RegisterBenchmark(("core/300x300_h8_dh32" + suffix).c_str(), bm_core, 300, 256, 8, isa, t)
          ->Unit(benchmark::kMillisecond)->UseRealTime();
      benchmark::RegisterBenchmark(("layer/otvp_encoder" + suffix).c_str(), bm_encoder, isa, t)
          ->Unit(benchmark::kMillisecond)->UseRealTime();
      benchmark::RegisterBenchmark(("layer/otvp_decoder" + suffix).c_str(), bm_decoder, 10, 300, 256, 1024, true, isa, t)
          ->Unit(benchmark::kMillisecond)->UseRealTime();
      benchmark::RegisterBenchmark(("layer/sbae_decoder" + suffix).c_str(), bm_decoder, 300, 1, 2048, 1024, false, isa, t)
          ->Unit(benchmark::kMillisecond)->UseRealTime();
    }
  benchmark::Initialize(&argc, argv);
  benchmark::RunSpecifiedBenchmarks();
  benchmark::Shutdown();
  return 0;
}
