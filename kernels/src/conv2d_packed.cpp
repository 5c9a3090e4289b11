// Implicit-GEMM convolution on the GEMM micro-kernels (see conv.h for the layout).
//
// Per chunk (a block of <= 128 output pixels, or of a small image one block per thread, x a
// range of 12-channel tiles, one pool task):
//   for each K block of 256 rows of the im2col matrix:
//     build col[K block][pixel block] as 16-pixel panels in the thread's scratch (<= 384 KiB, L2)
//     for each 32-pixel (AVX-512) / 16-pixel column tile:  // col slice 256 x 32 = 32 KiB: L1
//       for each channel tile (mr rows):     // weight K block (cout x 256, <= 1.8 MiB) from L2
//         micro-kernel, C = y[co][p] with ldc = oh*ow: NCHW rows, bias per row
// This is the GEMM driver's order (the vector operand's slice in L1, the broadcast operand
// streaming from L2, 48 B per k step); 128 pixels keep the C block (cout x 128) in L2 too.
// The im2col copy costs one load+store per element and is shared by every output channel
// (>= 32 of them in DarkNet), against cout/32 FMA cycles per element for the kernel.
// Every output element is one in-order FMA chain over kk, whatever the chunking: the result is
// independent of the thread count.
#include <algorithm>
#include <cstring>

#if defined(__SSE2__)
#include <immintrin.h>
#elif defined(__ARM_NEON)
#include <arm_neon.h>
#endif

#include "gemm_ukernel.h"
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
};

// 16 floats, a compile-time size the compiler turns into a few vector moves (a variable-size
// memcpy is a library call that costs about as much as the copy itself at this size).
inline void copy_panel_row(float* dst, const float* src) { std::memcpy(dst, src, sizeof(float) * kPanel); }

// dst[l] = src[2 l] for the first lanes, 4 at a time, while the 8 floats each group reads lie
// in the row (`avail` floats from src); returns how many lanes it wrote. GCC leaves the plain
// strided loop scalar (one load and one store per float), which made the im2col of the first
// stride-2 conv (32 channels, 480x640) 40% of that layer's time.
inline int gather_even(const float* src, int len, int avail, float* dst) {
  int l = 0;
#if defined(__SSE2__)
  for (; l + 4 <= len && 2 * l + 8 <= avail; l += 4) {
    const __m128 a = _mm_loadu_ps(src + 2 * l), b = _mm_loadu_ps(src + 2 * l + 4);
    _mm_storeu_ps(dst + l, _mm_shuffle_ps(a, b, _MM_SHUFFLE(2, 0, 2, 0)));
  }
#elif defined(__ARM_NEON)
  for (; l + 4 <= len && 2 * l + 8 <= avail; l += 4) vst1q_f32(dst + l, vld2q_f32(src + 2 * l).val[0]);
#else
  (void)src, (void)len, (void)avail, (void)dst;
#endif
  return l;
}

// A run of panel lanes that lies in one output row.
struct Segment {
  int lane0, len, oy, ox0;
};
constexpr int kMaxPanels = std::max(kPixBlock, kMaxSingleBlock) / kPanel + 2;

