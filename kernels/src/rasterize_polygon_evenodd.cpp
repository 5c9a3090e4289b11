// Even-odd rasterisation at pixel centres in float64, spec §10.3, in the scanline form: for row r
// (y = r + 0.5) collect the crossings x_int of every edge that passes the half-open test
// (y_a > y) != (y_b > y), sort them, and pixel c is inside iff an odd number of crossings are
// strictly right of c + 0.5, which is exactly the crossing-number test "count edges with
// x < x_int".
#include <algorithm>
#include <cmath>
#include <cstring>

#include "osmi/kernels/reference.h"

namespace osmi::kernels {

void rasterize_polygon_evenodd(int n, const double* xy, int h, int w, uint8_t* mask,
                               double* scratch) {
  if (h <= 0 || w <= 0) return;
  std::memset(mask, 0, static_cast<size_t>(h) * w);
  if (n <= 0) return;
  double* crossings = scratch;  // at most one per edge
  for (int r = 0; r < h; ++r) {
    const double y = r + 0.5;
    int count = 0;
    for (int i = 0; i < n; ++i) {
      const int j = (i + 1 == n) ? 0 : i + 1;  // closing edge p(n-1) -> p0
      const double xa = xy[2 * i], ya = xy[2 * i + 1];
      const double xb = xy[2 * j], yb = xy[2 * j + 1];
      // The spec's operation order (as in models/raster.py): xa + ((y - ya) * (xb - xa)) / (yb - ya).
      // The add takes a quotient, so FMA contraction cannot change the result on any target.
      if ((ya > y) != (yb > y)) {
        const double x_int = xa + (y - ya) * (xb - xa) / (yb - ya);
        // A NaN crossing (NaN/inf vertex) satisfies no "x < x_int"; dropping it keeps the
        // definition and keeps std::sort's ordering strict.
        if (!std::isnan(x_int)) crossings[count++] = x_int;
      }
    }
    if (count == 0) continue;
    std::sort(crossings, crossings + count);
    uint8_t* row = mask + static_cast<size_t>(r) * w;
    int left = 0;  // number of crossings <= the current centre; the rest lie strictly right
    for (int c = 0; c < w; ++c) {
      const double xc = c + 0.5;
      while (left < count && crossings[left] <= xc) ++left;
      if ((count - left) % 2 == 1) row[c] = 255;
    }
  }
}

}  // namespace osmi::kernels
