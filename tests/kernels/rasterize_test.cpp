// Even-odd rasteriser (spec §10.3): hand-derived masks for squares, triangles and a bow-tie,
// degenerate polygons, and bit-identity with the per-pixel crossing-number definition.
#include <gtest/gtest.h>

#include <cmath>
#include <limits>
#include <random>
#include <vector>

#include "osmi/kernels/reference.h"

namespace k = osmi::kernels;

namespace {

std::vector<uint8_t> raster(const std::vector<double>& xy, int h, int w) {
  const int n = static_cast<int>(xy.size() / 2);
  std::vector<uint8_t> mask(static_cast<size_t>(h) * w, 77);  // garbage: must be overwritten
  std::vector<double> scratch(std::max(n, 1));
  k::rasterize_polygon_evenodd(n, xy.data(), h, w, mask.data(), scratch.data());
  return mask;
}

// The spec's definition, literally: count edges with (ya > y) != (yb > y) and x < x_int.
bool inside_by_crossing_number(const std::vector<double>& xy, double x, double y) {
  const size_t n = xy.size() / 2;
  int count = 0;
  for (size_t i = 0; i < n; ++i) {
    const size_t j = (i + 1) % n;
    const double xa = xy[2 * i], ya = xy[2 * i + 1], xb = xy[2 * j], yb = xy[2 * j + 1];
    if ((ya > y) != (yb > y) && x < xa + (y - ya) * (xb - xa) / (yb - ya)) ++count;
  }
  return count % 2 == 1;
}

size_t count_on(const std::vector<uint8_t>& m) {
  size_t c = 0;
  for (uint8_t v : m) c += (v == 255);
  return c;
}

}  // namespace

TEST(RasterizeEvenOdd, AxisAlignedSquareCoversThePixelsWhoseCentresAreInside) {
  const std::vector<double> sq = {1, 1, 3, 1, 3, 3, 1, 3};
  const auto m = raster(sq, 5, 5);
  for (int r = 0; r < 5; ++r)
    for (int c = 0; c < 5; ++c)
      EXPECT_EQ(m[r * 5 + c], (r >= 1 && r <= 2 && c >= 1 && c <= 2) ? 255 : 0) << r << "," << c;
  // Orientation does not matter.
  const std::vector<double> reversed = {1, 3, 3, 3, 3, 1, 1, 1};
  EXPECT_EQ(raster(reversed, 5, 5), m);
}

TEST(RasterizeEvenOdd, HalfOpenRuleOnPixelCentreBoundaries) {
  // Square from 0.5 to 2.5, every edge through pixel centres. Rows: the vertical edges pass
  // (ya > y) != (yb > y) for y in [0.5, 2.5), so rows 0 and 1 are in and row 2 (y = 2.5) is out.
  // Columns: crossings at 0.5 and 2.5, inside iff 0.5 <= c + 0.5 < 2.5, so columns 0 and 1.
  const std::vector<double> sq = {0.5, 0.5, 2.5, 0.5, 2.5, 2.5, 0.5, 2.5};
  const auto m = raster(sq, 4, 4);
  for (int r = 0; r < 4; ++r)
    for (int c = 0; c < 4; ++c)
      EXPECT_EQ(m[r * 4 + c], (r <= 1 && c <= 1) ? 255 : 0) << r << "," << c;
}

TEST(RasterizeEvenOdd, RightTriangleBelowTheDiagonal) {
  // (0,0) (8,0) (8,8): pixel centre (c+.5, r+.5) is inside iff x >= y, i.e. c >= r.
  const std::vector<double> tri = {0, 0, 8, 0, 8, 8};
  const auto m = raster(tri, 8, 8);
  for (int r = 0; r < 8; ++r)
    for (int c = 0; c < 8; ++c) EXPECT_EQ(m[r * 8 + c], c >= r ? 255 : 0) << r << "," << c;
}

