// Winograd F(2x2, 3x3) convolution (conv_winograd.h) on the packed-GEMM micro-kernels; stride 2
// runs the same driver with the 25-plane transform (winograd_f2x3s2_transforms_impl.h) in place of
// the 16 planes below, and F(4x4, 3x3) with 36 planes (winograd_f4x3_transforms_impl.h) over
// 4x4-pixel tiles.
//
// Per chunk (a block of <= 64 output tiles = 256 pixels, or a whole image of <= 96 tiles, x a
// range of 12-channel tiles, one pool task):
//   input transform of every 256-channel K block: V[ξ][ci][tile] for the block's tiles, as
//     16-tile panels (scratch; kept for the chunk when <= 10 MiB, else redone per sub-block;
//     with several threads and fewer tile blocks than chunks, done once by all threads into shared scratch)
//   for each sub-block of <= 192 output channels:
//     for each K block, ξ, 32-tile (AVX-512) / 16-tile column tile, channel tile:
//       micro-kernel, C = M[ξ][co][tile] (scratch, ldc = tiles per block), A = U_ξ, B = V_ξ
//     output transform: y = Aᵀ M A per tile, then bias, activation, residual, into NCHW y.
// M is a sum over ci of one in-order FMA chain per element (fixed K blocks), and the transforms
// are fixed expressions, so the result does not depend on how chunks fall on threads.
// The weights (16/9 of the direct convolution's) are read once per tile block, 256 pixels, so
// per pixel the weight stream is 0.89x that of conv2d_packed's 128-pixel blocks.
#include <algorithm>
#include <cstring>

#include "activation.h"
#include "gemm_ukernel.h"
#include "osmi/kernels/conv.h"
#include "osmi/kernels/conv_winograd.h"
#include "osmi/kernels/thread_pool.h"
#include "winograd_f2x3_transforms.h"

