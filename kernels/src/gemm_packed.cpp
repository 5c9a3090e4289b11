// Packed GEMM driver: packing of W into panel-16, cache blocking, threading and dispatch.
//
// Blocking, per chunk (= a block of rows x a block of columns, one pool task):
//   for each K super-block (several K blocks, packed x <= 1 MiB):
//     pack x[chunk rows][super-block] -> [K block][row tile][kc][mr]  (scratch: L2)
//     for each NR-column tile of the chunk:
//       for each K block of kc = 256 steps:          // W slice kc x 32 = 32 KiB: stays in L1
//         for each MR-row tile of the chunk:         // x tile streams from L2 (48 B per k step)
//           micro-kernel (gemm_ukernel.h)            // C partials stay in y between K blocks
// Without caller scratch the x block lives on the stack (48 KiB), so chunks have <= 48 rows
// and super-blocks are one K block: same arithmetic, more W re-reads from L3.
// A chunk of one row (m = 1) skips all of this: gemv_chunk streams its panels through the
// table's GEMV kernel, several panels per call (same arithmetic again).
// Why this order (BLIS's, with the roles of the operands swapped): the packed weights put the
// panels of one K row 16·k floats apart, a power of two for the model's k = 256/2048, so a
// "W block in L2" scheme would map every panel of a K row to the same L2 set and get ~1/8 of
// the cache. A W slice of one column tile is contiguous per panel and sits in L1 instead, and
// each W element is fetched from L3 once per row block, not once per row tile.
// Each output element is accumulated in increasing k by the same kernel whatever the blocking,
// so the result does not depend on the thread count or on whether scratch was supplied.
#include <algorithm>
#include <cstring>

#if defined(__SSE2__)
#include <immintrin.h>
#endif
#include <cstdlib>

#include "gemm_ukernel.h"
#include "osmi/kernels/gemm.h"
#include "osmi/kernels/thread_pool.h"

