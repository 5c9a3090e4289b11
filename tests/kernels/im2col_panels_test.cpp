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
#include <string>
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
  const d::Im2colSrc src{x.data(), s.cin, s.h, s.w, s.k, s.stride, ow, npix};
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

// im2col_block_runs, what conv2d_packed prefetches of a later pixel block's input: every input
// float that block's im2col reads for channels whose first tap lies in the K block is in
// one of the lines that prefetching that channel's run fetches, the runs are no longer than
// the rows (or, for 1x1, the pixels) it reads plus two lines, and a block past the image has
// none. Coverage is exact arithmetic, so there is no tolerance. A miss would only cost speed,
// but conv2d_packed relies on the coverage.
void check_block_runs(const Shape& s, int block) {
  const int pad = s.k / 2, taps = s.k * s.k;
  const int oh = (s.h + 2 * pad - s.k) / s.stride + 1, ow = (s.w + 2 * pad - s.k) / s.stride + 1;
  const int npix = oh * ow, kdim = s.cin * taps;
  const size_t plane = size_t(s.h) * s.w;
  const std::vector<float> x(s.cin * plane + 16);
  const d::Im2colSrc src{x.data(), s.cin, s.h, s.w, s.k, s.stride, ow, npix};
  const std::string where = "cin" + std::to_string(s.cin) + " " + std::to_string(s.h) + "x" +
                            std::to_string(s.w) + " k" + std::to_string(s.k) + " s" +
                            std::to_string(s.stride) + " block " + std::to_string(block);
  for (int q0 = 0; q0 <= npix; q0 += block)  // the last one starts past the image
    for (int kc : {256, 7}) {
      for (int kk0 = 0; kk0 < kdim; kk0 += kc) {
        const d::PrefetchRuns in = d::im2col_block_runs(src, q0, block, kk0, std::min(kc, kdim - kk0));
        const int q1 = std::min(npix, q0 + block);
        int c0 = -1, channels = 0;  // channels whose tap 0 is in [kk0, kk0 + kc)
        for (int c = 0; c < s.cin; ++c)
          if (c * taps >= kk0 && c * taps < kk0 + kc) c0 = c0 < 0 ? c : c0, ++channels;
        if (q0 >= npix || channels == 0) {
          ASSERT_EQ(in.runs, 0) << where << " q0 " << q0 << " kk0 " << kk0;
          continue;
        }
        ASSERT_EQ(in.runs, channels) << where << " q0 " << q0 << " kk0 " << kk0;
        ASSERT_EQ(in.stride, std::ptrdiff_t(plane)) << where;
        int iy_lo = s.h, iy_hi = -1;
        for (int c = c0; c < c0 + channels; ++c) {
          // The lines a prefetch of each of the run's addresses fetches.
          const uintptr_t line0 = reinterpret_cast<uintptr_t>(in.first + (c - c0) * plane) / 64;
          for (int p = q0; p < q1; ++p)
            for (int ky = 0; ky < s.k; ++ky)
              for (int kx = 0; kx < s.k; ++kx) {
                const int iy = p / ow * s.stride + ky - pad, ix = p % ow * s.stride + kx - pad;
                if (iy < 0 || iy >= s.h || ix < 0 || ix >= s.w) continue;
                iy_lo = std::min(iy_lo, iy), iy_hi = std::max(iy_hi, iy);
                const uintptr_t line = reinterpret_cast<uintptr_t>(&x[c * plane + size_t(iy) * s.w + ix]) / 64;
                ASSERT_TRUE(line >= line0 && line < line0 + in.lines)
                    << where << " q0 " << q0 << " kk0 " << kk0 << " channel " << c << " pixel " << p;
              }
        }
        const int floats = s.k == 1 && s.stride == 1 ? q1 - q0 : (iy_hi - iy_lo + 1) * s.w;
        EXPECT_LE(in.lines, (floats + 15) / 16 + 2) << where << " q0 " << q0;
      }
    }
}

TEST(Im2colPanels, BlockRunsCoverWhatTheBlocksIm2colReads) {
  const Shape shapes[] = {
      {64, 24, 40, 1, 1}, {130, 9, 7, 1, 1},  {5, 20, 15, 1, 1}, {29, 11, 10, 3, 1},
      {16, 17, 33, 3, 2}, {3, 12, 14, 5, 1}, {2, 11, 13, 7, 2}, {40, 30, 31, 3, 1},
  };
  for (const Shape& s : shapes)
    for (int block : {128, 32, 48, 384}) check_block_runs(s, block);
}

// A tall block's run stops at 128 lines (plus up to two for its place in its lines).
TEST(Im2colPanels, BlockRunsAreCappedAt128Lines) {
  const Shape s{4, 40, 700, 3, 1};
  const int npix = s.h * s.w;
  const std::vector<float> x(size_t(s.cin) * s.h * s.w);
  const d::Im2colSrc src{x.data(), s.cin, s.h, s.w, s.k, s.stride, s.w, npix};
  const d::PrefetchRuns in = d::im2col_block_runs(src, 384, 384, 0, s.cin * 9);
  EXPECT_EQ(in.runs, s.cin);
  EXPECT_GE(in.lines, 128);
  EXPECT_LE(in.lines, 130);
}

}  // namespace