TEST(RasterizeEvenOdd, SelfIntersectingBowTieGivesTwoTriangles) {
  // (0,0) -> (8,8) -> (8,0) -> (0,8): left triangle x < min(y, 8-y), right x >= max(y, 8-y).
  const std::vector<double> bow = {0, 0, 8, 8, 8, 0, 0, 8};
  const auto m = raster(bow, 8, 8);
  for (int r = 0; r < 8; ++r)
    for (int c = 0; c < 8; ++c) {
      const double x = c + 0.5, y = r + 0.5;
      const bool left = x >= 0 && x < std::min(y, 8 - y);
      const bool right = x >= std::max(y, 8 - y) && x < 8;
      EXPECT_EQ(m[r * 8 + c], (left || right) ? 255 : 0) << r << "," << c;
    }
}

TEST(RasterizeEvenOdd, DoublyTracedSquareHasEvenParityAndIsEmpty) {
  const std::vector<double> twice = {1, 1, 5, 1, 5, 5, 1, 5, 1, 1, 5, 1, 5, 5, 1, 5};
  EXPECT_EQ(count_on(raster(twice, 6, 6)), 0u);
}

TEST(RasterizeEvenOdd, DegeneratePolygonsGiveEmptyMasks) {
  EXPECT_EQ(count_on(raster({}, 4, 4)), 0u);
  EXPECT_EQ(count_on(raster({1.5, 1.5}, 4, 4)), 0u);
  EXPECT_EQ(count_on(raster({0.2, 0.3, 3.7, 3.1}, 4, 4)), 0u);          // a segment
  EXPECT_EQ(count_on(raster({0, 0, 1, 1, 2, 2, 3, 3, 4, 4}, 4, 4)), 0u);  // collinear
  EXPECT_EQ(count_on(raster({2, 2, 2, 2, 2, 2}, 4, 4)), 0u);              // one point
}

TEST(RasterizeEvenOdd, NonFiniteVerticesFollowTheDefinitionWithoutCrashing) {
  const double nan = std::numeric_limits<double>::quiet_NaN();
  const double inf = std::numeric_limits<double>::infinity();
  const std::vector<std::vector<double>> polys = {
      {nan, 1, 3, nan, 3, 3},
      {0.5, 0.5, nan, 3.5, 3.5, 0.5, 2, 2},
      {0, 0, inf, 2, 4, 4, 1, 3},
      {-inf, 1, inf, 1.5, 2, 4, nan, nan, 3, 0.2},
  };
  for (const auto& poly : polys) {
    const auto m = raster(poly, 6, 6);
    for (int r = 0; r < 6; ++r)
      for (int c = 0; c < 6; ++c)
        ASSERT_EQ(m[r * 6 + c] == 255, inside_by_crossing_number(poly, c + 0.5, r + 0.5))
            << r << "," << c;
  }
}

TEST(RasterizeEvenOdd, PolygonOutsideTheImageIsClipped) {
  const std::vector<double> big = {-10, -10, 20, -10, 20, 20, -10, 20};
  EXPECT_EQ(count_on(raster(big, 3, 5)), 15u);
  const std::vector<double> away = {10, 10, 12, 10, 12, 12};
  EXPECT_EQ(count_on(raster(away, 3, 5)), 0u);
}

TEST(RasterizeEvenOdd, BitIdenticalToTheCrossingNumberDefinitionOnRandomPolygons) {
  std::mt19937 rng(5);
  std::uniform_real_distribution<double> d(-2.0, 34.0);
  const int h = 30, w = 32;
  for (int trial = 0; trial < 50; ++trial) {
    std::vector<double> poly(2 * 10);  // 10 vertices, typically self-intersecting
    for (auto& v : poly) v = d(rng);
    if (trial % 5 == 0)  // snap to the half-pixel lattice: crossings land on pixel centres
      for (auto& v : poly) v = std::round(v * 2) / 2;
    const auto m = raster(poly, h, w);
    for (int r = 0; r < h; ++r)
      for (int c = 0; c < w; ++c)
        ASSERT_EQ(m[r * w + c] == 255, inside_by_crossing_number(poly, c + 0.5, r + 0.5))
            << "trial " << trial << " pixel " << r << "," << c;
    for (uint8_t v : m) ASSERT_TRUE(v == 0 || v == 255);
  }
}
