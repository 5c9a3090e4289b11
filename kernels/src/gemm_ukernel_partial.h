// For ISAs without masked loads/stores (scalar, NEON): a tile with ncols < 16 is computed by the
// full-width kernel on a 16-wide copy of C, bias and residual on the stack, and only the valid
// columns are copied back. B is always full width (panels are zero-padded / scratch is padded).
#pragma once
#include <algorithm>

#include "gemm_ukernel.h"

namespace osmi::kernels::detail {

template <int MR, void (*Full)(const UkArgs&)>
void run_partial_via_stack(const UkArgs& g) {
  float c[MR * 16], res[MR * 16], bias[16];
  UkArgs t = g;
  const int nc = g.ncols;
  if (g.load_c)
    for (int i = 0; i < MR; ++i) std::copy(g.c + i * g.ldc, g.c + i * g.ldc + nc, c + i * 16);
  if (g.res) {
    std::fill(res, res + MR * 16, 0.0f);
    for (int i = 0; i < MR; ++i) std::copy(g.res + i * g.ldr, g.res + i * g.ldr + nc, res + i * 16);
    t.res = res;
    t.ldr = 16;
  }
  if (g.bias && !g.bias_per_row) {
    std::fill(bias, bias + 16, 0.0f);
    std::copy(g.bias, g.bias + nc, bias);
    t.bias = bias;
  }
  t.c = c;
  t.ldc = 16;
  t.ncols = 16;
  Full(t);
  for (int i = 0; i < MR; ++i) std::copy(c + i * 16, c + i * 16 + nc, g.c + i * g.ldc);
}

}  // namespace osmi::kernels::detail
