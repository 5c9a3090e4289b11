// attention_heads: K transposed per head into 64-key panels [lk_pad/64][dh][64] (the score
// micro-tile reads keys as vectors, and one key block is one contiguous 64*dh stream) and V copied per head into contiguous [lk][dh] (the projections leave V rows 3e
// floats apart: a multiple of 4 KiB, so a block of V rows would fall into one L1 set and one
// TLB entry each), then the flash core of the active ISA over (head, 48-row block) chunks.
#include <algorithm>
#include <cmath>

#include "attention_isa.h"
#include "osmi/kernels/attention.h"
#include "osmi/kernels/dispatch.h"
#include "osmi/kernels/thread_pool.h"

namespace osmi::kernels {
namespace {

constexpr int kRowsPerChunk = 48;  // = kFlashMaxRows in flash_impl.h

int lk_padded(int lk) { return (lk + 63) / 64 * 64; }

// The vector cores need dh to be a whole number of vectors; otherwise the scalar core runs.
FlashFn flash_for([[maybe_unused]] int dh) {  // unused where no vector core exists (armv7)
  switch (active_isa()) {
#if defined(OSMI_KERNELS_X86)
    case Isa::Avx512:
      if (dh % 16 == 0) return flash_attention__avx512;
      [[fallthrough]];
    case Isa::Avx2:
      if (dh % 8 == 0) return flash_attention__avx2;
      break;
#elif defined(OSMI_KERNELS_ARM) && defined(__aarch64__)
    case Isa::Neon:
      if (dh % 4 == 0) return flash_attention__neon;
      break;
#endif
    default: break;
  }
  return flash_attention__scalar;
}

template <typename F>
void run_chunks(ThreadPool* pool, int n, F&& f) {
  if (!pool || pool->threads() == 1 || n == 1) {
    for (int i = 0; i < n; ++i) f(i);
  } else {
    pool->parallel_for(n, [&f](int i) { f(i); });  // an rvalue: parallel_for takes F&&
  }
}

}  // namespace

// K^T [heads][lk_pad/64][dh][64] | V [heads][lk][dh]
size_t attention_heads_scratch_floats(int lk, int e) {
  return static_cast<size_t>(e) * lk_padded(lk) + static_cast<size_t>(e) * lk;
}

void attention_heads(int lq, int lk, int e, int heads, const float* q, int ldq, const float* k,
                     int ldk, const float* v, int ldv, float* o, int ldo, float* scratch,
                     ThreadPool* pool) {
  if (lq <= 0 || lk <= 0) return;
  const int dh = e / heads, lk_pad = lk_padded(lk);
  float* kt = scratch;
  float* vh = kt + static_cast<size_t>(e) * lk_pad;
  run_chunks(pool, heads, [&](int h) {
    float* kth = kt + static_cast<size_t>(h) * dh * lk_pad;
    // Rows of K read in order, K^T written in 16-key strips: both sides stay in cache.
    for (int j0 = 0; j0 < lk_pad; j0 += 16) {
      float* panel = kth + static_cast<size_t>(j0 / 64) * dh * 64 + j0 % 64;
      for (int d = 0; d < dh; ++d)
        for (int j = j0; j < j0 + 16; ++j)
          panel[static_cast<size_t>(d) * 64 + (j - j0)] =
              j < lk ? k[static_cast<size_t>(j) * ldk + h * dh + d] : 0.0f;
    }
    float* vhh = vh + static_cast<size_t>(h) * lk * dh;
    for (int j = 0; j < lk; ++j)
      std::copy(v + static_cast<size_t>(j) * ldv + h * dh, v + static_cast<size_t>(j) * ldv + (h + 1) * dh,
                vhh + static_cast<size_t>(j) * dh);
  });
  const FlashArgs a{lq, lk, dh, lk_pad, q, ldq, kt, vh, dh, static_cast<size_t>(lk) * dh, o, ldo,
                    static_cast<float>(1.0 / std::sqrt(static_cast<double>(dh)))};
  const FlashFn fn = flash_for(dh);
  const int blocks = (lq + kRowsPerChunk - 1) / kRowsPerChunk;
  run_chunks(pool, heads * blocks, [&](int c) {
    const int h = c % heads, b = c / heads;
    fn(a, h, b * kRowsPerChunk, std::min(lq, (b + 1) * kRowsPerChunk));
  });
}

}  // namespace osmi::kernels
