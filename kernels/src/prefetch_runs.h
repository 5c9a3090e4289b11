// Runs of cache lines to prefetch (private): the same span of consecutive planes of a tensor,
// e.g. one pixel block's row segment in every input channel of a convolution, or in every
// output channel it is about to store. conv2d_packed hands them to the micro-kernels, which
// spread them through their k loops (UkArgs::pf_run_lines, gemm_ukernel.h).
#pragma once
#include <cstddef>
#include <cstdint>

namespace osmi::kernels::detail {

// `runs` runs of `lines` 64-byte lines, the first from `first`, `stride` floats apart. A
// prefetch of each of a run's addresses fetches every line that holds a float of its span.
struct PrefetchRuns {
  const float* first = nullptr;
  int runs = 0, lines = 0;
  std::ptrdiff_t stride = 0;
};

// Floats [begin, end) of planes c0 .. c0 + planes - 1 of x (planes of `plane` floats).
// A prefetch fetches the line holding its address. Runs one plane apart share the first run's
// place in its lines only when a plane is a whole number of lines; otherwise a run may
// straddle one line more than another, and every run gets that one more.
inline PrefetchRuns plane_runs(const float* x, size_t plane, int c0, int planes, size_t begin, size_t end) {
  PrefetchRuns r;
  if (planes <= 0 || begin >= end) return r;
  const auto a = reinterpret_cast<uintptr_t>(x + static_cast<size_t>(c0) * plane + begin);
  const size_t bytes = (end - begin) * sizeof(float);
  if (plane * sizeof(float) % 64 == 0) {
    r.first = reinterpret_cast<const float*>(a & ~uintptr_t(63));
    r.lines = static_cast<int>(((a + bytes - 1) >> 6) - (a >> 6) + 1);
  } else {
    r.first = reinterpret_cast<const float*>(a);
    r.lines = static_cast<int>((bytes + 63) / 64 + 1);
  }
  r.runs = planes;
  r.stride = static_cast<std::ptrdiff_t>(plane);
  return r;
}

}  // namespace osmi::kernels::detail
