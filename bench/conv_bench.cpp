// Convolutions of the OSMI-3D DarkNet-53 (+ YOLOv3 head convs) and SimpleFusion at 480x640,
// ours per ISA against OpenCV DNN (a one-layer Convolution+LeakyReLU net, which OpenCV fuses),
// 1 and 2 threads, same inputs. Then the whole 52-conv Darknet-53 backbone: ours chaining
// conv2d_packed (residual adds fused) against OpenCV DNN readNetFromDarknet on a generated
// darknet53 .cfg/.weights with the same conv weights (its BN is identity-folded: gamma 1,
// beta = our bias, mean 0, var 1 - eps... see write_darknet()).
// Counters: GFLOPS (2·MACs per iteration), peak_GFLOPS = threads x measured single-core FMA peak
// of the ISA used (bench/peak_fma.h); the report script divides them. `count` = how many
// times the shape occurs in one DarkNet (a model has two DarkNets) or in one fusion branch.
#include <benchmark/benchmark.h>

#include <cmath>
#include <cstdio>
#include <fstream>
#include <random>
#include <string>
#include <vector>

#include "osmi/kernels/conv.h"
#include "osmi/kernels/conv_winograd.h"
#include "osmi/kernels/dispatch.h"
#include "osmi/kernels/thread_pool.h"
#include "peak_fma.h"

#if OSMI_BENCH_HAVE_OPENCV
#include <opencv2/core.hpp>
#include <opencv2/dnn.hpp>
#endif

namespace k = osmi::kernels;

