#include "flash_impl.h"

namespace osmi::kernels {

// one lane: 8 keys per block keeps the per-block softmax overhead small.
void flash_attention__scalar(const FlashArgs& a, int head, int q0, int q1) {
  flash_rows<F32x1, 6, 8>(a, head, q0, q1);
}

}  // namespace osmi::kernels
