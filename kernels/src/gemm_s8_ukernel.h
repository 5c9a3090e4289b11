// Internal contract between gemm_s8.cpp (packing, driver, dispatch) and the int8 micro-kernels
// (gemm_s8_ukernel__neon.cpp, gemm_s8_ukernel__neon_dotprod.cpp). Not part of the public API.
//
// A micro-kernel computes out[r][j] = sum_kk rows[r][kk] * W[16p + j][kk] for r < 4, j < 16 over
// all of k (the int32 sum is exact, so order does not matter), from one packed panel (gemm_s8.h).
// The driver passes 4 row pointers, repeating the last valid one when fewer rows remain.
// Only declarations here: the dotprod file is built with -march=armv8.2-a+dotprod, so it must
// not share inline functions with baseline code (the linker could keep its copy for everyone).
#pragma once
#include <cstdint>

namespace osmi::kernels::detail {

inline constexpr int kS8Mr = 4;
using S8TileFn = void (*)(const int8_t* const rows[kS8Mr], int k, const int8_t* panel,
                          int32_t out[kS8Mr][16]);

void s8_tile_scalar(const int8_t* const rows[kS8Mr], int k, const int8_t* panel,
                    int32_t out[kS8Mr][16]);
#if defined(__aarch64__)
void s8_tile_neon(const int8_t* const rows[kS8Mr], int k, const int8_t* panel,
                  int32_t out[kS8Mr][16]);
void s8_tile_neon_dotprod(const int8_t* const rows[kS8Mr], int k, const int8_t* panel,
                          int32_t out[kS8Mr][16]);
#endif

}  // namespace osmi::kernels::detail