// col[kk0 + r][p0 + 16q + l] -> dst[(q * kc + r) * 16 + l], zero-padded (borders and lanes past
// `count`). Rows of the same (ci, ky, kx) are done for all panels of the block at once, so the
// index decomposition is paid once per row, and each output-row run is one memcpy (stride 1).
void im2col_panels(const ConvJob& j, int p0, int count, int kk0, int kc, float* dst) {
  const Conv2dShape& s = j.s;
  const int pad = s.k / 2, taps = s.k * s.k, panels = (count + kPanel - 1) / kPanel;
  const size_t plane = static_cast<size_t>(s.h) * s.w;
  const size_t panel_stride = static_cast<size_t>(kc) * kPanel;

  if (s.k == 1 && s.stride == 1) {  // col is x itself: [cin][npix]
    for (int r = 0; r < kc; ++r) {
      const float* src = j.x + static_cast<size_t>(kk0 + r) * plane + p0;
      for (int q = 0; q < panels; ++q) {
        float* d = dst + q * panel_stride + r * kPanel;
        const int lanes = std::min(kPanel, count - q * kPanel);
        // Each channel row of the block is a separate short stream (cin of them), too many for
        // the hardware prefetchers: fetch the next block's line into L2 while copying this one.
        // (A prefetch never faults, so running past the end of x on the last block is fine.)
        __builtin_prefetch(src + q * kPanel + j.pb.nb, 0, 2);
        if (lanes == kPanel) {
          copy_panel_row(d, src + q * kPanel);
          continue;
        }
        std::memcpy(d, src + q * kPanel, sizeof(float) * lanes);
        std::fill(d + lanes, d + kPanel, 0.0f);
      }
    }
    return;
  }

  Segment seg[kMaxPanels][kPanel];
  int nseg[kMaxPanels];
  for (int q = 0; q < panels; ++q) {
    const int lanes = std::min(kPanel, count - q * kPanel);
    nseg[q] = 0;
    for (int l = 0; l < lanes;) {
      const int p = p0 + q * kPanel + l, oy = p / j.ow, ox = p % j.ow;
      const int len = std::min(lanes - l, j.ow - ox);
      seg[q][nseg[q]++] = {l, len, oy, ox};
      l += len;
    }
  }
  // Input span the next pixel block reads from each channel, prefetched into L2 on the
  // channel's first tap (same reason as the 1x1 case; capped so a tall block cannot flood L2).
  size_t pf_begin = 0, pf_lines = 0;
  if (p0 + j.pb.nb < j.npix) {
    const int q0 = p0 + j.pb.nb, q1 = std::min(j.npix, q0 + j.pb.nb) - 1;
    const int iy0 = std::max(0, (q0 / j.ow) * s.stride - pad);
    const int iy1 = std::min(s.h - 1, (q1 / j.ow) * s.stride - pad + s.k - 1);
    pf_begin = static_cast<size_t>(iy0) * s.w;
    const size_t pf_end = static_cast<size_t>(iy1 + 1) * s.w;
    pf_lines = std::min<size_t>(128, (pf_end - pf_begin + 15) / 16);
  }
  for (int r = 0; r < kc; ++r) {
    const int kk = kk0 + r, ci = kk / taps, ky = (kk % taps) / s.k, kx = kk % s.k;
    const float* xc = j.x + static_cast<size_t>(ci) * plane;
    if (kk % taps == 0)
      for (size_t l = 0; l < pf_lines; ++l) __builtin_prefetch(xc + pf_begin + l * 16, 0, 2);
    for (int q = 0; q < panels; ++q) {
      float* d = dst + q * panel_stride + r * kPanel;
      const int lanes = std::min(kPanel, count - q * kPanel);
      for (int si = 0; si < nseg[q]; ++si) {
        const Segment& sg = seg[q][si];
        float* o = d + sg.lane0;
        const int iy = sg.oy * s.stride + ky - pad;
        if (iy < 0 || iy >= s.h) {
          std::fill(o, o + sg.len, 0.0f);
          continue;
        }
        const float* row = xc + static_cast<size_t>(iy) * s.w;
        const int ix0 = sg.ox0 * s.stride + kx - pad;
        if (s.stride == 1 && sg.len == kPanel && ix0 >= 0 && ix0 + kPanel <= s.w) {
          copy_panel_row(o, row + ix0);  // the common interior case, fixed size: no call
        } else if (s.stride == 1) {
          const int lo = std::min(sg.len, std::max(0, -ix0));
          const int hi = std::max(lo, std::min(sg.len, s.w - ix0));
          std::fill(o, o + lo, 0.0f);
          std::memcpy(o + lo, row + ix0 + lo, sizeof(float) * (hi - lo));
          std::fill(o + hi, o + sg.len, 0.0f);
        } else if (ix0 >= 0 && ix0 + (sg.len - 1) * s.stride < s.w) {
          // Interior run of a strided conv: no bounds test.
          const float* rs = row + ix0;
          const int st = s.stride;
          int l = st == 2 ? gather_even(rs, sg.len, s.w - ix0, o) : 0;
          for (; l < sg.len; ++l) o[l] = rs[l * st];
        } else {
          for (int l = 0; l < sg.len; ++l) {
            const int ix = ix0 + l * s.stride;
            o[l] = ix >= 0 && ix < s.w ? row[ix] : 0.0f;
          }
        }
      }
      std::fill(d + lanes, d + kPanel, 0.0f);
    }
  }
}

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
  for (int kk0 = 0;; kk0 += j.kc) {
    const int kc = std::min(j.kc, j.kdim - kk0);
    im2col_panels(j, p_begin, count, kk0, kc, col);
    g.kc = kc;
    g.b_panel = static_cast<size_t>(kc) * kPanel;
    g.load_c = kk0 != 0;
    g.epilogue = kk0 + j.kc >= j.kdim;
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
          // while this one computes, so that pass does not wait on memory once per tile.
          if (pp == 0 && ct + 1 < cb1) {
            const char* nw = reinterpret_cast<const char*>(
                j.w + (static_cast<size_t>(ct + 1) * j.kdim + kk0) * kConvRowTile);
            const size_t bytes = static_cast<size_t>(kc) * kConvRowTile * sizeof(float);
            for (size_t off = 0; off < bytes; off += 64) __builtin_prefetch(nw + off, 0, 2);
          }
          for (int sub = 0; sub < kConvRowTile; sub += t.mr_max) {
            const int co0 = ct * kConvRowTile + sub;
            if (co0 >= j.s.cout) break;
            const int mr = std::min(t.mr_max, j.s.cout - co0);
            g.a = j.w + (static_cast<size_t>(ct) * j.kdim + kk0) * kConvRowTile + sub;
            g.bias = j.bias ? j.bias + co0 : nullptr;
            g.c = j.y + co0 * npix + p;
            g.res = j.res ? j.res + co0 * npix + p : nullptr;
            fns[mr](g);
          }
        }
      }
    }
    if (kk0 + j.kc >= j.kdim) break;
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
            (s.cout + kConvRowTile - 1) / kConvRowTile, 1};
  j.per_thread = static_cast<size_t>(j.pb.nb) * j.kc;
  if (threads > 1 && int64_t(npix) * s.cout * kdim >= (int64_t(1) << 15)) {
    const int want = 2 * threads;  // two chunks per thread absorb a slow or preempted core
    if (j.pb.blocks < want) j.co_blocks = std::min(j.co_tiles, (want + j.pb.blocks - 1) / j.pb.blocks);
  }
  const int chunks = j.pb.blocks * j.co_blocks;
  auto body = [](void* c, int chunk, int thread) { conv_chunk(*static_cast<const ConvJob*>(c), chunk, thread); };
  if (!pool || chunks == 1) {
    for (int c = 0; c < chunks; ++c) body(&j, c, 0);
    return;
  }
  pool->run_indexed(chunks, body, &j);
}

}  // namespace osmi::kernels
