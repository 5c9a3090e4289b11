#include "flash_impl.h"

// The vector traits are AArch64 NEON (vdivq, vfmaq, vaddvq); on 32-bit ARM the dispatchers
// never select these variants, so the TU is empty there.
#if defined(__aarch64__)
namespace osmi::kernels {

// MR 6 x KV 4: 24 q accumulators + 4 key vectors + 1 broadcast of 32 registers.
void flash_attention__neon(const FlashArgs& a, int head, int q0, int q1) {
  flash_rows<F32x4, 6, 4>(a, head, q0, q1);
}

}  // namespace osmi::kernels
#endif  // __aarch64__
