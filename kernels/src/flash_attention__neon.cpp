#include "flash_impl.h"

namespace osmi::kernels {

// MR 6 x KV 4: 24 q accumulators + 4 key vectors + 1 broadcast of 32 registers.
void flash_attention__neon(const FlashArgs& a, int head, int q0, int q1) {
  flash_rows<F32x4, 6, 4>(a, head, q0, q1);
}

}  // namespace osmi::kernels
