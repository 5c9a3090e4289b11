// The built-in SAM stand-in: deterministic, paints only palette colours over a black background,
// and separates the sample scene's objects.
#include "io/seg_provider.h"

#include <gtest/gtest.h>

#include <map>
#include <set>

#include "io/image_io.h"

#ifndef OSMI_SAMPLE_IMAGE
#error "OSMI_SAMPLE_IMAGE must point at data/sample/image.png"
#endif

TEST(SegProvider, PaintsPaletteLabelsAndIsDeterministic) {
  cv::Mat rgb = osmi::io::read_rgb_image("--image", OSMI_SAMPLE_IMAGE);
  cv::Mat a = osmi::io::builtin_segmentation(rgb), b = osmi::io::builtin_segmentation(rgb);
  ASSERT_EQ(a.size(), rgb.size());
  ASSERT_EQ(cv::norm(a, b, cv::NORM_INF), 0.0);
  std::set<std::tuple<int, int, int>> palette;
  for (int i = 0; i < 512; ++i) {
    cv::Vec3b c = osmi::io::label_colour(i);
    palette.insert({c[0], c[1], c[2]});
  }
  std::map<std::tuple<int, int, int>, int> seen;
  for (int r = 0; r < a.rows; ++r)
    for (int c = 0; c < a.cols; ++c) {
      cv::Vec3b p = a.at<cv::Vec3b>(r, c);
      seen[{p[0], p[1], p[2]}]++;
    }
  int black = seen.count({0, 0, 0}) ? seen[{0, 0, 0}] : 0;
  EXPECT_GT(black, 0) << "the wall/floor should be background";
  int labels = 0;
  for (const auto& [col, count] : seen)
    if (col != std::make_tuple(0, 0, 0)) {
      EXPECT_TRUE(palette.count(col)) << "non-palette colour";
      ++labels;
    }
  EXPECT_GE(labels, 3) << "sofa, pillow, plant and lamp should get masks";
  // The red pillow's centre and the sofa's centre land in different masks.
  EXPECT_NE(a.at<cv::Vec3b>(122, 175), a.at<cv::Vec3b>(110, 65));
}

TEST(SegProvider, PaletteIsDistinct) {
  std::set<std::tuple<int, int, int>> cols;
  for (int i = 0; i < 64; ++i) {
    cv::Vec3b c = osmi::io::label_colour(i);
    cols.insert({c[0], c[1], c[2]});
    EXPECT_NE(std::make_tuple(int(c[0]), int(c[1]), int(c[2])), std::make_tuple(0, 0, 0));
  }
  EXPECT_EQ(cols.size(), 64u);
}
