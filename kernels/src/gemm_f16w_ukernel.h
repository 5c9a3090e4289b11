// Internal contract between gemm_f16w.cpp and its NEON tile (gemm_f16w_ukernel__neon.cpp).
// A tile computes out[r][j] = sum over kk (increasing) of x[r][kk] * W[16p + j][kk] for r < 6,
// j < 16 with one FP32 fused multiply-add per kk, from one FP16 panel (gemm_f16w.h). The driver
// passes 6 row pointers, repeating the last valid one when fewer rows remain, and applies the
// epilogue itself, so every path shares it.
#pragma once
#include <cstdint>

namespace osmi::kernels::detail {

inline constexpr int kF16wMr = 6;
using F16wTileFn = void (*)(const float* const rows[kF16wMr], int k, const uint16_t* panel,
                            float out[kF16wMr][16]);

void f16w_tile_scalar(const float* const rows[kF16wMr], int k, const uint16_t* panel,
                      float out[kF16wMr][16]);
#if defined(__aarch64__)
void f16w_tile_neon(const float* const rows[kF16wMr], int k, const uint16_t* panel,
                    float out[kF16wMr][16]);
#endif

}  // namespace osmi::kernels::detail