namespace {

double g_peak_avx512 = 0, g_peak_avx2 = 0;

struct ConvCase {
  const char* name;
  k::Conv2dShape s;
  int count;
};
// Distinct conv shapes at 480x640 (spec §4.1-4.2), with their multiplicity.
const ConvCase kConvs[] = {
    {"dn0_3x3_3-32", {3, 480, 640, 32, 3, 1}, 1},
    {"dn1_3x3s2_32-64", {32, 480, 640, 64, 3, 2}, 1},
    {"dn2_1x1_64-32", {64, 240, 320, 32, 1, 1}, 1},
    {"dn2_3x3_32-64", {32, 240, 320, 64, 3, 1}, 1},
    {"dn3_3x3s2_64-128", {64, 240, 320, 128, 3, 2}, 1},
    {"dn4_1x1_128-64", {128, 120, 160, 64, 1, 1}, 2},
    {"dn4_3x3_64-128", {64, 120, 160, 128, 3, 1}, 2},
    {"dn5_3x3s2_128-256", {128, 120, 160, 256, 3, 2}, 1},
    {"dn6_1x1_256-128", {256, 60, 80, 128, 1, 1}, 8},
    {"dn6_3x3_128-256", {128, 60, 80, 256, 3, 1}, 8},
    {"dn7_3x3s2_256-512", {256, 60, 80, 512, 3, 2}, 1},
    {"dn8_1x1_512-256", {512, 30, 40, 256, 1, 1}, 8},
    {"dn8_3x3_256-512", {256, 30, 40, 512, 3, 1}, 8},
    {"dn9_3x3s2_512-1024", {512, 30, 40, 1024, 3, 2}, 1},
    {"dn10_1x1_1024-512", {1024, 15, 20, 512, 1, 1}, 7},   // modules 10-12
    {"dn10_3x3_512-1024", {512, 15, 20, 1024, 3, 1}, 7},   // modules 10, 11, 13
    {"fusion_3x3_256-256", {256, 30, 40, 256, 3, 1}, 1},
    {"fusion_3x3_768-768", {768, 15, 20, 768, 3, 1}, 1},
    {"fusion_3x3_1792-1792", {1792, 15, 20, 1792, 3, 1}, 1},
    {"fusion_1x1_1792-1024", {1792, 15, 20, 1024, 1, 1}, 1},
};

// Cache probes: four of the high-resolution layers above on a map 16x smaller, whose input and
// output (0.2-2.5 MB) stay in the caches, run by the direct kernel at the host's best ISA. Their
// rate against the full-size layer's, at 1 and at 2 threads, is what memory traffic costs that
// layer (the report's "Cache probes" table); same channels and weights, so the same work per pixel.
struct ProbeCase {
  const char* layer;  // a kConvs name
  int h, w;
};
const ProbeCase kProbes[] = {
    {"dn0_3x3_3-32", 120, 160},
    {"dn1_3x3s2_32-64", 120, 160},
    {"dn2_1x1_64-32", 60, 80},
    {"dn4_1x1_128-64", 30, 40},
};

double conv_flops(const k::Conv2dShape& s) {
  return 2.0 * s.cout * s.out_h() * s.out_w() * s.cin * s.k * s.k;
}

std::vector<float> rnd(size_t n, uint32_t seed, float scale = 1.0f) {
  std::mt19937 rng(seed);
  std::uniform_real_distribution<float> d(-scale, scale);
  std::vector<float> v(n);
  for (auto& x : v) x = d(rng);
  return v;
}

void counters(benchmark::State& st, double flops, int threads, double peak1, int count) {
  st.counters["GFLOPS"] = benchmark::Counter(flops * 1e-9, benchmark::Counter::kIsIterationInvariantRate);
  st.counters["peak_GFLOPS"] = peak1 * threads;
  st.counters["threads"] = threads;
  st.counters["count"] = count;
}

// wino: conv2d_winograd (3x3, stride 1 or 2) with output tile `tile`; GFLOPS still counts the
// direct convolution's FLOPs (an effective rate: the Winograd path executes 4/9 of the
// multiplies, 25/36 at stride 2, 1/4 by F(4x4, 3x3)).
void bm_ours(benchmark::State& st, ConvCase c, int threads, k::Isa isa, bool wino = false,
             k::WinoTile tile = k::WinoTile::k2x2) {
  if (!k::set_isa(isa)) {
    st.SkipWithError("ISA not supported here");
    return;
  }
  const k::Conv2dShape& s = c.s;
  auto x = rnd(size_t(s.cin) * s.h * s.w, 1), w = rnd(size_t(s.cout) * s.cin * s.k * s.k, 2, 0.05f);
  auto b = rnd(s.cout, 3);
  std::vector<float> packed(wino ? k::conv_winograd_weight_floats(s, tile) : k::conv_weight_floats(s));
  std::vector<float> y(size_t(s.cout) * s.out_h() * s.out_w());
  if (wino) k::pack_conv_weight_winograd(s, w.data(), packed.data(), nullptr, tile);
  else k::pack_conv_weight(s, w.data(), packed.data());
  std::vector<float> scratch(wino ? k::conv2d_winograd_scratch_floats(s, threads, tile)
                                  : k::conv2d_scratch_floats(s, threads));
  k::ThreadPool pool({threads, 50});
  auto run = [&] {
    if (wino)
      k::conv2d_winograd(s, x.data(), packed.data(), b.data(), nullptr, k::Act::LeakyReLU, 0.1f,
                         y.data(), scratch.data(), &pool, tile);
    else
      k::conv2d_packed(s, x.data(), packed.data(), b.data(), nullptr, k::Act::LeakyReLU, 0.1f,
                       y.data(), scratch.data(), &pool);
  };
  run();
  for (auto _ : st) {
    run();
    benchmark::DoNotOptimize(y.data());
  }
  counters(st, conv_flops(s), threads, isa == k::Isa::Avx512 ? g_peak_avx512 : g_peak_avx2, c.count);
  k::set_isa(k::best_isa());
}

#if OSMI_BENCH_HAVE_OPENCV
void bm_opencv(benchmark::State& st, ConvCase c, int threads) {
  cv::setNumThreads(threads);
  const k::Conv2dShape& s = c.s;
  cv::dnn::Net net;
  cv::dnn::LayerParams lp;
  lp.set("kernel_size", s.k);
  lp.set("stride", s.stride);
  lp.set("pad", s.k / 2);
  lp.set("num_output", s.cout);
  lp.set("bias_term", true);
  const int wshape[] = {s.cout, s.cin, s.k, s.k};
  cv::Mat w(4, wshape, CV_32F), b(1, s.cout, CV_32F);
  cv::randu(w, -0.05, 0.05);
  cv::randu(b, -1, 1);
  lp.blobs = {w, b};
  net.addLayerToPrev("conv", "Convolution", lp);
  cv::dnn::LayerParams act;
  act.set("negative_slope", 0.1f);
  net.addLayerToPrev("leaky", "ReLU", act);
  net.setPreferableBackend(cv::dnn::DNN_BACKEND_OPENCV);
  const int xshape[] = {1, s.cin, s.h, s.w};
  cv::Mat x(4, xshape, CV_32F);
  cv::randu(x, -1, 1);
  net.setInput(x);
  cv::Mat y = net.forward();
  for (auto _ : st) {
    net.setInput(x);
    y = net.forward();
    benchmark::DoNotOptimize(y.data);
  }
  counters(st, conv_flops(s), threads, g_peak_avx512, c.count);
}
#endif

// ---- whole backbone: the 52 Darknet-53 convs (modules 0-10), residual adds fused ----
struct Layer {
  k::Conv2dShape s;
  bool residual;  // add the block input (output of the conv two layers back's input)
};
std::vector<Layer> darknet53_layers(int h, int w) {
  std::vector<Layer> L;
  int c = 3;
  L.push_back({{c, h, w, 32, 3, 1}, false});
  c = 32;
  const int blocks[] = {1, 2, 8, 8, 4};
  for (int stage = 0; stage < 5; ++stage) {
    L.push_back({{c, h, w, 2 * c, 3, 2}, false});
    h = (h + 1) / 2;
    w = (w + 1) / 2;
    c *= 2;
    for (int b = 0; b < blocks[stage]; ++b) {
      L.push_back({{c, h, w, c / 2, 1, 1}, false});
      L.push_back({{c / 2, h, w, c, 3, 1}, true});
    }
  }
  return L;
}

double backbone_flops(const std::vector<Layer>& L) {
  double f = 0;
  for (auto& l : L) f += conv_flops(l.s);
  return f;
}

struct Backbone {
  std::vector<Layer> layers;
  std::vector<std::vector<float>> w, b;  // unpacked [cout][cin][k][k] and bias
  explicit Backbone(int h, int wd) : layers(darknet53_layers(h, wd)) {
    uint32_t seed = 10;
    for (auto& l : layers) {
      const int fan_in = l.s.cin * l.s.k * l.s.k;
      // He-like scale keeps activations O(1) through 52 layers (no overflow, no denormals).
      w.push_back(rnd(size_t(l.s.cout) * fan_in, seed++, std::sqrt(3.0f / fan_in)));
      b.push_back(rnd(l.s.cout, seed++, 0.1f));
    }
  }
};

// wino: the convs conv_winograd_pays for (3x3 stride 1, and stride 2 from 64 input channels) on
// conv2d_winograd, the rest on conv2d_packed; all as F(2x2, 3x3), or with f4 in the tile the
// runtime picks (conv_winograd_tile: F(4x4, 3x3) on the stride-1 maps from 30x40 up), which is
// how the runtime runs them by default.
void bm_backbone_ours(benchmark::State& st, int threads, bool wino = false, bool f4 = false) {
  auto tile_of = [f4](const k::Conv2dShape& s) { return f4 ? k::conv_winograd_tile(s) : k::WinoTile::k2x2; };
  Backbone bb(480, 640);
  std::vector<std::vector<float>> packed;
  size_t max_act = 0, max_scratch = 0;
  for (size_t i = 0; i < bb.layers.size(); ++i) {
    const auto& s = bb.layers[i].s;
    const bool w3 = wino && k::conv_winograd_pays(s);
    packed.emplace_back(w3 ? k::conv_winograd_weight_floats(s, tile_of(s)) : k::conv_weight_floats(s));
    if (w3) k::pack_conv_weight_winograd(s, bb.w[i].data(), packed.back().data(), nullptr, tile_of(s));
    else k::pack_conv_weight(s, bb.w[i].data(), packed.back().data());
    max_act = std::max(max_act, size_t(s.cout) * s.out_h() * s.out_w());
    max_act = std::max(max_act, size_t(s.cin) * s.h * s.w);
    max_scratch = std::max(max_scratch, w3 ? k::conv2d_winograd_scratch_floats(s, threads, tile_of(s))
                                           : k::conv2d_scratch_floats(s, threads));
  }
  // Three rotating activation buffers: input, the block's mid, and the output.
  std::vector<float> buf[3] = {std::vector<float>(max_act), std::vector<float>(max_act),
                               std::vector<float>(max_act)};
  std::vector<float> scratch(max_scratch);
  auto img = rnd(size_t(3) * 480 * 640, 99);
  k::ThreadPool pool({threads, 50});
  auto conv = [&](size_t i, const float* x, const float* res, float* y) {
    const k::Conv2dShape& s = bb.layers[i].s;
    if (wino && k::conv_winograd_pays(s))
      k::conv2d_winograd(s, x, packed[i].data(), bb.b[i].data(), res, k::Act::LeakyReLU, 0.1f, y,
                         scratch.data(), &pool, tile_of(s));
    else
      k::conv2d_packed(s, x, packed[i].data(), bb.b[i].data(), res, k::Act::LeakyReLU, 0.1f, y,
                       scratch.data(), &pool);
  };
  auto run = [&] {
    std::copy(img.begin(), img.end(), buf[0].begin());
    int cur = 0;
    for (size_t i = 0; i < bb.layers.size(); ++i) {
      const Layer& l = bb.layers[i];
      if (l.residual) {  // y = x_block + conv3x3(conv1x1(x_block)); the mid is in buf[(cur+1)%3]
        const int mid = (cur + 1) % 3, out = (cur + 2) % 3;
        conv(i, buf[mid].data(), buf[cur].data(), buf[out].data());
        cur = out;
      } else {
        const bool is_mid = i + 1 < bb.layers.size() && bb.layers[i + 1].residual;
        const int out = (cur + 1) % 3;
        conv(i, buf[cur].data(), nullptr, buf[out].data());
        if (!is_mid) cur = out;  // a block's 1x1 output feeds its 3x3; the input stays `cur`
      }
    }
    return cur;
  };
  run();
  for (auto _ : st) benchmark::DoNotOptimize(run());
  counters(st, backbone_flops(bb.layers), threads, g_peak_avx512, 1);
}

#if OSMI_BENCH_HAVE_OPENCV
// darknet .cfg/.weights for the same 52 convs. Each conv has batch_normalize=1 (as Darknet-53
// ships); BN is set to identity (scale 1, mean 0, var 1, and darknet's eps .00001 is negligible
// at these scales) with the bias as beta, so OpenCV computes the same function as ours.
void write_darknet(const Backbone& bb, const std::string& cfg, const std::string& weights) {
  std::ofstream c(cfg);
  c << "[net]\nbatch=1\nsubdivisions=1\nwidth=640\nheight=480\nchannels=3\n\n";
  for (const Layer& l : bb.layers) {
    c << "[convolutional]\nbatch_normalize=1\nfilters=" << l.s.cout << "\nsize=" << l.s.k
      << "\nstride=" << l.s.stride << "\npad=1\nactivation=leaky\n\n";
    if (l.residual) c << "[shortcut]\nfrom=-3\nactivation=linear\n\n";
  }
  std::ofstream wf(weights, std::ios::binary);
  const int32_t ver[3] = {0, 2, 0};
  const int64_t seen = 0;
  wf.write(reinterpret_cast<const char*>(ver), sizeof(ver));
  wf.write(reinterpret_cast<const char*>(&seen), sizeof(seen));
  for (size_t i = 0; i < bb.layers.size(); ++i) {
    const int n = bb.layers[i].s.cout;
    std::vector<float> ones(n, 1.0f), zeros(n, 0.0f), var(n, 1.0f - 1e-5f);
    wf.write(reinterpret_cast<const char*>(bb.b[i].data()), n * 4);  // beta (bias)
    wf.write(reinterpret_cast<const char*>(ones.data()), n * 4);     // gamma
    wf.write(reinterpret_cast<const char*>(zeros.data()), n * 4);    // mean
    wf.write(reinterpret_cast<const char*>(var.data()), n * 4);      // var
    wf.write(reinterpret_cast<const char*>(bb.w[i].data()), bb.w[i].size() * 4);
  }
}

void bm_backbone_opencv(benchmark::State& st, int threads) {
  cv::setNumThreads(threads);
  Backbone bb(480, 640);
  const std::string cfg = "/tmp/osmi_bench_darknet53.cfg", wts = "/tmp/osmi_bench_darknet53.weights";
  write_darknet(bb, cfg, wts);
  cv::dnn::Net net = cv::dnn::readNetFromDarknet(cfg, wts);
  net.setPreferableBackend(cv::dnn::DNN_BACKEND_OPENCV);
  auto img = rnd(size_t(3) * 480 * 640, 99);
  const int xshape[] = {1, 3, 480, 640};
  cv::Mat x(4, xshape, CV_32F, img.data());
  net.setInput(x);
  cv::Mat y = net.forward();
  for (auto _ : st) {
    net.setInput(x);
    y = net.forward();
    benchmark::DoNotOptimize(y.data);
  }
  counters(st, backbone_flops(bb.layers), threads, g_peak_avx512, 1);
}
#endif

}  // namespace