namespace osmi::kernels {
namespace {

using detail::UkArgs;
using detail::UkTable;

constexpr int kKc = 256;                  // K block: W slice 256 x 32 = 32 KiB in L1
constexpr int kMaxChunkCols = 2048;       // one chunk per thread needs no more
constexpr int kStackPackFloats = 12288;   // 48 KiB: x block of the no-scratch entry point
constexpr int kSuperBlockFloats = 262144; // 1 MiB: packed x super-block with caller scratch

int round_up(int v, int m) { return (v + m - 1) / m * m; }

struct GemmJob {
  const UkTable* t;
  int m, n, k;
  const float* x;
  int ldx;
  const float* w;
  float* y;
  int ldy;
  const GemmEpilogue* ep;
  GemmPlan plan;
  float* scratch;           // nullptr: pack into a stack buffer
  size_t scratch_per_thread;
  int ks;                   // K super-block (multiple of kKc) packed at once
};

// Floats in one packed W panel (kGemmNr columns over all of K): the stride from panel to panel.
size_t panel_floats(const GemmJob& j) { return static_cast<size_t>(kGemmNr) * j.k; }

// K super-block for a chunk of up to `rows` rows: as many K blocks as keep the packed x block
// within ~1 MiB (half the L2 next to the W slices and C tiles), at least one, at most all of K.
int super_block_k(int rows, int k, int budget_floats) {
  const int blocks = std::max(1, budget_floats / (std::max(rows, 1) * kKc));
  return std::max(kKc, std::min(blocks * kKc, round_up(std::max(k, 1), kKc)));
}

// Transposes one tile: d[kk * mr + i] = x[i * ld + kk] for i < mr, kk < kc. On x86-64 whole
// 4x4 blocks go through SSE registers (baseline ISA, ~4x faster than element copies, which
// matters when a chunk has few column tiles to amortise the packing over).
void pack_tile(const float* x, size_t ld, int mr, int kc, float* d) {
  int i0 = 0;
#if defined(__SSE2__)
  for (; i0 + 4 <= mr; i0 += 4) {
    const float* r0 = x + i0 * ld;
    const float* r1 = r0 + ld;
    const float* r2 = r1 + ld;
    const float* r3 = r2 + ld;
    int kk = 0;
    for (; kk + 4 <= kc; kk += 4) {
      __m128 a = _mm_loadu_ps(r0 + kk), b = _mm_loadu_ps(r1 + kk), c = _mm_loadu_ps(r2 + kk),
             e = _mm_loadu_ps(r3 + kk);
      _MM_TRANSPOSE4_PS(a, b, c, e);
      _mm_storeu_ps(d + (kk + 0) * mr + i0, a);
      _mm_storeu_ps(d + (kk + 1) * mr + i0, b);
      _mm_storeu_ps(d + (kk + 2) * mr + i0, c);
      _mm_storeu_ps(d + (kk + 3) * mr + i0, e);
    }
    for (; kk < kc; ++kk) {
      d[kk * mr + i0 + 0] = r0[kk];
      d[kk * mr + i0 + 1] = r1[kk];
      d[kk * mr + i0 + 2] = r2[kk];
      d[kk * mr + i0 + 3] = r3[kk];
    }
  }
#endif
  for (int i = i0; i < mr; ++i) {
    const float* s = x + i * ld;
    for (int kk = 0; kk < kc; ++kk) d[kk * mr + i] = s[kk];
  }
}

// dst[(t * kc + kk) * mr_max + i] = x[(t * mr_max + i) * ld + kk]: per row tile t, the
// micro-kernel broadcasts one element of each row per k step. A last partial tile uses its own
// row count as stride, as the kernel for that row count expects.
void pack_rows(const float* x, int ld, int rows, int mr_max, int kc, float* dst) {
  for (int t0 = 0; t0 < rows; t0 += mr_max)
    pack_tile(x + static_cast<size_t>(t0) * ld, static_cast<size_t>(ld), std::min(mr_max, rows - t0),
              kc, dst + static_cast<size_t>(t0) * kc);
}

// The W slice the chunk uses after (kb, ct): the next K block of this column tile inside the
// super-block, else the first K block of the next column tile; none after the last.
struct NextSlice {
  const float* panel[2] = {nullptr, nullptr};
  int lines_per_panel = 1;  // 64-byte lines = K steps (16 floats per panel row)
  int lines = 0;
};
NextSlice next_slice(const GemmJob& j, int ks0, int ksz, int kb, int ct, int c_tile_end, int tile_cols,
                     int panels) {
  NextSlice s;
  int kk, p;
  if ((kb + 1) * kKc < ksz) {
    kk = ks0 + (kb + 1) * kKc;
    p = ct * tile_cols / kGemmNr;
  } else if (ct + 1 < c_tile_end) {
    kk = ks0;
    p = (ct + 1) * tile_cols / kGemmNr;
  } else {
    return s;
  }
  const int np = std::min(tile_cols / kGemmNr, panels - p);
  const size_t panel_stride = panel_floats(j);
  s.lines_per_panel = std::min(kKc, j.k - kk);
  for (int q = 0; q < np; ++q) s.panel[q] = j.w + (p + q) * panel_stride + static_cast<size_t>(kk) * kGemmNr;
  s.lines = np * s.lines_per_panel;
  return s;
}

// The kernel arguments fixed for one column tile (columns col0 .. col0 + ncols of y): W's panel
// stride, y's row stride, bias per column and the epilogue; the K block, rows and pointers into
// x, W and y are the caller's.
UkArgs column_tile_args(const GemmJob& j, int col0, int ncols) {
  const GemmEpilogue& ep = *j.ep;
  UkArgs g{};
  g.b_panel = panel_floats(j);
  g.ldc = static_cast<size_t>(j.ldy);
  g.ncols = ncols;
  g.bias = ep.bias ? ep.bias + col0 : nullptr;
  g.bias_per_row = false;
  g.ldr = static_cast<size_t>(ep.ldr);
  g.act = ep.act;
  g.slope = ep.slope;
  return g;
}

// One row of x (a GEMV, or a chunk's last row): the table's GEMV kernel over groups of full
// panels, whole K per call, into a stack tile that gemv_finish then writes to y; a last partial
// panel goes through the one-row micro-kernel as before. Every element is the same FMA chain as
// on the general path, so which path ran never shows in the result.
void gemv_chunk(const GemmJob& j, int row, int col_begin, int col_end) {
  const UkTable& t = *j.t;
  const GemmEpilogue& ep = *j.ep;
  const size_t panel_stride = panel_floats(j);
  const float* a = j.x + static_cast<size_t>(row) * j.ldx;
  float* y = j.y + static_cast<size_t>(row) * j.ldy;
  const float* res = ep.residual ? ep.residual + static_cast<size_t>(row) * ep.ldr : nullptr;
  const int full_end = col_begin + (col_end - col_begin) / kGemmNr * kGemmNr;
  int col0 = col_begin;
  alignas(64) float acc[detail::kGemvMaxPanels * kGemmNr];
  while (col0 < full_end) {
    const int panels = std::min(t.gemv_panels, (full_end - col0) / kGemmNr);
    t.gemv(j.k, a, j.w + col0 / kGemmNr * panel_stride, panel_stride, panels, acc);
    detail::gemv_finish(acc, panels * kGemmNr, ep.bias ? ep.bias + col0 : nullptr,
                        res ? res + col0 : nullptr, ep.act, ep.slope, y + col0);
    col0 += panels * kGemmNr;
  }
  if (col0 >= col_end) return;
  UkArgs g = column_tile_args(j, col0, col_end - col0);
  g.kc = j.k;
  g.a = a;
  g.a_stride = 1;
  g.b = j.w + col0 / kGemmNr * panel_stride;
  g.c = y + col0;
  g.load_c = false;
  g.epilogue = true;
  g.res = res ? res + col0 : nullptr;
  t.fn[0][1](g);
}

void gemm_chunk(const GemmJob& j, int chunk, int thread, float* pack) {
  const UkTable& t = *j.t;
  const GemmPlan& pl = j.plan;
  const int rb = chunk / pl.col_blocks, cb = chunk % pl.col_blocks;
  const int r_begin = static_cast<int>(int64_t(pl.row_tiles) * rb / pl.row_blocks) * t.mr_max;
  const int r_end =
      std::min(j.m, static_cast<int>(int64_t(pl.row_tiles) * (rb + 1) / pl.row_blocks) * t.mr_max);
  const int c_tile_begin = static_cast<int>(int64_t(pl.col_tiles) * cb / pl.col_blocks);
  const int c_tile_end = static_cast<int>(int64_t(pl.col_tiles) * (cb + 1) / pl.col_blocks);
  const int panels = (j.n + kGemmNr - 1) / kGemmNr;
  const size_t panel_stride = panel_floats(j);
  const GemmEpilogue& ep = *j.ep;
  if (j.scratch) pack = j.scratch + j.scratch_per_thread * thread;
  const int rows = r_end - r_begin;
  if (rows <= 0) return;
  // One row is already laid out as the kernel wants ([kc][1]); skip the copy (GEMV).
  const bool direct = rows == 1;
  if (direct && t.gemv)
    return gemv_chunk(j, r_begin, c_tile_begin * pl.tile_cols, std::min(j.n, c_tile_end * pl.tile_cols));
  const size_t sub_block = static_cast<size_t>(rows) * kKc;  // floats per packed K block

  // K super-blocks of j.ks (a multiple of kKc): x[rows][super-block] is packed once, then each
  // column tile runs all its K blocks back to back, so its C tile stays in L1/L2 between them
  // instead of being swept from L3 once per K block.
  for (int ks0 = 0;; ks0 += j.ks) {
    const int ksz = std::min(j.ks, j.k - ks0);
    if (!direct)
      for (int kb = 0; kb * kKc < ksz || kb == 0; ++kb)
        pack_rows(j.x + static_cast<size_t>(r_begin) * j.ldx + ks0 + kb * kKc, j.ldx, rows,
                  t.mr_max, std::min(kKc, ksz - kb * kKc), pack + kb * sub_block);
    for (int ct = c_tile_begin; ct < c_tile_end; ++ct) {
      const int col0 = ct * pl.tile_cols, p0 = col0 / kGemmNr;
      const int np = std::min(t.np_max, panels - p0);
      const detail::UkFn* fns = t.fn[np - 1];
      UkArgs g = column_tile_args(j, col0, std::min(np * kGemmNr, j.n - col0));
      for (int kb = 0; kb * kKc < ksz || kb == 0; ++kb) {
        const int kk0 = ks0 + kb * kKc;
        g.kc = std::min(kKc, j.k - kk0);
        g.b = j.w + p0 * panel_stride + static_cast<size_t>(kk0) * kGemmNr;
        g.load_c = kk0 != 0;
        g.epilogue = kk0 + kKc >= j.k;
        const NextSlice next = next_slice(j, ks0, ksz, kb, ct, c_tile_end, pl.tile_cols, panels);
        const int row_tiles = (rows + t.mr_max - 1) / t.mr_max;
        const int lines_per_call = (next.lines + row_tiles - 1) / row_tiles;
        int line = 0;
        for (int r0 = r_begin; r0 < r_end; r0 += t.mr_max) {
          const int mr = std::min(t.mr_max, r_end - r0);
          // Pull a share of the next W slice into L2 while this one is in use, so the first row
          // tile of the next slice does not wait on L3/DRAM for each of its 32 KiB. The kernel
          // spreads its share through its k loop; the part of a share that crosses into the
          // next panel (once per slice) is issued here.
          g.pf = nullptr;
          g.pf_lines = 0;
          if (const int e = std::min(next.lines, line + lines_per_call); line < e) {
            const int lpp = next.lines_per_panel, q = line / lpp;
            g.pf = next.panel[q] + (line % lpp) * 16;
            g.pf_lines = std::min(e, (q + 1) * lpp) - line;
            if (const int rest = e - line - g.pf_lines; rest > 0) detail::prefetch_lines_l2(next.panel[q + 1], rest);
            line = e;
          }
          g.a = direct ? j.x + static_cast<size_t>(r0) * j.ldx + kk0
                       : pack + kb * sub_block + static_cast<size_t>(r0 - r_begin) * g.kc;
          g.a_stride = static_cast<size_t>(mr);
          g.c = j.y + static_cast<size_t>(r0) * j.ldy + col0;
          g.res = ep.residual ? ep.residual + static_cast<size_t>(r0) * ep.ldr + col0 : nullptr;
          fns[mr](g);
        }
      }
    }
    if (ks0 + j.ks >= j.k) break;
  }
}

GemmPlan make_plan(const UkTable& t, int m, int n, int k, int threads, int max_rows_per_block) {
  GemmPlan p;
  p.tile_cols = t.np_max * kGemmNr;
  p.row_tiles = std::max(1, (m + t.mr_max - 1) / t.mr_max);
  p.col_tiles = std::max(1, (n + p.tile_cols - 1) / p.tile_cols);
  const int max_tiles_per_block = std::max(1, max_rows_per_block / t.mr_max);
  p.row_blocks = (p.row_tiles + max_tiles_per_block - 1) / max_tiles_per_block;
  p.col_blocks = (p.col_tiles * p.tile_cols + kMaxChunkCols - 1) / kMaxChunkCols;
  // Below ~32k MACs a fork/join costs more than the work it would split.
  if (threads > 1 && int64_t(m) * n * std::max(k, 1) >= (int64_t(1) << 15)) {
    const int want = 2 * threads;  // two chunks per thread absorb a slow or preempted core
    // Split columns first (each chunk reads only its share of W but packs all of its rows of x)
    // or rows first (each chunk packs only its rows but reads all of W), whichever moves less
    // per chunk, counting a packed x element twice (a strided read and a store) and a W element
    // once. For 300 x 256 x 2048 splitting columns left each thread packing all 300 rows of x
    // for 64 columns of work: 1.21x at 2 threads with rows first (300 x 256 x 256: 1.16x), while
    // 300 x 2048 x 2048 keeps the column split (rows first: 0.95x), measured side by side.
    auto split = [&](GemmPlan q, bool rows_first) {
      if (rows_first && q.row_blocks * q.col_blocks < want)
        q.row_blocks = std::min(q.row_tiles, (want + q.col_blocks - 1) / q.col_blocks);
      if (q.row_blocks * q.col_blocks < want)
        q.col_blocks = std::min(q.col_tiles, (want + q.row_blocks - 1) / q.row_blocks);
      if (q.row_blocks * q.col_blocks < want)
        q.row_blocks = std::min(q.row_tiles, (want + q.col_blocks - 1) / q.col_blocks);
      return q;
    };
    auto traffic = [&](const GemmPlan& q) {
      const int64_t rows = int64_t((q.row_tiles + q.row_blocks - 1) / q.row_blocks) * t.mr_max;
      const int64_t cols = int64_t((q.col_tiles + q.col_blocks - 1) / q.col_blocks) * q.tile_cols;
      return 2 * std::min<int64_t>(rows, m) + std::min<int64_t>(cols, n);
    };
    const GemmPlan by_cols = split(p, false), by_rows = split(p, true);
    p = traffic(by_rows) < traffic(by_cols) ? by_rows : by_cols;
  }
  (void)k;
  return p;
}

// Row-block limit and K super-block, identical for planning, scratch sizing and running.
struct Blocking {
  int max_rows;       // rows per chunk
  int ks;             // K super-block
};
Blocking blocking(const UkTable& t, int m, int k, bool with_scratch) {
  const int kc = std::min(kKc, std::max(k, 1));
  if (!with_scratch)
    return {std::max(t.mr_max, kStackPackFloats / kc / t.mr_max * t.mr_max), kKc};
  const int rows = round_up(std::max(m, 1), detail::kMaxMr);
  return {rows, super_block_k(rows, k, kSuperBlockFloats)};
}

void run_gemm(int m, int n, int k, const float* x, int ldx, const float* packed_w, float* y,
              int ldy, const GemmEpilogue& ep, ThreadPool* pool, float* scratch) {
  if (m <= 0 || n <= 0) return;
  const UkTable& t = detail::ukernels_for(active_isa());
  const int threads = pool ? pool->threads() : 1;
  const Blocking bl = blocking(t, m, k, scratch != nullptr);
  GemmJob j{&t, m, n, k, x, ldx, packed_w, y, ldy, &ep,
            make_plan(t, m, n, k, threads, bl.max_rows), scratch,
            static_cast<size_t>(bl.max_rows) * bl.ks, bl.ks};
  const int chunks = j.plan.row_blocks * j.plan.col_blocks;
  auto body = [](void* c, int chunk, int thread) {
    const GemmJob& job = *static_cast<const GemmJob*>(c);
    if (job.scratch) {
      gemm_chunk(job, chunk, thread, nullptr);
    } else {
      alignas(64) float pack[kStackPackFloats];
      gemm_chunk(job, chunk, thread, pack);
    }
  };
  if (!pool || chunks == 1) {
    for (int c = 0; c < chunks; ++c) body(&j, c, 0);
    return;
  }
  pool->run_indexed(chunks, body, &j);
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
        dst[static_cast<size_t>(kk) * kGemmNr + j] =
            row < n ? w[static_cast<size_t>(row) * k + kk] : 0.0f;
      }
  }
}

size_t gemm_packed_scratch_floats(int m, int k, int threads) {
  const int rows = round_up(std::max(m, 1), detail::kMaxMr);
  return static_cast<size_t>(std::max(threads, 1)) * rows * super_block_k(rows, k, kSuperBlockFloats);
}

GemmPlan plan_gemm(int m, int n, int k, int threads, bool with_scratch) {
  const UkTable& t = detail::ukernels_for(active_isa());
  return make_plan(t, m, n, k, threads, blocking(t, m, k, with_scratch).max_rows);
}

void gemm_packed(int m, int n, int k, const float* x, int ldx, const float* packed_w, float* y,
                 int ldy, const GemmEpilogue& ep, ThreadPool* pool) {
  run_gemm(m, n, k, x, ldx, packed_w, y, ldy, ep, pool, nullptr);
}

void gemm_packed(int m, int n, int k, const float* x, int ldx, const float* packed_w, float* y,
                 int ldy, const GemmEpilogue& ep, ThreadPool* pool, float* scratch) {
  run_gemm(m, n, k, x, ldx, packed_w, y, ldy, ep, pool, scratch);
}

}  // namespace osmi::kernels
