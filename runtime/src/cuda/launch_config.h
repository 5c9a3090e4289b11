// Launch configurations of the CUDA kernels as plain C++ (shared by the .cu launchers and the
// CPU unit tests): tile sizes and the grids that cover each step's iteration space.
#pragma once
#include <cstddef>
#include <cstdint>

namespace osmi::cuda {

struct LaunchDims { unsigned gx = 1, gy = 1, gz = 1, block = 1; };

// GEMM: 64 x 64 output tile per block, K in slices of 16, 8 warps (256 threads).
inline constexpr int kGemmBm = 64, kGemmBn = 64, kGemmBk = 16, kGemmThreads = 256;
// Attention: one warp per (query row, head), 4 warps per block; keys in blocks of 32.
inline constexpr int kAttnWarps = 4, kAttnKeyBlock = 32;
// Row reductions (LayerNorm, GroupNorm) and elementwise kernels.
inline constexpr int kRowThreads = 256, kEltThreads = 256;
// Sinkhorn runs in one block (its iterations are sequential and its sizes small).
inline constexpr int kSinkhornThreads = 256;

inline unsigned ceil_div(size_t a, size_t b) { return static_cast<unsigned>((a + b - 1) / b); }

// grid.x over N (pixels / tokens), grid.y over M (output channels / features).
inline LaunchDims gemm_launch(int m, int n) {
  return {ceil_div(static_cast<size_t>(n), kGemmBn), ceil_div(static_cast<size_t>(m), kGemmBm), 1,
          kGemmThreads};
}
inline LaunchDims attention_launch(int lq, int heads) {
  return {ceil_div(static_cast<size_t>(lq), kAttnWarps), static_cast<unsigned>(heads), 1,
          kAttnWarps * 32};
}
inline size_t attention_smem_bytes(int head_dim) {
  return static_cast<size_t>(kAttnWarps) * static_cast<size_t>(head_dim) * sizeof(float);
}
inline LaunchDims rows_launch(int rows) { return {static_cast<unsigned>(rows), 1, 1, kRowThreads}; }
inline LaunchDims elementwise_launch(size_t n) {
  return {ceil_div(n > 0 ? n : 1, kEltThreads), 1, 1, kEltThreads};
}
// Largest grid.x / grid.y the device accepts (grid.y, z are limited to 65535).
inline constexpr unsigned kMaxGridX = 2147483647u, kMaxGridY = 65535u;
inline bool launch_fits(const LaunchDims& d) { return d.gx <= kMaxGridX && d.gy <= kMaxGridY && d.gz <= kMaxGridY; }

}  // namespace osmi::cuda