namespace osmi::kernels {
namespace {

using detail::UkArgs;
using detail::UkTable;

constexpr int kTile = kConvRowTile;  // 12 output channels per weight tile
constexpr int kKc = 256;             // input channels per K block (a V slice of 256 x 32 = 32 KiB: L1)
constexpr int kMaxTb = 64;           // tiles per block
// A small image (the 15x20 stages: 80 tiles, with the largest weights, up to 205 MB of U) is one
// block, so its weights stream from memory once, not twice.
constexpr int kMaxSingleTb = detail::kWinoMaxTb;
constexpr int kCoSubTiles = 16;      // channel tiles per M pass (192 channels)
constexpr int kPanel = 16;
// With several threads, at least this many chunks per thread (a slow or preempted core costs a
// chunk, not a share): where the tile blocks are fewer, the output channels are split too.
constexpr int kChunksPerThread = 4;
// V of every input channel is kept for the whole tile block (transformed once, reused by every
// channel sub-block) when it fits in this much (L3: the micro-kernels then read each V slice
// from memory once per sub-block and reuse it from L1 over the sub-block's channel tiles; the
// fusion's 1792 channels x 80 tiles need 9.2 MiB); otherwise each sub-block transforms its K
// blocks again.
constexpr size_t kVKeepBytes = size_t(10) << 20;  // 10 MiB

int round_up(int v, int m) { return (v + m - 1) / m * m; }
int ceil_div(int a, int b) { return (a + b - 1) / b; }

// Floats from one plane of M to the next, for cs channels of tb tiles: one cache line more than
// the plane, so the planes do not all start at the same offset modulo 4 KiB (cs·tb·4 bytes is a
// multiple of 4 KiB at tb = 64): the output transform reads a tile's 16, 25 or 36 planes at once,
// and with aligned planes those streams fall into the same cache sets of L1 and L2.
size_t m_plane_floats(int cs, int tb) { return static_cast<size_t>(cs) * tb + 16; }

// The transform a shape and tile select, decided here once: stride 2 has only its polyphase
// F(2x2, 3x3), so the tile matters at stride 1 alone.
enum class Transform { kF2x3, kF2x3S2, kF4x3 };
Transform transform_of(const Conv2dShape& s, WinoTile tile) {
  return s.stride == 2 ? Transform::kF2x3S2 : tile == WinoTile::k4x4 ? Transform::kF4x3 : Transform::kF2x3;
}

// Transform positions ξ (GEMMs per K block): one per element of the patch.
int wino_planes(const Conv2dShape& s, WinoTile tile) {
  const int p = conv_winograd_patch(s.stride, tile);
  return p * p;
}
// The 2x2 (4x4) output tiles cover the output (the input's size at stride 1).
int tile_side(const Conv2dShape& s, WinoTile tile) { return transform_of(s, tile) == Transform::kF4x3 ? 4 : 2; }
int tiles_h(const Conv2dShape& s, WinoTile tile) { return ceil_div(s.out_h(), tile_side(s, tile)); }
int tiles_w(const Conv2dShape& s, WinoTile tile) { return ceil_div(s.out_w(), tile_side(s, tile)); }

struct TileBlocking {
  int tb;      // tiles per block (multiple of 16)
  int blocks;
};
TileBlocking tile_blocking(int ntiles) {
  if (ntiles <= kMaxSingleTb) return {round_up(std::max(ntiles, 1), kPanel), 1};
  const int blocks = std::max(1, ceil_div(ntiles, kMaxTb));
  const int tb = round_up(ceil_div(ntiles, blocks), kPanel);
  return {tb, ceil_div(ntiles, tb)};
}

// Output-channel chunks per tile block: with several threads at least kChunksPerThread chunks per
// thread, splitting the channels where the tile blocks are fewer (dn6's 300 F(4x4) tiles are 5
// blocks, 3 + 2 on 2 threads without the split). One place for the choice: scratch_layout shares
// V exactly where it splits.
int channel_blocks(const TileBlocking& tbk, int co_tiles, int threads) {
  const int want = kChunksPerThread * threads;
  return threads > 1 && tbk.blocks < want ? std::min(co_tiles, ceil_div(want, tbk.blocks)) : 1;
}

// Scratch, in floats, each part a multiple of 16 floats (64-byte aligned offsets): a shared V
// (shared_v) at the start, then one slice of `total` floats per thread.
struct ScratchLayout {
  bool keep_v;     // V of all K blocks kept (see kVKeepBytes)
  // Tile blocks split over channel chunks (channel_blocks > 1): the threads first transform V
  // once into the shared region (each a share of one block's input channels), then every chunk
  // reads its block's, instead of each channel chunk transforming its block again (the fusion's
  // 15x20 convs, and dn6's five F(4x4) blocks, at 2 threads).
  bool shared_v;
  size_t shared;   // floats of the shared region (0 unless shared_v): V of every block
  size_t v_block;  // floats of one K block's V: planes · wino_v_plane_floats(tb, kc)
  size_t v, m, work, total;  // per-thread offsets and slice size
};
ScratchLayout scratch_layout(const Conv2dShape& s, WinoTile tile, const TileBlocking& tbk, int threads) {
  const int cs = std::min(round_up(s.cout, kTile), kCoSubTiles * kTile);
  const int kc = std::min(kKc, std::max(s.cin, 1));
  const int kblocks = ceil_div(std::max(s.cin, 1), kc);
  const size_t planes = static_cast<size_t>(wino_planes(s, tile));
  ScratchLayout l;
  l.v_block = planes * detail::wino_v_plane_floats(tbk.tb, kc);
  const bool fits = l.v_block * kblocks * sizeof(float) <= kVKeepBytes;
  l.keep_v = kblocks > 1 || ceil_div(s.cout, kTile) > kCoSubTiles ? fits : true;
  const size_t all_blocks = l.v_block * kblocks * tbk.blocks;
  l.shared_v = channel_blocks(tbk, ceil_div(s.cout, kTile), threads) > 1 &&
               all_blocks * sizeof(float) <= kVKeepBytes;
  l.shared = l.shared_v ? all_blocks : 0;
  l.v = 0;
  l.m = l.v + (l.shared_v ? 0 : l.v_block * (l.keep_v ? kblocks : 1));
  l.work = l.m + planes * m_plane_floats(cs, tbk.tb);
  const Transform tf = transform_of(s, tile);
  const int work_rows = tf == Transform::kF2x3S2 ? detail::kWinoS2WorkRows
                        : tf == Transform::kF4x3 ? detail::kWinoF4WorkRows
                                                 : detail::kWinoWorkRows;
  l.total = l.work + static_cast<size_t>(round_up(work_rows * (kMaxSingleTb + 2), 16));
  return l;
}

struct WinoJob {
  const UkTable* t;
  detail::WinoInputFn input;    // the active ISA's transforms for this stride
  detail::WinoOutputFn output;
  Conv2dShape s;
  int planes, oh, ow, th, tw, ntiles, kc;
  const float* x;
  const float* u;
  const float* bias;
  const float* res;
  Act act;
  float slope;
  float* y;
  float* scratch;
  ScratchLayout sl;
  TileBlocking tbk;
  int co_tiles, co_blocks;
  int kblocks;   // K blocks of kc input channels
  int v_shares;  // shared_v: input-channel shares per tile block in the transform phase
};

void wino_chunk(const WinoJob& j, int chunk, int thread) {
  const UkTable& t = *j.t;
  const int tbi = chunk % j.tbk.blocks, cbi = chunk / j.tbk.blocks;
  const int t0 = tbi * j.tbk.tb, nt = std::min(j.tbk.tb, j.ntiles - t0);
  const int ct_begin = static_cast<int>(int64_t(j.co_tiles) * cbi / j.co_blocks);
  const int ct_end = static_cast<int>(int64_t(j.co_tiles) * (cbi + 1) / j.co_blocks);
  if (nt <= 0 || ct_begin >= ct_end) return;
  float* base = j.scratch + j.sl.shared + j.sl.total * thread;
  float* m = base + j.sl.m;
  const int tb = j.tbk.tb;
  const int panels = ceil_div(nt, kPanel);
  const int tile_cols = t.np_max * kPanel;
  const int cin = j.s.cin, cout = j.s.cout;
  const size_t ms = m_plane_floats(std::min(round_up(cout, kTile), kCoSubTiles * kTile), tb);

  detail::WinoInput in{j.x, j.s.h, j.s.w, j.tw, t0, nt, 0, 0, 0, 0, nullptr, base + j.sl.work};
  auto v_of = [&](int kb) {
    if (j.sl.shared_v) return j.scratch + (static_cast<size_t>(tbi) * j.kblocks + kb) * j.sl.v_block;
    return base + j.sl.v + (j.sl.keep_v ? kb : 0) * j.sl.v_block;
  };
  auto transform = [&](int ci0) {
    in.ci0 = ci0;
    in.kc = std::min(j.kc, cin - ci0);
    in.cl0 = 0;
    in.cl1 = in.kc;
    in.v = v_of(ci0 / j.kc);
    j.input(in);
  };
  if (j.sl.keep_v && !j.sl.shared_v)
    for (int ci0 = 0; ci0 < cin; ci0 += j.kc) transform(ci0);

  const int subs = (kTile + t.mr_max - 1) / t.mr_max;  // kernel calls per channel tile
  UkArgs g{};
  g.a_stride = kTile;
  g.ldc = static_cast<size_t>(tb);
  g.epilogue = false;
  g.act = Act::None;
  for (int cs = ct_begin; cs < ct_end; cs += kCoSubTiles) {
    const int ce = std::min(ct_end, cs + kCoSubTiles);
    const int cs0 = cs * kTile;
    for (int ci0 = 0; ci0 < cin; ci0 += j.kc) {
      const int kc = std::min(j.kc, cin - ci0);
      if (!j.sl.keep_v && !j.sl.shared_v) transform(ci0);
      const float* v = v_of(ci0 / j.kc);
      g.kc = kc;
      g.b_panel = static_cast<size_t>(kc) * kPanel;
      g.load_c = ci0 != 0;
      const size_t xi_stride = detail::wino_v_plane_floats(nt, kc);
      const int pf_lines = (kc * kTile + 15) / 16;
      const int pf_share = (pf_lines + subs - 1) / subs;
      for (int xi = 0; xi < j.planes; ++xi) {
        for (int pp = 0; pp * tile_cols < nt; ++pp) {
          const int np = std::min(t.np_max, panels - pp * t.np_max);
          const detail::UkFn* fns = t.fn[np - 1];
          g.ncols = std::min(np * kPanel, nt - pp * tile_cols);
          g.b = v + xi * xi_stride + static_cast<size_t>(pp) * t.np_max * g.b_panel;
          for (int ct = cs; ct < ce; ++ct) {
            // The first column tile meets each weight tile's K block (12 x kc floats,
            // contiguous) cold: it prefetches the next tile's block into L2, spread through the
            // k loops of this tile's kernel calls (as conv2d_packed does).
            const bool pf = pp == 0 && ct + 1 < ce;
            const float* nw = pf ? j.u + ((static_cast<size_t>(xi) * j.co_tiles + ct + 1) * cin + ci0) * kTile : nullptr;
            for (int sub = 0, si = 0; sub < kTile; sub += t.mr_max, ++si) {
              const int co = ct * kTile + sub;
              if (co >= cout) break;
              const int mr = std::min(t.mr_max, cout - co);
              const int first = std::min(pf_lines, si * pf_share);
              g.pf = pf ? nw + first * 16 : nullptr;
              g.pf_lines = pf ? std::min(pf_lines, first + pf_share) - first : 0;
              g.a = j.u + ((static_cast<size_t>(xi) * j.co_tiles + ct) * cin + ci0) * kTile + sub;
              g.c = m + xi * ms + static_cast<size_t>(co - cs0) * tb + pp * tile_cols;
              fns[mr](g);
            }
          }
        }
      }
    }
    const detail::WinoOutput out{m, ms, tb, cs0, j.oh, j.ow, j.tw, t0, nt, cs0,
                                 std::min(cout, ce * kTile), j.bias, j.res, j.act, j.slope, j.y};
    j.output(out);
  }
}

}  // namespace

size_t conv_winograd_weight_floats(const Conv2dShape& s, WinoTile tile) {
  return static_cast<size_t>(wino_planes(s, tile)) * round_up(s.cout, kTile) * s.cin;
}

namespace {

constexpr int kMaxPlanes = 36;

// U = G g Gᵀ for one 3x3 kernel g (taps g(ky, kx) = g[ky·ts + kx·tx]), in double, rounded once;
// stride 1: G = [1 0 0; ½ ½ ½; ½ −½ ½; 0 0 1], u[4r + c].
// Stride 2: G = [1 0 0; 1 0 1; 0 0 1; 0 1 0; 0 1 0] (winograd_f2x3s2_transforms_impl.h), u[5r + c].
// F(4x4, 3x3): G of winograd_f4x3_transforms_impl.h, u[6r + c].
void winograd_u_f4(const float* g, size_t ts, size_t tx, float u[36]) {
  constexpr double kG[6][3] = {{0.25, 0, 0},
                               {-1.0 / 6, -1.0 / 6, -1.0 / 6},
                               {-1.0 / 6, 1.0 / 6, -1.0 / 6},
                               {1.0 / 24, 1.0 / 12, 1.0 / 6},
                               {1.0 / 24, -1.0 / 12, 1.0 / 6},
                               {0, 0, 1}};
  double gg[6][3];  // G g
  for (int r = 0; r < 6; ++r)
    for (int c = 0; c < 3; ++c)
      gg[r][c] = kG[r][0] * g[c * tx] + kG[r][1] * g[ts + c * tx] + kG[r][2] * g[2 * ts + c * tx];
  for (int r = 0; r < 6; ++r)
    for (int c = 0; c < 6; ++c)
      u[6 * r + c] = static_cast<float>(gg[r][0] * kG[c][0] + gg[r][1] * kG[c][1] + gg[r][2] * kG[c][2]);
}
void winograd_u_s2(const float* g, size_t ts, size_t tx, float u[25]) {
  double gg[5][3];
  for (int c = 0; c < 3; ++c) {
    const double g0 = g[c * tx], g1 = g[ts + c * tx], g2 = g[2 * ts + c * tx];
    gg[0][c] = g0;
    gg[1][c] = g0 + g2;
    gg[2][c] = g2;
    gg[3][c] = g1;
    gg[4][c] = g1;
  }
  for (int r = 0; r < 5; ++r) {
    u[5 * r + 0] = static_cast<float>(gg[r][0]);
    u[5 * r + 1] = static_cast<float>(gg[r][0] + gg[r][2]);
    u[5 * r + 2] = static_cast<float>(gg[r][2]);
    u[5 * r + 3] = static_cast<float>(gg[r][1]);
    u[5 * r + 4] = static_cast<float>(gg[r][1]);
  }
}
void winograd_u(const float* g, size_t ts, size_t tx, float u[16]) {
  double gg[4][3];
  for (int c = 0; c < 3; ++c) {
    const double g0 = g[c * tx], g1 = g[ts + c * tx], g2 = g[2 * ts + c * tx];
    gg[0][c] = g0;
    gg[1][c] = 0.5 * (g0 + g1 + g2);
    gg[2][c] = 0.5 * (g0 - g1 + g2);
    gg[3][c] = g2;
  }
  for (int r = 0; r < 4; ++r) {
    u[4 * r + 0] = static_cast<float>(gg[r][0]);
    u[4 * r + 1] = static_cast<float>(0.5 * (gg[r][0] + gg[r][1] + gg[r][2]));
    u[4 * r + 2] = static_cast<float>(0.5 * (gg[r][0] - gg[r][1] + gg[r][2]));
    u[4 * r + 3] = static_cast<float>(gg[r][2]);
  }
}

// U of output channel co, input channel ci, from either weight layout: the plain [Cout,Cin,3,3]
// tensor or the GEMM packer's 12-row tiles (tiles12[(t·K + ci·9 + 3ky + kx)·12 + i], taps 12
// floats apart). One place for the index math, shared by the packers and the matcher below.
void winograd_u_of(const Conv2dShape& s, WinoTile tile, const float* w, bool tiles12, int co, int ci,
                   float u[kMaxPlanes]) {
  const Transform tf = transform_of(s, tile);
  const auto transform = tf == Transform::kF2x3S2 ? &winograd_u_s2 : tf == Transform::kF4x3 ? &winograd_u_f4 : &winograd_u;
  if (tiles12) {
    const size_t kdim = static_cast<size_t>(s.cin) * 9;
    transform(w + (static_cast<size_t>(co / kTile) * kdim + static_cast<size_t>(ci) * 9) * kTile + co % kTile,
              3 * kTile, kTile, u);
  } else {
    transform(w + (static_cast<size_t>(co) * s.cin + ci) * 9, 3, 1, u);
  }
}

// Packed U: 16 (stride 2: 25, F(4x4, 3x3): 36) planes of round_up(Cout, 12)·Cin floats; in plane ξ, (co, ci) sits at
// (co/12·Cin + ci)·12 + co%12. winograd_plane_floats is the plane stride.
size_t winograd_plane_floats(const Conv2dShape& s) {
  return static_cast<size_t>(ceil_div(s.cout, kTile)) * s.cin * kTile;
}
size_t winograd_packed_offset(const Conv2dShape& s, int co, int ci) {
  return (static_cast<size_t>(co / kTile) * s.cin + ci) * kTile + co % kTile;
}

// Both packers walk tile by tile, channel by channel, so each of the U planes is written
// as one sequential run of 12 floats per (tile, ci): conversion of the paper model's 3x3 convs
// (0.6 GB in) is memory-bound, not scattered. With a pool the 12-channel tiles are shared out
// (each tile's output is its own, so the result does not depend on the thread count): session
// start-up spends most of its time here and in the page faults of the first writes.
void pack_winograd(const Conv2dShape& s, WinoTile tile, const float* w, bool tiles12, float* packed,
                   ThreadPool* pool) {
  const int tiles = ceil_div(s.cout, kTile);
  struct Job {
    const Conv2dShape* s;
    WinoTile tile;
    const float* w;
    bool tiles12;
    float* packed;
    size_t plane;
    int planes, tiles, chunks;
  } job{&s, tile, w, tiles12, packed, winograd_plane_floats(s), wino_planes(s, tile), tiles, 1};
  auto body = [](void* ctx, int chunk, int) {
    const Job& j = *static_cast<const Job*>(ctx);
    const int cin = j.s->cin, cout = j.s->cout;
    const int t0 = static_cast<int>(int64_t(j.tiles) * chunk / j.chunks);
    const int t1 = static_cast<int>(int64_t(j.tiles) * (chunk + 1) / j.chunks);
    for (int t = t0; t < t1; ++t)
      for (int ci = 0; ci < cin; ++ci) {
        float u[kTile][kMaxPlanes];
        for (int i = 0; i < kTile; ++i) {
          const int co = t * kTile + i;
          if (co < cout) winograd_u_of(*j.s, j.tile, j.w, j.tiles12, co, ci, u[i]);
          else std::fill(u[i], u[i] + kMaxPlanes, 0.0f);
        }
        float* dst = j.packed + winograd_packed_offset(*j.s, t * kTile, ci);
        for (int xi = 0; xi < j.planes; ++xi)
          for (int i = 0; i < kTile; ++i) dst[xi * j.plane + i] = u[i][xi];
      }
  };
  if (!pool || pool->threads() < 2 || tiles < 2) {
    body(&job, 0, 0);
    return;
  }
  job.chunks = std::min(tiles, 4 * pool->threads());
  pool->run_indexed(job.chunks, body, &job);
}

}  // namespace

void pack_conv_weight_winograd(const Conv2dShape& s, const float* w, float* packed, ThreadPool* pool,
                               WinoTile tile) {
  pack_winograd(s, tile, w, false, packed, pool);
}

void pack_conv_weight_winograd_from_tiles(const Conv2dShape& s, const float* tiles12, float* packed,
                                          ThreadPool* pool, WinoTile tile) {
  pack_winograd(s, tile, tiles12, true, packed, pool);
}

bool conv_winograd_u_matches(const Conv2dShape& s, const float* w, bool tiles12, const float* packed_u,
                             int co, int ci, WinoTile tile) {
  if (co < 0 || co >= s.cout || ci < 0 || ci >= s.cin) return false;
  float u[kMaxPlanes];
  winograd_u_of(s, tile, w, tiles12, co, ci, u);
  const size_t plane = winograd_plane_floats(s);
  const float* p = packed_u + winograd_packed_offset(s, co, ci);
  for (int xi = 0; xi < wino_planes(s, tile); ++xi)
    if (std::memcmp(&p[xi * plane], &u[xi], sizeof(float)) != 0) return false;
  return true;
}

size_t conv2d_winograd_scratch_floats(const Conv2dShape& s, int threads, WinoTile tile) {
  const int ntiles = tiles_h(s, tile) * tiles_w(s, tile);
  const int th = std::max(threads, 1);
  const ScratchLayout l = scratch_layout(s, tile, tile_blocking(ntiles), th);
  return l.shared + static_cast<size_t>(th) * l.total;
}

void conv2d_winograd(const Conv2dShape& s, const float* x, const float* packed_u, const float* bias,
                     const float* residual, Act act, float slope, float* y, float* scratch,
                     ThreadPool* pool, WinoTile tile) {
  if (s.h <= 0 || s.w <= 0 || s.cout <= 0) return;
  const UkTable& t = detail::ukernels_for(active_isa());
  const int threads = pool ? pool->threads() : 1;
  WinoJob j{};
  j.t = &t;
  const detail::WinoTransforms tr = detail::winograd_f2x3_transforms_for(t.isa);
  const Transform tf = transform_of(s, tile);
  j.input = tf == Transform::kF2x3S2 ? tr.input_s2 : tf == Transform::kF4x3 ? tr.input_f4 : tr.input;
  j.output = tf == Transform::kF2x3S2 ? tr.output_s2 : tf == Transform::kF4x3 ? tr.output_f4 : tr.output;
  j.s = s;
  j.planes = wino_planes(s, tile);
  j.oh = s.out_h();
  j.ow = s.out_w();
  j.th = tiles_h(s, tile);
  j.tw = tiles_w(s, tile);
  j.ntiles = j.th * j.tw;
  j.kc = std::min(kKc, std::max(s.cin, 1));
  j.kblocks = ceil_div(std::max(s.cin, 1), j.kc);
  j.x = x;
  j.u = packed_u;
  j.bias = bias;
  j.res = residual;
  j.act = act;
  j.slope = slope;
  j.y = y;
  j.scratch = scratch;
  j.tbk = tile_blocking(j.ntiles);
  j.sl = scratch_layout(s, tile, j.tbk, threads);
  j.co_tiles = ceil_div(s.cout, kTile);
  j.co_blocks = channel_blocks(j.tbk, j.co_tiles, threads);
  if (s.cin <= 0) {  // no taps: bias and activation only (conv2d_ref's empty sum)
    for (int co = 0; co < s.cout; ++co)
      for (size_t p = 0; p < static_cast<size_t>(j.oh) * j.ow; ++p) {
        const size_t i = static_cast<size_t>(co) * j.oh * j.ow + p;
        y[i] = apply_act(bias ? bias[co] : 0.0f, act, slope) + (residual ? residual[i] : 0.0f);
      }
    return;
  }
  const int chunks = j.tbk.blocks * j.co_blocks;
  auto body = [](void* c, int chunk, int thread) { wino_chunk(*static_cast<const WinoJob*>(c), chunk, thread); };
  if (!pool || chunks == 1) {
    for (int c = 0; c < chunks; ++c) body(&j, c, 0);
    return;
  }
  if (j.sl.shared_v) {
    // Phase 1: each tile block's input channels in shares (2·threads tasks in all, at least),
    // each transformed into the block's part of the shared V.
    j.v_shares = std::min(s.cin, ceil_div(2 * threads, j.tbk.blocks));
    auto transform_share = [](void* c, int task, int thread) {
      const WinoJob& jj = *static_cast<const WinoJob*>(c);
      const int parts = jj.v_shares, tbi = task / parts, share = task % parts;
      const int t0 = tbi * jj.tbk.tb;
      const int c0 = static_cast<int>(int64_t(jj.s.cin) * share / parts);
      const int c1 = static_cast<int>(int64_t(jj.s.cin) * (share + 1) / parts);
      float* work = jj.scratch + jj.sl.shared + jj.sl.total * thread + jj.sl.work;
      detail::WinoInput in{jj.x, jj.s.h, jj.s.w, jj.tw, t0, std::min(jj.tbk.tb, jj.ntiles - t0), 0, 0, 0, 0,
                           nullptr, work};
      for (int ci = c0; ci < c1;) {
        const int kb = ci / jj.kc;
        in.ci0 = kb * jj.kc;
        in.kc = std::min(jj.kc, jj.s.cin - in.ci0);
        in.cl0 = ci - in.ci0;
        in.cl1 = std::min(c1, in.ci0 + in.kc) - in.ci0;
        in.v = jj.scratch + (static_cast<size_t>(tbi) * jj.kblocks + kb) * jj.sl.v_block;
        jj.input(in);
        ci = in.ci0 + in.cl1;
      }
    };
    pool->run_indexed(j.v_shares * j.tbk.blocks, transform_share, &j);
  }
  pool->run_indexed(chunks, body, &j);
}

}  // namespace osmi::kernels
