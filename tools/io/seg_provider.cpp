#include "io/seg_provider.h"

#include <algorithm>
#include <cmath>
#include <numeric>
#include <vector>

#include <opencv2/imgproc.hpp>
#include <opencv2/ximgproc/segmentation.hpp>

namespace osmi::io {

cv::Vec3b label_colour(int index) {
  const double h = std::fmod(0.61803398875 * index, 1.0) * 6.0, s = 0.85, v = 1.0;
  const int sector = static_cast<int>(h) % 6;
  const double f = h - std::floor(h);
  const double p = v * (1 - s), q = v * (1 - s * f), t = v * (1 - s * (1 - f));
  double r, g, b;
  switch (sector) {
    case 0: r = v; g = t; b = p; break;
    case 1: r = q; g = v; b = p; break;
    case 2: r = p; g = v; b = t; break;
    case 3: r = p; g = q; b = v; break;
    case 4: r = t; g = p; b = v; break;
    default: r = v; g = p; b = q; break;
  }
  auto u8 = [](double x) { return static_cast<uint8_t>(std::lround(x * 255.0)); };
  return cv::Vec3b(u8(r), u8(g), u8(b));
}

cv::Mat builtin_segmentation(const cv::Mat& rgb, const SegProviderOptions& o) {
  auto gs = cv::ximgproc::segmentation::createGraphSegmentation(o.sigma, o.k,
                                                                 std::max(16, rgb.rows * rgb.cols / 2000));
  cv::Mat labels;
  gs->processImage(rgb, labels);  // CV_32S, one id per segment
  double maxv = 0;
  cv::minMaxLoc(labels, nullptr, &maxv);
  const int n = static_cast<int>(maxv) + 1;
  std::vector<long> area(n, 0);
  for (int r = 0; r < labels.rows; ++r) {
    const int* row = labels.ptr<int>(r);
    for (int c = 0; c < labels.cols; ++c) ++area[row[c]];
  }
  const double total = double(rgb.rows) * rgb.cols;
  std::vector<int> order(n);
  std::iota(order.begin(), order.end(), 0);
  // Descending area, ties by label id, so the painting is deterministic.
  std::sort(order.begin(), order.end(), [&](int a, int b) { return area[a] != area[b] ? area[a] > area[b] : a < b; });
  std::vector<int> rank(n, -1);
  int kept = 0;
  for (int id : order) {
    const double frac = area[id] / total;
    if (frac > o.max_fraction || frac < o.min_fraction) continue;
    rank[id] = kept++;
  }
  cv::Mat out(rgb.size(), CV_8UC3, cv::Scalar(0, 0, 0));
  // Segments are disjoint, so painting in area order and painting per pixel are the same image.
  for (int r = 0; r < labels.rows; ++r) {
    const int* row = labels.ptr<int>(r);
    cv::Vec3b* o8 = out.ptr<cv::Vec3b>(r);
    for (int c = 0; c < labels.cols; ++c)
      if (rank[row[c]] >= 0) o8[c] = label_colour(rank[row[c]]);
  }
  return out;
}

}  // namespace osmi::io
