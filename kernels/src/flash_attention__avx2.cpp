#include "flash_impl.h"

namespace osmi::kernels {

// MR 6 x KV 2: 12 ymm accumulators + 2 key vectors + 1 broadcast of 16 registers.
void flash_attention__avx2(const FlashArgs& a, int head, int q0, int q1) {
  flash_rows<F32x8, 6, 2>(a, head, q0, q1);
}

}  // namespace osmi::kernels
