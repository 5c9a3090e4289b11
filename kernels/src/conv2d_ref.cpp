// Direct convolution, the obviously-correct form: every output is one double-precision dot product
// over (cin, ky, kx) with zero padding k/2. Column blocks keep the inner loop contiguous without
// any heap scratch.
#include <algorithm>

#include "activation.h"
#include "osmi/kernels/reference.h"

namespace osmi::kernels {

void conv2d_ref(const Conv2dShape& s, const float* x, const float* weight, const float* bias,
                const float* residual, Act act, float slope, float* y) {
  const int pad = s.k / 2;
  const int oh = s.out_h(), ow = s.out_w();
  constexpr int kBlock = 64;  // output columns accumulated at once (stack, not heap)
  double acc[kBlock];
  for (int o = 0; o < s.cout; ++o) {
    const float* w_o = weight + static_cast<size_t>(o) * s.cin * s.k * s.k;
    for (int oy = 0; oy < oh; ++oy) {
      for (int ox0 = 0; ox0 < ow; ox0 += kBlock) {
        const int nb = std::min(kBlock, ow - ox0);
        std::fill(acc, acc + nb, bias ? static_cast<double>(bias[o]) : 0.0);
        for (int ci = 0; ci < s.cin; ++ci) {
          const float* x_c = x + static_cast<size_t>(ci) * s.h * s.w;
          const float* w_c = w_o + static_cast<size_t>(ci) * s.k * s.k;
          for (int ky = 0; ky < s.k; ++ky) {
            const int iy = oy * s.stride + ky - pad;
            if (iy < 0 || iy >= s.h) continue;
            const float* x_row = x_c + static_cast<size_t>(iy) * s.w;
            for (int kx = 0; kx < s.k; ++kx) {
              const double wv = w_c[ky * s.k + kx];
              for (int j = 0; j < nb; ++j) {
                const int ix = (ox0 + j) * s.stride + kx - pad;
                if (ix >= 0 && ix < s.w) acc[j] += wv * x_row[ix];
              }
            }
          }
        }
        const size_t out_base = (static_cast<size_t>(o) * oh + oy) * ow + ox0;
        for (int j = 0; j < nb; ++j) {
          float v = apply_act(static_cast<float>(acc[j]), act, slope);
          if (residual) v += residual[out_base + j];
          y[out_base + j] = v;
        }
      }
    }
  }
}

}  // namespace osmi::kernels
