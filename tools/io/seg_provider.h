// Built-in stand-in for SAM (spec §2 row 2) when `osmi run` gets no --seg: OpenCV's graph-based
// segmentation (Felzenszwalb-Huttenlocher, ximgproc) painted as the §2 colour label image.
// Painting rule, as §2 describes SAM's: black background; masks painted in descending area order
// (small masks on top) with a fixed colour per mask index (index 0 = largest kept mask):
//   colour(i) = HSV(hue = frac(0.61803398875 * i), s = 0.85, v = 1.0) as 8-bit RGB.
// Segments covering more than 40% of the frame are treated as background (left black), as SAM's
// automatic masks rarely cover walls/floors as one object; segments under 0.1% are dropped.
#pragma once
#include <opencv2/core.hpp>

namespace osmi::io {

struct SegProviderOptions {
  double sigma = 0.8;          // Gaussian pre-smoothing
  float k = 300.0f;            // FH threshold; larger = larger segments (scaled by image size)
  double min_fraction = 0.001;
  double max_fraction = 0.40;
};

cv::Vec3b label_colour(int index);
// rgb: 8-bit RGB. Returns the RGB label image of the same size.
cv::Mat builtin_segmentation(const cv::Mat& rgb, const SegProviderOptions& options = {});

}  // namespace osmi::io
