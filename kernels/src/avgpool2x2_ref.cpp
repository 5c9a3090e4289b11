// AvgPool2d(2, 2), floor mode, no padding: an odd last row/column is dropped, as in PyTorch.
#include "osmi/kernels/reference.h"

namespace osmi::kernels {

void avgpool2x2_ref(int c, int h, int w, const float* x, float* y) {
  const int oh = h / 2, ow = w / 2;
  for (int ch = 0; ch < c; ++ch) {
    const float* xc = x + static_cast<size_t>(ch) * h * w;
    float* yc = y + static_cast<size_t>(ch) * oh * ow;
    for (int oy = 0; oy < oh; ++oy) {
      const float* r0 = xc + static_cast<size_t>(2 * oy) * w;
      const float* r1 = r0 + w;
      for (int ox = 0; ox < ow; ++ox) {
        const double sum = static_cast<double>(r0[2 * ox]) + r0[2 * ox + 1] + r1[2 * ox] +
                           r1[2 * ox + 1];
        yc[static_cast<size_t>(oy) * ow + ox] = static_cast<float>(sum * 0.25);
      }
    }
  }
}

}  // namespace osmi::kernels
