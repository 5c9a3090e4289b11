// The one percentile of the tools and benches: linear interpolation between closest ranks
// (NumPy's default "linear" method), so osmi bench, osmi eval, the soak driver and the noise-floor
// probe report the same statistic a Python check computes with np.percentile / np.quantile.
#pragma once
#include <algorithm>
#include <cstddef>
#include <vector>

namespace osmi::stats {

// q in [0, 1]; `sorted` ascending. 0 for an empty vector.
inline double percentile_sorted(const std::vector<double>& sorted, double q) {
  if (sorted.empty()) return 0;
  const double pos = q * double(sorted.size() - 1);
  const size_t lo = static_cast<size_t>(pos);
  const size_t hi = std::min(lo + 1, sorted.size() - 1);
  return sorted[lo] + (pos - double(lo)) * (sorted[hi] - sorted[lo]);
}

// The same for unsorted samples (sorts a copy).
inline double percentile(std::vector<double> v, double q) {
  std::sort(v.begin(), v.end());
  return percentile_sorted(v, q);
}

}  // namespace osmi::stats
