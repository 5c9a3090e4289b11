// Camera frame -> network input (spec §3): 8-bit RGB/RGBA (row stride in bytes) to planar float
// [3][oh][ow] scaled by pixel_scale. Per axis: identity when the sizes match, an exact box
// (area-average) filter when shrinking, bilinear with half-pixel centres when enlarging. Separable,
// horizontal pass first, in float; scratch: image_resize_scratch_floats(ih, ow) floats.
#pragma once
#include <cstddef>
#include <cstdint>

namespace osmi::kernels {

size_t image_resize_scratch_floats(int ih, int ow);
void image_to_planar(const uint8_t* src, int iw, int ih, int channels, size_t stride, int ow, int oh,
                     float pixel_scale, float* out, float* scratch);

}  // namespace osmi::kernels
