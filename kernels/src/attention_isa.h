// Per-ISA flash attention cores behind attention.h (private); flash_attention__avx512 is in
// flash_attention__avx512.cpp.
#pragma once
#include <cstddef>

namespace osmi::kernels {

struct FlashArgs {
  int lq, lk, dh, lk_pad;  // lk_pad: multiple of 64
  const float* q;          // row i, head h at q + i * ldq + h * dh
  int ldq;
  const float* kt;         // head h at kt + h * dh * lk_pad: [lk_pad/64][dh][64], zero past lk
  const float* v;          // row j, head h at v + h * v_head + j * ldv
  int ldv;
  size_t v_head;
  float* o;                // row i, head h at o + i * ldo + h * dh
  int ldo;
  float scale;             // 1 / sqrt(dh)
};

// Query rows [q0, q1) of one head, q1 - q0 <= 48. The vector variants need dh % lanes == 0.
using FlashFn = void (*)(const FlashArgs&, int head, int q0, int q1);
void flash_attention__scalar(const FlashArgs& a, int head, int q0, int q1);
void flash_attention__avx2(const FlashArgs& a, int head, int q0, int q1);    // dh % 8 == 0
void flash_attention__avx512(const FlashArgs& a, int head, int q0, int q1);  // dh % 16 == 0
void flash_attention__neon(const FlashArgs& a, int head, int q0, int q1);    // dh % 4 == 0

}  // namespace osmi::kernels
