// The transforms of conv2d_winograd (private): per-ISA builds of one plain-C++ body
// (winograd_f2x3_transforms_impl.h), written so the compiler vectorises it at each ISA's width.
// They only add and subtract (and apply the activation), so every variant writes the same bits
// except for an FMA the compiler may contract in the LeakyReLU + residual epilogue; the
// convolution's tests bound the result, not the bits.
#pragma once
#include <cstddef>

#include "osmi/kernels/dispatch.h"
#include "osmi/kernels/reference.h"

namespace osmi::kernels::detail {

inline constexpr int kWinoMaxTb = 96;  // most tiles per block (a tile-row segment is at most this)
// WinoInput::work, in rows of kWinoMaxTb + 2 floats: the stride-1, stride-2 and F(4x4, 3x3)
// input transforms.
inline constexpr int kWinoWorkRows = 16;
inline constexpr int kWinoS2WorkRows = 28;
inline constexpr int kWinoF4WorkRows = 48;

// Floats from one plane ξ of V to the next, for nt tiles and kc input channels: the plane's
// ⌈nt/16⌉ panels of kc·16 floats, and one cache line more, so that the planes do not all start at
// the same offset modulo 4 KiB (kc·16·4 bytes is 4 KiB per 16 channels): the column parts write
// 16, 25 or 36 planes at once, and aligned planes put those streams into the same cache sets.
inline size_t wino_v_plane_floats(int nt, int kc) {
  return static_cast<size_t>((nt + 15) / 16) * kc * 16 + 16;
}

// Input transform of tiles [t0, t0 + nt) (row-major over the th x tw tile grid) and the input
// channels ci0 + [cl0, cl1) of the K block of kc channels from ci0:
// V[ξ·wino_v_plane_floats(nt, kc) + (q·kc + cl)·16 + l] for block tile 16q + l, lanes past nt
// zero.
// `work` holds kWinoWorkRows (stride 2: kWinoS2WorkRows, F(4x4, 3x3): kWinoF4WorkRows) rows of
// kWinoMaxTb + 2 floats.
struct WinoInput {
  const float* x;  // [cin][h][w]
  int h, w, tw;
  int t0, nt, ci0, kc, cl0, cl1;
  float* v;
  float* work;
};
// Output transform y = Aᵀ M A of tiles [t0, t0 + nt) for channels [co0, co1); M[ξ] planes `ms`
// floats apart, each `tb` floats per channel from channel m_co0. Then + bias[co], activation,
// + residual (nullable), into y [cout][h][w].
struct WinoOutput {
  const float* m;
  size_t ms;
  int tb, m_co0;
  int h, w, tw;
  int t0, nt, co0, co1;
  const float* bias;
  const float* res;
  Act act;
  float slope;
  float* y;
};

using WinoInputFn = void (*)(const WinoInput&);
using WinoOutputFn = void (*)(const WinoOutput&);
// Stride 1 (F(2x2, 3x3), 16 planes), stride 2 (the polyphase 5x5 transform of
// winograd_f2x3s2_transforms_impl.h, 25 planes; WinoOutput's h, w are then the output's size)
// and stride 1 by F(4x4, 3x3) (winograd_f4x3_transforms_impl.h, 36 planes, 4x4 output tiles).
struct WinoTransforms {
  WinoInputFn input;
  WinoOutputFn output;
  WinoInputFn input_s2;
  WinoOutputFn output_s2;
  WinoInputFn input_f4;
  WinoOutputFn output_f4;
};

WinoTransforms winograd_f2x3_transforms_baseline();
#if OSMI_KERNELS_X86
WinoTransforms winograd_f2x3_transforms__avx2();
WinoTransforms winograd_f2x3_transforms__avx512();
#endif
// The variant for `isa` (the baseline where that ISA has none).
WinoTransforms winograd_f2x3_transforms_for(Isa isa);

}  // namespace osmi::kernels::detail
