#include "osmi/kernels/image_resize.h"

#include <algorithm>
#include <cmath>

namespace osmi::kernels {
namespace {

// Resamples n_in samples (stride `step` floats apart, 3 interleaved channels) to n_out.
template <class Get, class Put>
void resample_axis(int n_in, int n_out, Get get, Put put) {
  if (n_in == n_out) {
    for (int o = 0; o < n_out; ++o)
      for (int c = 0; c < 3; ++c) put(o, c, get(o, c));
    return;
  }
  const double scale = double(n_in) / n_out;
  if (scale > 1.0) {  // box filter: output o averages input [o*scale, (o+1)*scale)
    for (int o = 0; o < n_out; ++o) {
      const double a = o * scale, b = (o + 1) * scale;
      const int i0 = static_cast<int>(std::floor(a)), i1 = std::min(n_in, static_cast<int>(std::ceil(b)));
      double acc[3] = {0, 0, 0};
      for (int i = i0; i < i1; ++i) {
        const double w = std::min(b, double(i + 1)) - std::max(a, double(i));
        for (int c = 0; c < 3; ++c) acc[c] += w * get(i, c);
      }
      for (int c = 0; c < 3; ++c) put(o, c, static_cast<float>(acc[c] / scale));
    }
    return;
  }
  for (int o = 0; o < n_out; ++o) {  // bilinear, half-pixel centres, edge-clamped
    const double x = (o + 0.5) * scale - 0.5;
    int i0 = static_cast<int>(std::floor(x));
    const double f = x - i0;
    const int ia = std::clamp(i0, 0, n_in - 1), ib = std::clamp(i0 + 1, 0, n_in - 1);
    for (int c = 0; c < 3; ++c)
      put(o, c, static_cast<float>((1.0 - f) * get(ia, c) + f * get(ib, c)));
  }
}

}  // namespace

size_t image_resize_scratch_floats(int ih, int ow) { return size_t(ih) * ow * 3; }

void image_to_planar(const uint8_t* src, int iw, int ih, int channels, size_t stride, int ow, int oh,
                     float pixel_scale, float* out, float* tmp) {
  // Horizontal pass: tmp[r][x][c] for every source row r.
  for (int r = 0; r < ih; ++r) {
    const uint8_t* row = src + size_t(r) * stride;
    float* t = tmp + size_t(r) * ow * 3;
    resample_axis(
        iw, ow, [&](int i, int c) { return float(row[size_t(i) * channels + c]); },
        [&](int o, int c, float v) { t[size_t(o) * 3 + c] = v; });
  }
  // Vertical pass per output column, into planar output with the pixel scale applied.
  const size_t plane = size_t(ow) * oh;
  for (int x = 0; x < ow; ++x) {
    resample_axis(
        ih, oh, [&](int i, int c) { return tmp[(size_t(i) * ow + x) * 3 + c]; },
        [&](int o, int c, float v) { out[c * plane + size_t(o) * ow + x] = v * pixel_scale; });
  }
}

}  // namespace osmi::kernels
