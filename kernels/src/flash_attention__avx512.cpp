#include "flash_impl.h"

namespace osmi::kernels {

// MR 6 x KV 4: 24 zmm accumulators + 4 key vectors + 1 broadcast of 32 registers. (MR 12 x KV 2,
// half the K/V traffic per FLOP, measured no faster at dh 256 and 30% slower at dh 32.)
void flash_attention__avx512(const FlashArgs& a, int head, int q0, int q1) {
  flash_rows<F32x16, 6, 4>(a, head, q0, q1);
}

}  // namespace osmi::kernels
