#include "osmi/kernels/select_nearest.h"

#include <algorithm>

namespace osmi::kernels {
namespace {

struct Cand {
  double d2;
  uint32_t idx;
};
// "a is farther than b": the heap keeps the farthest kept candidate on top.
inline bool farther(const Cand& a, const Cand& b) { return a.d2 > b.d2 || (a.d2 == b.d2 && a.idx > b.idx); }

template <typename T>
inline double dist2(const T* p, const double c[3]) {
  const double dx = double(p[0]) - c[0], dy = double(p[1]) - c[1], dz = double(p[2]) - c[2];
  return dx * dx + dy * dy + dz * dz;
}

void sift_down(uint32_t* heap, double* d2, size_t k, size_t i) {
  while (true) {
    size_t l = 2 * i + 1, r = l + 1, top = i;
    if (l < k && farther({d2[l], heap[l]}, {d2[top], heap[top]})) top = l;
    if (r < k && farther({d2[r], heap[r]}, {d2[top], heap[top]})) top = r;
    if (top == i) return;
    std::swap(heap[i], heap[top]);
    std::swap(d2[i], d2[top]);
    i = top;
  }
}

}  // namespace

template <typename T>
void select_nearest_impl(const T* xyz, size_t n, size_t stride, const double cam[3], size_t k,
                         uint32_t* out) {
  if (k == 0 || n < k) return;
  // Distances of the kept candidates live on the stack for the usual k (N_near = 10); larger k
  // falls back to recomputing them, which keeps the function allocation-free.
  constexpr size_t kStackK = 64;
  double d2_stack[kStackK];
  if (k > kStackK) {
    // Simple, allocation-free O(N k) fallback for unusually large k.
    size_t filled = 0;
    for (size_t i = 0; i < n; ++i) {
      const Cand c{dist2(xyz + i * stride, cam), static_cast<uint32_t>(i)};
      if (filled < k) {
        size_t j = filled++;
        while (j > 0 && farther({dist2(xyz + size_t(out[j - 1]) * stride, cam), out[j - 1]}, c)) {
          out[j] = out[j - 1];
          --j;
        }
        out[j] = c.idx;
      } else if (farther({dist2(xyz + size_t(out[k - 1]) * stride, cam), out[k - 1]}, c)) {
        size_t j = k - 1;
        while (j > 0 && farther({dist2(xyz + size_t(out[j - 1]) * stride, cam), out[j - 1]}, c)) {
          out[j] = out[j - 1];
          --j;
        }
        out[j] = c.idx;
      }
    }
    return;
  }
  double* d2 = d2_stack;
  for (size_t i = 0; i < k; ++i) {
    out[i] = static_cast<uint32_t>(i);
    d2[i] = dist2(xyz + i * stride, cam);
  }
  for (size_t i = k / 2; i-- > 0;) sift_down(out, d2, k, i);
  for (size_t i = k; i < n; ++i) {
    const double d = dist2(xyz + i * stride, cam);
    // Later indices lose ties, so only a strictly smaller distance enters the heap.
    if (d < d2[0]) {
      out[0] = static_cast<uint32_t>(i);
      d2[0] = d;
      sift_down(out, d2, k, 0);
    }
  }
  // Heap -> ascending (distance, index) order by repeated extraction (k is small).
  for (size_t end = k; end > 1; --end) {
    std::swap(out[0], out[end - 1]);
    std::swap(d2[0], d2[end - 1]);
    sift_down(out, d2, end - 1, 0);
  }
}

void select_nearest(const float* xyz, size_t n, size_t stride, const double cam[3], size_t k,
                    uint32_t* out) {
  select_nearest_impl(xyz, n, stride, cam, k, out);
}

void select_nearest(const double* xyz, size_t n, size_t stride, const double cam[3], size_t k,
                    uint32_t* out) {
  select_nearest_impl(xyz, n, stride, cam, k, out);
}

}  // namespace osmi::kernels
