// OVA input selection (spec §2 row 5): the k points of a cloud nearest to the camera centre by
// Euclidean distance, ties broken by lower point index. One pass, O(N log k), no allocation:
// the caller's `out` (k entries) holds a bounded max-heap during the scan.
#pragma once
#include <cstddef>
#include <cstdint>

namespace osmi::kernels {

// xyz: n points, `stride` floats apart (x, y, z first). Writes the indices of the k nearest
// points to out[0..k) in ascending (distance, index) order. Requires k <= n. Distances are
// computed in double, so ties are exact ties of the float coordinates.
void select_nearest(const float* xyz, size_t n, size_t stride, const double cam[3], size_t k,
                    uint32_t* out);
// The same on double coordinates (a PLY that stores x, y, z as double: rounding them to float
// first would merge or reorder points the spec's exact distance tells apart, e.g. in map frames
// with coordinates near 1e5 m, where a float's step is 8 mm).
void select_nearest(const double* xyz, size_t n, size_t stride, const double cam[3], size_t k,
                    uint32_t* out);

}  // namespace osmi::kernels