int main(int argc, char** argv) {
  benchmark::Initialize(&argc, argv);
  const bool has512 = k::isa_supported(k::Isa::Avx512), has2 = k::isa_supported(k::Isa::Avx2);
  if (has512) g_peak_avx512 = osmi::bench::measure_fma_peak_gflops(true);
  if (has2) g_peak_avx2 = osmi::bench::measure_fma_peak_gflops(false);
  if (!has512) g_peak_avx512 = g_peak_avx2;
  benchmark::AddCustomContext("fma_peak_avx512_gflops_1core", std::to_string(g_peak_avx512));
  benchmark::AddCustomContext("fma_peak_avx2_gflops_1core", std::to_string(g_peak_avx2));
  // Every row: milliseconds, timed by the wall clock (the 2-thread rows need it).
  auto register_ms = [](const std::string& name, auto fn) {
    benchmark::RegisterBenchmark(name.c_str(), fn)->Unit(benchmark::kMillisecond)->UseRealTime();
  };
  for (const ConvCase& c : kConvs)
    for (int t : {1, 2}) {
      const std::string suffix = std::string(c.name) + "/threads:" + std::to_string(t);
      auto reg = [&](const std::string& impl, auto fn) { register_ms("conv/" + impl + "/" + suffix, fn); };
      if (has512) reg("ours_avx512", [=](benchmark::State& st) { bm_ours(st, c, t, k::Isa::Avx512); });
      if (has2) reg("ours_avx2", [=](benchmark::State& st) { bm_ours(st, c, t, k::Isa::Avx2); });
      if (k::conv_winograd_applies(c.s)) {
        if (has512) reg("ours_winograd_avx512", [=](benchmark::State& st) { bm_ours(st, c, t, k::Isa::Avx512, true); });
        if (has2) reg("ours_winograd_avx2", [=](benchmark::State& st) { bm_ours(st, c, t, k::Isa::Avx2, true); });
      }
      if (k::conv_winograd_applies(c.s, k::WinoTile::k4x4)) {
        const auto f4 = k::WinoTile::k4x4;
        if (has512) reg("ours_winograd4_avx512", [=](benchmark::State& st) { bm_ours(st, c, t, k::Isa::Avx512, true, f4); });
        if (has2) reg("ours_winograd4_avx2", [=](benchmark::State& st) { bm_ours(st, c, t, k::Isa::Avx2, true, f4); });
      }
#if OSMI_BENCH_HAVE_OPENCV
      reg("opencv", [=](benchmark::State& st) { bm_opencv(st, c, t); });
#endif
    }
  // The backbone and the cache probes run the best ISA of the host; their rows are named after
  // it, so an AVX2-only host's report finds them where its other "ours" rows are.
  const k::Isa best_isa = has512 ? k::Isa::Avx512 : has2 ? k::Isa::Avx2 : k::Isa::Scalar;
  const std::string best = k::isa_name(best_isa);
  for (const ProbeCase& p : kProbes) {
    const ConvCase* full = nullptr;
    for (const ConvCase& c : kConvs)
      if (std::string(c.name) == p.layer) full = &c;
    if (!full) {
      std::fprintf(stderr, "conv_bench: probe layer %s is not a conv shape\n", p.layer);
      return 1;
    }
    ConvCase small = *full;
    small.s.h = p.h;
    small.s.w = p.w;
    small.count = 0;
    for (int t : {1, 2})
      register_ms("probe/ours_" + best + "/" + p.layer + "@" + std::to_string(p.h) + "x" + std::to_string(p.w) +
                      "/threads:" + std::to_string(t),
                  [=](benchmark::State& st) { bm_ours(st, small, t, best_isa); });
  }
  for (int t : {1, 2}) {
    const std::string suffix = "darknet53_480x640/threads:" + std::to_string(t);
    register_ms("backbone/ours_" + best + "/" + suffix, [=](benchmark::State& st) { bm_backbone_ours(st, t); });
    register_ms("backbone/ours_winograd_" + best + "/" + suffix,
                [=](benchmark::State& st) { bm_backbone_ours(st, t, true); });
    register_ms("backbone/ours_winograd4_" + best + "/" + suffix,
                [=](benchmark::State& st) { bm_backbone_ours(st, t, true, true); });
#if OSMI_BENCH_HAVE_OPENCV
    register_ms("backbone/opencv/" + suffix, [=](benchmark::State& st) { bm_backbone_opencv(st, t); });
#endif
  }
  benchmark::RunSpecifiedBenchmarks();
  benchmark::Shutdown();
  return 0;
}
