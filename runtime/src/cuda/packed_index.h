// Where element (row r, column kk) of a logical row-major [rows][per_row] weight lives in each
// stored layout of format.h. The CUDA kernels read the file's packed weights in place through
// these functions (no repacking at load), and the CPU tests check them against the packers of
// kernels/gemm.h and conv.h. Host and device code share this header.
#pragma once
#include <cstddef>
#include <cstdint>

#if defined(__CUDACC__)
#define OSMI_HD __host__ __device__ __forceinline__
#else
#define OSMI_HD inline
#endif

namespace osmi::cuda {

// Numeric values of format::kPacking* (format.h), repeated so device code needs no host header;
// cuda_plan.cpp static_asserts that they agree.
inline constexpr uint32_t kRowMajor = 0;
inline constexpr uint32_t kGemmPanel16 = 1;
inline constexpr uint32_t kConvRowTile12 = 2;

OSMI_HD size_t packed_index(uint32_t packing, size_t r, size_t kk, size_t per_row) {
  if (packing == kGemmPanel16) return (r / 16) * 16 * per_row + kk * 16 + r % 16;
  if (packing == kConvRowTile12) return ((r / 12) * per_row + kk) * 12 + r % 12;
  return r * per_row + kk;
}

}  // namespace osmi::cuda
