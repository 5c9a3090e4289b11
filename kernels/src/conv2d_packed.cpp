// Implicit-GEMM convolution on the GEMM micro-kernels (see conv.h for the layout).
//
// Per chunk (a block of <= 128 output pixels, or of a small image one block per thread, x a
// range of 12-channel tiles, one pool task):
//   for each K block of 256 rows of the im2col matrix:
//     build col[K block][pixel block] as 16-pixel panels in the thread's scratch (<= 384 KiB, L2)
//     for each 32-pixel (AVX-512) / 16-pixel column tile:  // col slice 256 x 32 = 32 KiB: L1
//       for each channel tile (mr rows):     // weight K block (cout x 256, <= 1.8 MiB) from L2
//         micro-kernel, C = y[co][p] with ldc = oh*ow: NCHW rows, bias per row; its k loop
//         also prefetches a share of the next block's input and output lines into L2
// This is the GEMM driver's order (the vector operand's slice in L1, the broadcast operand
// streaming from L2, 48 B per k step); 128 pixels keep the C block (cout x 128) in L2 too.
// The im2col copy costs one load+store per element and is shared by every output channel
// (>= 32 of them in DarkNet), against cout/32 FMA cycles per element for the kernel.
// Every output element is one in-order FMA chain over kk, whatever the chunking: the result is
// independent of the thread count.
#include <algorithm>

#include "gemm_ukernel.h"
#include "im2col_panels.h"
#include "prefetch_runs.h"
#include "osmi/kernels/conv.h"
#include "osmi/kernels/thread_pool.h"

