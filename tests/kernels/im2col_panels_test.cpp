// The per-ISA im2col variants (masked vector loads, im2col_panels_impl.h) against the baseline,
// bit for bit: im2col is a copy, so there is no tolerance. Inputs carry -0.0 and NaNs with
// payloads, which a float comparison would not tell apart; the outputs are compared as bytes,
// including the canaries after the last panel (nothing written past it).
// Shapes: both strides, k = 1/3/5/7, borders, panels spanning 2..16 output rows (ow = 1..40),
// pixel blocks starting mid-row, K blocks starting mid-tap, and shapes the variants hand back
// to the baseline (k = 9, stride 3, panels with many runs).
#include <gtest/gtest.h>

#include <cmath>
#include <cstdint>
#include <cstring>
#include <limits>
#include <vector>

#include "im2col_panels.h"
#include "osmi/kernels/dispatch.h"
#include "random_floats.h"

namespace k = osmi::kernels;
namespace d = osmi::kernels::detail;

namespace {

struct Shape {
  int cin, h, w, k, stride;
};

std::vector<float> input(const Shape& s, uint32_t seed) {
  auto x = osmi::test::random_floats(size_t(s.cin) * s.h * s.w, seed);
  for (size_t i = 0; i < x.size(); i += 7) x[i] = -0.0f;
  for (size_t i = 3; i < x.size(); i += 11) {
    uint32_t bits = 0x7fc00000u | uint32_t(i & 0x3fffff);  // quiet NaN, payload from the index
    std::memcpy(&x[i], &bits, 4);
  }
  return x;
}

std::vector<float> run(d::Im2colFn fn, const d::Im2colSrc& src, int p0, int count, int kk0, int kc) {
  const int panels = (count + 15) / 16;
  std::vector<float> out(size_t(panels) * kc * 16 + 48);
  const uint32_t canary = 0xdeadbeefu;
  for (float& v : out) std::memcpy(&v, &canary, 4);
  fn(src, p0, count, kk0, kc, out.data());
  return out;
}

std::vector<k::Isa> simd_isas() {
  std::vector<k::Isa> out;
  for (k::Isa i : {k::Isa::Avx2, k::Isa::Avx512})
    if (k::isa_supported(i)) out.push_back(i);
  return out;
}

void check_shape(const Shape& s, int block) {
  const int pad = s.k / 2;
  const int oh = (s.h + 2 * pad - s.k) / s.stride + 1, ow = (s.w + 2 * pad - s.k) / s.stride + 1;
  const int npix = oh * ow, kdim = s.cin * s.k * s.k;
  const auto x = input(s, 17u + s.cin * 31u + s.w);
  const d::Im2colSrc src{x.data(), s.cin, s.h, s.w, s.k, s.stride, ow, npix, block};
  // K blocks: whole blocks of 256, then one starting mid-tap (kk0 = 5) of odd length.
  std::vector<std::pair<int, int>> kblocks;
  for (int kk0 = 0; kk0 < kdim; kk0 += 256) kblocks.push_back({kk0, std::min(256, kdim - kk0)});
  if (kdim > 5) kblocks.push_back({5, std::min(17, kdim - 5)});
  for (k::Isa isa : simd_isas()) {
    const d::Im2colFn fn = d::im2col_panels_for(isa);
    ASSERT_NE(fn, &d::im2col_panels_baseline) << k::isa_name(isa);
    for (int p0 = 0; p0 < npix; p0 += block)
      for (auto [kk0, kc] : kblocks) {
        const int count = std::min(block, npix - p0);
        const auto want = run(&d::im2col_panels_baseline, src, p0, count, kk0, kc);
        const auto got = run(fn, src, p0, count, kk0, kc);
        ASSERT_EQ(0, std::memcmp(want.data(), got.data(), want.size() * sizeof(float)))
            << k::isa_name(isa) << " cin" << s.cin << " " << s.h << "x" << s.w << " k" << s.k << " s"
            << s.stride << " block " << block << " p0 " << p0 << " kk0 " << kk0 << " kc " << kc;
      }
  }
}

TEST(Im2colPanels, SimdVariantsWriteTheBaselinesBits) {
  if (simd_isas().empty()) GTEST_SKIP() << "no SIMD im2col variant on this CPU";
  const Shape shapes[] = {
      {3, 13, 17, 3, 1},  {3, 13, 17, 3, 2},  {8, 9, 7, 1, 1},   {5, 20, 15, 1, 1},
      {29, 11, 10, 3, 1}, {16, 17, 33, 3, 2}, {5, 1, 1, 3, 1},   {4, 2, 40, 3, 1},
      {6, 30, 31, 3, 1},  {7, 15, 20, 3, 1},  {6, 30, 40, 3, 2}, {3, 9, 4, 3, 1},   // ow 4: 5 runs
      {3, 9, 3, 3, 1},    {2, 6, 1, 3, 1},    {2, 9, 2, 3, 2},   {3, 12, 14, 5, 1},
      {3, 12, 14, 5, 2},  {2, 11, 13, 7, 1},  {2, 11, 13, 7, 2}, {2, 10, 12, 9, 1},  // k 9: baseline
      {2, 10, 12, 3, 3},  {4, 24, 32, 3, 1},  {4, 24, 64, 3, 2}, {2, 8, 80, 3, 1},
      // Wide rows: interior panels (one run, every tap inside the row) take unmasked loads;
      // rows of 50 and 70 outputs also put panels across row ends, and the last panel's
      // stride-2 window would read one float past the row (and the image).
      {3, 10, 100, 3, 2}, {3, 6, 70, 3, 1},   {2, 7, 64, 3, 2},  {2, 5, 96, 5, 2},
  };
  for (const Shape& s : shapes)
    for (int block : {128, 384, 32, 48}) check_shape(s, block);
}

}  // namespace
