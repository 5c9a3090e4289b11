// Internal contract between the GEMM/convolution drivers (gemm.cpp, conv2d_packed.cpp) and the
// per-ISA micro-kernels (gemm_ukernel__<isa>.cpp). Not part of the public API.
//
// A micro-kernel computes one register tile C[mr][np*16] over a K block of kc steps:
//   C (+)= A · B,  A[i][kk] = a[kk * a_stride + i]  (broadcast operand, i < mr)
//                  B[kk][16p + j] = b[p * b_panel + kk * 16 + j]  (vector operand, panel-16)
// Every kernel accumulates each output element with one fused multiply-add per kk in increasing
// kk order, starting from 0 (load_c false) or from C (load_c true), so the value of an element
// depends only on the ISA, never on how the drivers tile or thread the problem.
// With `epilogue`, the last K block applies bias (per column or per row), the activation, then
// adds the residual, and only columns < ncols of C are ever read or written.
#pragma once
#include <cstddef>
#include <cstdint>
#include <utility>

#include "activation.h"
#include "osmi/kernels/dispatch.h"
#include "osmi/kernels/reference.h"

namespace osmi::kernels::detail {

inline constexpr int kMaxMr = 12;  // largest MR any ISA uses (AVX-512)

struct UkArgs {
  int kc;
  const float* a;
  size_t a_stride;
  const float* b;
  size_t b_panel;
  float* c;
  size_t ldc;
  int ncols;             // valid columns of the tile, 1..np*16
  bool load_c;           // continue a previous K block
  bool epilogue;         // last K block: bias, activation, residual
  const float* bias;     // nullable; already offset to the tile's first column (or row)
  bool bias_per_row;     // conv: one bias per output channel = per row of C
  const float* res;      // nullable; already offset to the tile's origin
  size_t ldr;
  Act act;
  float slope;
  // Software prefetch into L2 of pf_lines 64-byte lines from pf (nullable): the drivers' next
  // weight slice. The x86 kernels spread the prefetches through the k loop (prefetch_pace):
  // issued back to back (as the drivers did) they filled the line-fill buffers and stalled
  // for ~5% of a GEMM's time (perf). A hint only: results never change.
  const float* pf;
  int pf_lines;
  // The lines come in runs of pf_run_lines contiguous lines, a run pf_run_stride floats after
  // the previous one (0: one run of all pf_lines): the convolution's next pixel block, a short
  // row segment per input (or output) channel, one channel plane apart (prefetch_runs.h).
  int pf_run_lines = 0;
  std::ptrdiff_t pf_run_stride = 0;
};

// How the x86 kernels spread `lines` prefetches over kc steps: `lines` of them every `every`
// steps, every >= 2 so the extra loop level costs at most one branch per two k steps.
struct PrefetchPace {
  int every;
  int lines;
};
inline PrefetchPace prefetch_pace(int kc, int lines) {
  if (lines <= 0 || kc <= 0) return {kc + 1, 0};
  const int every = kc / lines >= 2 ? kc / lines : 2;
  return {every, (lines * every + kc - 1) / kc};
}

inline void prefetch_lines_l2(const float* p, int lines) {
  for (int i = 0; i < lines; ++i) __builtin_prefetch(p + 16 * i, 0, 2);
}

// Walks g's prefetch lines, run by run (see UkArgs::pf_run_lines).
// Addresses as integers: after a block's last run the cursor points past the buffer, which a
// prefetch may (it never faults) but pointer arithmetic may not.
struct PrefetchCursor {
  uintptr_t p;
  int left, run_left, run_lines;
  std::ptrdiff_t jump;  // bytes from a run's last line to the next run's first
  explicit PrefetchCursor(const UkArgs& g)
      : p(reinterpret_cast<uintptr_t>(g.pf)), left(g.pf_lines),
        run_left(g.pf_run_lines > 0 ? g.pf_run_lines : g.pf_lines), run_lines(run_left),
        jump(std::ptrdiff_t(sizeof(float)) * (g.pf_run_stride - 16 * std::ptrdiff_t(run_left - 1))) {}
  void issue() {
    __builtin_prefetch(reinterpret_cast<const void*>(p), 0, 2);
    --left;
    if (--run_left == 0) {
      run_left = run_lines;
      p += jump;
    } else {
      p += 64;
    }
  }
  void rest() {
    while (left > 0) issue();
  }
};

// The x86 kernels' k loop: step() g.kc times, with g's prefetches paced between groups of
// steps. Always inlined, so the kernel's accumulators (captured by reference) stay registers
// (check_hot_loops.py verifies it on the built library).
template <class Step>
[[gnu::always_inline]] inline void k_loop_prefetching(const UkArgs& g, Step&& step) {
  PrefetchCursor pf(g);
  const PrefetchPace pace = prefetch_pace(g.kc, pf.left);
  for (int k0 = 0; k0 < g.kc; k0 += pace.every) {
    for (int q = 0; q < pace.lines && pf.left > 0; ++q) pf.issue();
    for (int kk = k0, k1 = k0 + pace.every < g.kc ? k0 + pace.every : g.kc; kk < k1; ++kk) step();
  }
  pf.rest();
}

using UkFn = void (*)(const UkArgs&);

// One-row (GEMV) kernel, for the m = 1 GEMMs (the SBAE's K/V projections of its one-token
// memory, lang_proj): for `panels` full panels (1..gemv_panels of the table),
//   c[16p + j] = sum over kk < kc of a[kk] * b[p * b_panel + 16 kk + j],
// each element one multiply-add chain in increasing kk from 0, exactly as the micro-kernels
// compute it, so the result equals the one-row micro-kernel's bit for bit. The one-row
// micro-kernel keeps 2 (AVX2) or 4 (NEON) accumulator chains and waits on the FMA latency
// (4 cycles) at every k step; several panels at once keep 2-4x as many chains in flight. No
// epilogue: the driver applies it (gemv_finish).
using GemvFn = void (*)(int kc, const float* a, const float* b, size_t b_panel, int panels, float* c);
inline constexpr int kGemvMaxPanels = 4;

// The kernels of one ISA: fn[np - 1][mr] for mr in 1..mr_max, np in 1..np_max.
struct UkTable {
  Isa isa;
  int mr_max;
  int np_max;
  int kc;  // K block: A tile (kc x mr_max) stays in L1, a weight block (kc x ~1024) in L2
  UkFn fn[2][kMaxMr + 1];
  GemvFn gemv = nullptr;  // nullptr: one-row GEMMs use fn[.][1]
  int gemv_panels = 0;    // <= kGemvMaxPanels
};

// The GEMV epilogue, element by element as the micro-kernels apply theirs (acc + bias, the
// activation, then the residual; apply_act matches their vector forms bit for bit, sigmoid
// included: they finish it with the same scalar function). acc and c may not overlap; res may
// be c.
inline void gemv_finish(const float* acc, int ncols, const float* bias, const float* res, Act act,
                        float slope, float* c) {
  for (int j = 0; j < ncols; ++j) {
    float v = acc[j];
    if (bias) v += bias[j];
    v = apply_act(v, act, slope);
    if (res) v += res[j];
    c[j] = v;
  }
}

const UkTable& ukernels_scalar();
#if OSMI_KERNELS_X86
const UkTable& ukernels_avx2();
const UkTable& ukernels_avx512();
#endif
#if OSMI_KERNELS_ARM
const UkTable& ukernels_neon();
#endif
// The table for `isa` (must be supported by this build; falls back to scalar otherwise).
const UkTable& ukernels_for(Isa isa);

// Sigmoid needs an exp the vector kernels do not carry: they store acc + bias and call this to
// finish the tile in scalar code (sigmoid, then residual), exactly as the reference does.
inline void finish_sigmoid_tile(const UkArgs& g, int mr) {
  for (int i = 0; i < mr; ++i) {
    float* c = g.c + i * g.ldc;
    const float* r = g.res ? g.res + i * g.ldr : nullptr;
    for (int j = 0; j < g.ncols; ++j) {
      float v = sigmoid_scalar(c[j]);
      if (r) v += r[j];
      c[j] = v;
    }
  }
}

// Builds fn[np-1][mr] = K<MR, NP>::run for MR = 1..MaxMr, NP = 1..MaxNp at compile time.
template <template <int, int> class K, int MaxMr, int MaxNp>
constexpr UkTable make_table(Isa isa, int kc) {
  UkTable t{isa, MaxMr, MaxNp, kc, {}, nullptr, 0};
  [&]<int... I>(std::integer_sequence<int, I...>) {
    ((t.fn[0][I + 1] = &K<I + 1, 1>::run), ...);
    if constexpr (MaxNp >= 2) ((t.fn[1][I + 1] = &K<I + 1, 2>::run), ...);
  }(std::make_integer_sequence<int, MaxMr>{});
  return t;
}

constexpr UkTable with_gemv(UkTable t, GemvFn gemv, int panels) {
  t.gemv = gemv;
  t.gemv_panels = panels;
  return t;
}

#if OSMI_KERNELS_X86
// Also the AVX-512 table's: per element the same FMA chain, and a one-row product is bound by
// the weight stream, not by the vector width. Measured on Zen 5 (session 22, bench/README.md):
// an AVX-512 GEMV (8 panels, one zmm chain each) ran level with this one from L2 (1x256x256,
// 39-49 against 45-48 GFLOP/s) to L3 (1x2048x2048, 39-40 against 27-38), so it was not kept.
void gemv_avx2(int kc, const float* a, const float* b, size_t b_panel, int panels, float* c);
#endif

}  // namespace osmi::kernels::detail