namespace osmi::kernels {
namespace {

using detail::UkArgs;
using detail::UkTable;

constexpr int kConvKc = 256;
constexpr int kPixBlock = 128;
constexpr int kMaxSingleBlock = 384;  // col block 384 x 256 = 384 KiB, still in L2
constexpr int kPanel = 16;
static_assert(kMaxSingleBlock <= detail::kIm2colMaxPixels && kPixBlock <= detail::kIm2colMaxPixels);
constexpr int kTilesPerCoBlock = 32;  // 384 channels

int round_up(int v, int m) { return (v + m - 1) / m * m; }

struct PixelBlocking {
  int nb;      // pixels per block (multiple of 32)
  int blocks;
};
PixelBlocking pixel_blocking(int npix, int threads) {
  int blocks = std::max(1, (npix + kPixBlock - 1) / kPixBlock);
  // A small image (the deep DarkNet stages and the fusion convs: 15x20 = 300 pixels at 480x640,
  // with the largest weights, up to 115 MB) is cut into one block per thread, at most as many
  // as blocks of 128 would give: the weights stream from memory once per block, so one thread
  // reads them once, not 3 times (1.07-1.2x on those convs at 1 thread), and several threads still
  // split pixels before channels, so no two chunks repeat the same im2col work more than before.
  if (npix <= kMaxSingleBlock) blocks = std::min(blocks, std::max(threads, 1));
  const int nb = round_up((npix + blocks - 1) / blocks, 32);
  return {nb, (npix + nb - 1) / nb};
}

struct ConvJob {
  const UkTable* t;
  Conv2dShape s;
  int oh, ow, npix, kdim;
  const float* x;
  const float* w;
  const float* bias;
  const float* res;
  Act act;
  float slope;
  float* y;
  float* scratch;
  size_t per_thread;
  int kc;
  PixelBlocking pb;
  int co_tiles, co_blocks;
  detail::Im2colSrc src;
  detail::Im2colFn im2col;  // the active ISA's variant
  bool prefetch_every_block;  // a chunk's weights outgrow L2: later pixel blocks meet them cold too
  int ahead;                  // pixel blocks from a chunk's to the next one its thread is likely to run
};

// Prefetch runs dealt out to kernel calls, `share` runs per call, in order.
struct RunDealer {
  detail::PrefetchRuns r;
  int share = 0, next = 0;
  void deal(int calls) { share = (r.runs + calls - 1) / std::max(calls, 1); }
  bool left() const { return next < r.runs; }
  void give(UkArgs& g, int runs) {
    const int n = std::min(runs, r.runs - next);
    g.pf = r.first + next * r.stride;
    g.pf_lines = n * r.lines;
    g.pf_run_lines = r.lines;
    g.pf_run_stride = r.stride;
    next += n;
  }
  void give(UkArgs& g) { give(g, share); }
  void rest() {  // what no call took, back to back
    if (!left()) return;
    UkArgs h{};
    give(h, r.runs);
    detail::PrefetchCursor(h).rest();
  }
};

void conv_chunk(const ConvJob& j, int chunk, int thread) {
  const UkTable& t = *j.t;
  const int pbi = chunk % j.pb.blocks, cbi = chunk / j.pb.blocks;
  const int p_begin = pbi * j.pb.nb, count = std::min(j.pb.nb, j.npix - p_begin);
  const int ct_begin = static_cast<int>(int64_t(j.co_tiles) * cbi / j.co_blocks);
  const int ct_end = static_cast<int>(int64_t(j.co_tiles) * (cbi + 1) / j.co_blocks);
  if (count <= 0 || ct_begin >= ct_end) return;
  float* col = j.scratch + j.per_thread * thread;
  const int panels = (count + kPanel - 1) / kPanel;
  const int tile_cols = t.np_max * kPanel;
  const size_t npix = static_cast<size_t>(j.npix);

  UkArgs g;
  g.ldc = npix;
  g.bias_per_row = true;
  g.ldr = npix;
  g.act = j.act;
  g.slope = j.slope;
  g.a_stride = kConvRowTile;
  const int subs = (kConvRowTile + t.mr_max - 1) / t.mr_max;  // kernel calls per channel tile
  const bool pf_block = j.prefetch_every_block || pbi < 2;   // see the prefetch comment below
  // Whether tile ct's calls on the first pixel tile prefetch the next weight tile: it has a next
  // tile in its channel sub-block (below), and the block prefetches weights at all.
  auto weight_pf = [&](int ct) {
    return pf_block && (ct - ct_begin) % kTilesPerCoBlock != kTilesPerCoBlock - 1 && ct + 1 < ct_end;
  };
  // Kernel calls per K block (channel tiles x their mr_max sub-tiles x column tiles), and those
  // of them that carry the next weight tile's prefetch instead.
  int tile_calls = 0, weight_pf_calls = 0;
  for (int ct = ct_begin; ct < ct_end; ++ct) {
    const int n = std::min(subs, (j.s.cout - ct * kConvRowTile + t.mr_max - 1) / t.mr_max);
    tile_calls += n;
    if (weight_pf(ct)) weight_pf_calls += n;
  }
  const int free_calls = (count + tile_cols - 1) / tile_cols * tile_calls - weight_pf_calls;
  // The pixel block this thread is likely to run next: the pool deals chunks in order to
  // whichever thread is free, so with equal chunks that is `threads` blocks on, not the next.
  const int next_p = p_begin + j.ahead * j.pb.nb;
  const int next_count = std::min(j.pb.nb, j.npix - next_p);
  const int row_begin = ct_begin * kConvRowTile, rows = std::min(j.s.cout, ct_end * kConvRowTile) - row_begin;
  for (int kk0 = 0;; kk0 += j.kc) {
    const int kc = std::min(j.kc, j.kdim - kk0);
    const bool last_kb = kk0 + j.kc >= j.kdim;
    j.im2col(j.src, p_begin, count, kk0, kc, col);
    // Prefetches into L2 for that next block, spread through the k loops of the kernel calls
    // that do not prefetch weights, a whole number of runs per call, alternating between:
    // - its input for this K block: each channel row of a block is a separate short stream
    //   (cin of them), too many for the hardware prefetchers. (Sessions 7-22 issued these in one
    //   burst during the copy; then the 1x1 convs spent a quarter of their time in im2col.)
    // - during the last K block, its output rows: its first K block's stores would otherwise
    //   each wait for a read for ownership from L3 or DRAM (dn0 writes 39 MB). A read prefetch
    //   is enough: a line no other core holds arrives exclusive, and the store then owns it.
    //   (PREFETCHW would need -mprfchw, a feature the dispatcher does not check.)
    // Side by side on Zen 5 (bench/README.md, session 23): 1.2-1.6x on the high-resolution
    // layers (dn0-dn4) at 1 and 2 threads, level on the small maps.
    RunDealer in{detail::im2col_block_runs(j.src, next_p, j.pb.nb, kk0, kc)};
    RunDealer out{last_kb && next_count > 0 ? detail::plane_runs(j.y, npix, row_begin, rows, next_p, next_p + next_count)
                                            : detail::PrefetchRuns{}};
    const int out_calls = out.r.runs > 0 && in.r.runs > 0 ? free_calls / 2 : out.r.runs > 0 ? free_calls : 0;
    in.deal(free_calls - out_calls);
    out.deal(out_calls);
    int call = 0;
    g.kc = kc;
    g.b_panel = static_cast<size_t>(kc) * kPanel;
    g.load_c = kk0 != 0;
    g.epilogue = kk0 + j.kc >= j.kdim;
    // Next-tile weight prefetch (below): the 64-byte lines of one tile's K block, shared out
    // over the tile's kConvRowTile / mr kernel calls.
    const int pf_lines = (kc * kConvRowTile + 15) / 16;
    const int pf_share = (pf_lines + subs - 1) / subs;
    // Channel sub-blocks keep the weight K block (<= 32 tiles x 12 KiB) in L2 next to the col
    // block and the C block, whatever cout is (1792 in the fusion would need 1.8 MiB).
    for (int cb0 = ct_begin; cb0 < ct_end; cb0 += kTilesPerCoBlock) {
      const int cb1 = std::min(ct_end, cb0 + kTilesPerCoBlock);
      for (int pp = 0; pp * tile_cols < count; ++pp) {
        const int np = std::min(t.np_max, panels - pp * t.np_max);
        const size_t p = static_cast<size_t>(p_begin) + pp * tile_cols;
        const detail::UkFn* fns = t.fn[np - 1];
        g.ncols = std::min(np * kPanel, count - pp * tile_cols);
        g.b = col + static_cast<size_t>(pp) * t.np_max * g.b_panel;
        for (int ct = cb0; ct < cb1; ++ct) {
          // The first pixel tile meets each weight tile's K block (12 x kc floats, contiguous)
          // cold, from L3 or DRAM; later ones find it in L2. Pull the next tile's block into L2
          // while this one computes, so that pass does not wait on memory once per tile: the
          // kernels of this tile (kConvRowTile / mr of them) each spread a share through
          // their k loops (issued back to back, the prefetches stalled: 5% of dn8's time).
          // Weights that fit in L2 are cold only for a thread's first pixel block: blocks 0
          // and 1 (the first chunks dealt at 1 and 2 threads) prefetch, later ones do not (the
          // extra loop level cost the small early layers ~8% for lines already in L2).
          const bool pf = pp == 0 && weight_pf(ct);
          const float* nw = pf ? j.w + (static_cast<size_t>(ct + 1) * j.kdim + kk0) * kConvRowTile : nullptr;
          for (int sub = 0, si = 0; sub < kConvRowTile; sub += t.mr_max, ++si) {
            const int co0 = ct * kConvRowTile + sub;
            if (co0 >= j.s.cout) break;
            const int mr = std::min(t.mr_max, j.s.cout - co0);
            const int first = std::min(pf_lines, si * pf_share);
            g.pf = pf ? nw + first * 16 : nullptr;
            g.pf_lines = pf ? std::min(pf_lines, first + pf_share) - first : 0;
            g.pf_run_lines = 0;
            if (!pf) {
              RunDealer& d = (call++ & 1) && out.left() ? out : in.left() ? in : out;
              if (d.left()) d.give(g);
            }
            g.a = j.w + (static_cast<size_t>(ct) * j.kdim + kk0) * kConvRowTile + sub;
            g.bias = j.bias ? j.bias + co0 : nullptr;
            g.c = j.y + co0 * npix + p;
            g.res = j.res ? j.res + co0 * npix + p : nullptr;
            fns[mr](g);
          }
        }
      }
    }
    in.rest();
    out.rest();
    if (last_kb) break;
  }
}

}  // namespace

size_t conv_weight_floats(const Conv2dShape& s) {
  return static_cast<size_t>(round_up(s.cout, kConvRowTile)) * s.cin * s.k * s.k;
}

void pack_conv_weight(const Conv2dShape& s, const float* w, float* packed) {
  const size_t kdim = static_cast<size_t>(s.cin) * s.k * s.k;
  const int tiles = (s.cout + kConvRowTile - 1) / kConvRowTile;
  for (int t = 0; t < tiles; ++t)
    for (size_t kk = 0; kk < kdim; ++kk)
      for (int i = 0; i < kConvRowTile; ++i) {
        const int co = t * kConvRowTile + i;
        packed[(t * kdim + kk) * kConvRowTile + i] = co < s.cout ? w[co * kdim + kk] : 0.0f;
      }
}

size_t conv2d_scratch_floats(const Conv2dShape& s, int threads) {
  const int kdim = s.cin * s.k * s.k;
  const PixelBlocking pb = pixel_blocking(s.out_h() * s.out_w(), threads);
  return static_cast<size_t>(std::max(threads, 1)) * pb.nb * std::min(kConvKc, std::max(kdim, 1));
}

void conv2d_packed(const Conv2dShape& s, const float* x, const float* packed_w, const float* bias,
                   const float* residual, Act act, float slope, float* y, float* scratch,
                   ThreadPool* pool) {
  const int oh = s.out_h(), ow = s.out_w(), npix = oh * ow;
  if (npix <= 0 || s.cout <= 0) return;
  const UkTable& t = detail::ukernels_for(active_isa());
  const int kdim = s.cin * s.k * s.k;
  const int threads = pool ? pool->threads() : 1;
  ConvJob j{&t, s, oh, ow, npix, kdim, x, packed_w, bias, residual, act, slope, y, scratch, 0,
            std::min(kConvKc, std::max(kdim, 1)), pixel_blocking(npix, threads),
            (s.cout + kConvRowTile - 1) / kConvRowTile, 1, {}, detail::im2col_panels_for(t.isa), false,
            std::max(threads, 1)};
  j.src = {x, s.cin, s.h, s.w, s.k, s.stride, ow, npix};
  j.per_thread = static_cast<size_t>(j.pb.nb) * j.kc;
  if (threads > 1 && int64_t(npix) * s.cout * kdim >= (int64_t(1) << 15)) {
    const int want = 2 * threads;  // two chunks per thread absorb a slow or preempted core
    if (j.pb.blocks < want) j.co_blocks = std::min(j.co_tiles, (want + j.pb.blocks - 1) / j.pb.blocks);
  }
  constexpr size_t kL2WeightBytes = size_t(1) << 20;  // of a 2 MiB L2, next to col and C blocks
  j.prefetch_every_block = conv_weight_floats(s) * sizeof(float) / j.co_blocks > kL2WeightBytes;
  const int chunks = j.pb.blocks * j.co_blocks;
  auto body = [](void* c, int chunk, int thread) { conv_chunk(*static_cast<const ConvJob*>(c), chunk, thread); };
  if (!pool || chunks == 1) {
    for (int c = 0; c < chunks; ++c) body(&j, c, 0);
    return;
  }
  pool->run_indexed(chunks, body, &j);
}

}  // namespace osmi::kernels
