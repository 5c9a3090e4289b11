// Packed GEMM driver: packing of W into panel-16, cache blocking, threading and dispatch.
//
// Blocking (per chunk = a block of rows x a block of columns):
//   for each K block of kc (<= 256) steps:        // C partials stay in y between K blocks
//     for each MR-row tile: pack x[rows][K block] -> stack tile [kc][mr]  (L1, <= 12 KiB)
//       for each NR-column tile in the block:      // W block kc x <= 1024 columns ~ 1 MiB (L2)
//         micro-kernel (gemm_ukernel.h)
// The x tile is packed once per K block and reused by every column tile of the block (up to 32),
// so packing costs ~1/64 of the FMA work. Each output element is accumulated in increasing k by
// the same kernel whatever the blocking, so the result does not depend on the thread count.
#include <algorithm>
#include <cstring>

#include "gemm_ukernel.h"
#include "osmi/kernels/gemm.h"
#include "osmi/kernels/thread_pool.h"

namespace osmi::kernels {
namespace {

using detail::UkArgs;
using detail::UkTable;

constexpr int kKcMax = 256;
constexpr int kMaxBlockCols = 1024;  // W block of kc x 1024 floats = 1 MiB: half an L2

struct GemmJob {
  const UkTable* t;
  int m, n, k;
  const float* x;
  int ldx;
  const float* w;
  float* y;
  int ldy;
  const GemmEpilogue* ep;
  int tile_cols;        // np_max * 16
  int row_tiles, col_tiles;
  int row_blocks, col_blocks;
};

// dst[kk * mr + i] = src[i * ld + kk]: the micro-kernel broadcasts one element per row per k step.
void pack_rows(const float* src, int ld, int mr, int kc, float* dst) {
  for (int i = 0; i < mr; ++i) {
    const float* s = src + static_cast<size_t>(i) * ld;
    for (int kk = 0; kk < kc; ++kk) dst[kk * mr + i] = s[kk];
  }
}

void gemm_chunk(const GemmJob& j, int chunk) {
  const UkTable& t = *j.t;
  const int rb = chunk / j.col_blocks, cb = chunk % j.col_blocks;
  const int r_begin = static_cast<int>(int64_t(j.row_tiles) * rb / j.row_blocks) * t.mr_max;
  const int r_end = std::min(j.m, static_cast<int>(int64_t(j.row_tiles) * (rb + 1) / j.row_blocks) * t.mr_max);
  const int c_tile_begin = static_cast<int>(int64_t(j.col_tiles) * cb / j.col_blocks);
  const int c_tile_end = static_cast<int>(int64_t(j.col_tiles) * (cb + 1) / j.col_blocks);
  const int panels = (j.n + kGemmNr - 1) / kGemmNr;
  const size_t panel_floats = static_cast<size_t>(kGemmNr) * j.k;
  const GemmEpilogue& ep = *j.ep;

  alignas(64) float atile[kKcMax * detail::kMaxMr];
  for (int kk0 = 0;; kk0 += t.kc) {
    const int kc = std::min(t.kc, j.k - kk0);
    const bool first = kk0 == 0, last = kk0 + t.kc >= j.k;
    for (int r0 = r_begin; r0 < r_end; r0 += t.mr_max) {
      const int mr = std::min(t.mr_max, r_end - r0);
      const float* xs = j.x + static_cast<size_t>(r0) * j.ldx + kk0;
      const float* a = xs;  // one row: x itself is already [kc][1]
      if (mr > 1) {
        pack_rows(xs, j.ldx, mr, kc, atile);
        a = atile;
      }
      for (int ct = c_tile_begin; ct < c_tile_end; ++ct) {
        const int col0 = ct * j.tile_cols, p0 = col0 / kGemmNr;
        const int np = std::min(t.np_max, panels - p0);
        UkArgs g;
        g.kc = kc;
        g.a = a;
        g.a_stride = static_cast<size_t>(mr);
        g.b = j.w + p0 * panel_floats + static_cast<size_t>(kk0) * kGemmNr;
        g.b_panel = panel_floats;
        g.c = j.y + static_cast<size_t>(r0) * j.ldy + col0;
        g.ldc = static_cast<size_t>(j.ldy);
        g.ncols = std::min(np * kGemmNr, j.n - col0);
        g.load_c = !first;
        g.epilogue = last;
        g.bias = ep.bias ? ep.bias + col0 : nullptr;
        g.bias_per_row = false;
        g.res = ep.residual ? ep.residual + static_cast<size_t>(r0) * ep.ldr + col0 : nullptr;
        g.ldr = static_cast<size_t>(ep.ldr);
        g.act = ep.act;
        g.slope = ep.slope;
        t.fn[np - 1][mr](g);
      }
    }
    if (last) break;
  }
}

}  // namespace

size_t packed_weight_floats(int n, int k) {
  return static_cast<size_t>((n + kGemmNr - 1) / kGemmNr) * kGemmNr * static_cast<size_t>(k);
}

void pack_weight_nk(int n, int k, const float* w, float* packed) {
  const int panels = (n + kGemmNr - 1) / kGemmNr;
  for (int p = 0; p < panels; ++p) {
    float* dst = packed + static_cast<size_t>(p) * kGemmNr * k;
    for (int kk = 0; kk < k; ++kk)
      for (int j = 0; j < kGemmNr; ++j) {
        const int row = p * kGemmNr + j;
        dst[static_cast<size_t>(kk) * kGemmNr + j] = row < n ? w[static_cast<size_t>(row) * k + kk] : 0.0f;
      }
  }
}

GemmPlan plan_gemm(int m, int n, int k, int threads) {
  const UkTable& t = detail::ukernels_for(active_isa());
  GemmPlan p;
  p.tile_cols = t.np_max * kGemmNr;
  p.row_tiles = std::max(1, (m + t.mr_max - 1) / t.mr_max);
  p.col_tiles = std::max(1, (n + p.tile_cols - 1) / p.tile_cols);
  p.col_blocks = (p.col_tiles * p.tile_cols + kMaxBlockCols - 1) / kMaxBlockCols;
  p.row_blocks = 1;
  // Below ~32k MACs a fork/join costs more than the work it would split.
  if (threads > 1 && int64_t(m) * n * k >= (int64_t(1) << 15)) {
    const int want = 2 * threads;  // two chunks per thread absorb a slow or preempted core
    if (p.col_blocks < want) p.row_blocks = std::min(p.row_tiles, (want + p.col_blocks - 1) / p.col_blocks);
    if (p.col_blocks * p.row_blocks < want)
      p.col_blocks = std::min(p.col_tiles, (want + p.row_blocks - 1) / p.row_blocks);
  }
  return p;
}

void gemm_packed(int m, int n, int k, const float* x, int ldx, const float* packed_w, float* y,
                 int ldy, const GemmEpilogue& ep, ThreadPool* pool) {
  if (m <= 0 || n <= 0) return;
  const UkTable& t = detail::ukernels_for(active_isa());
  static_assert(kKcMax >= 256, "the ISA tables use kc <= 256");
  const GemmPlan plan = plan_gemm(m, n, k, pool ? pool->threads() : 1);
  GemmJob j{&t, m, n, k, x, ldx, packed_w, y, ldy, &ep, plan.tile_cols,
            plan.row_tiles, plan.col_tiles, plan.row_blocks, plan.col_blocks};
  const int chunks = plan.row_blocks * plan.col_blocks;
  if (!pool || chunks == 1) {
    for (int c = 0; c < chunks; ++c) gemm_chunk(j, c);
    return;
  }
  pool->parallel_for(chunks, [&j](int c) { gemm_chunk(j, c); });
}

}  // namespace osmi::kernels
