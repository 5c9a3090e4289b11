// winograd_f2x3_transforms_impl.h at the build's baseline ISA (SSE2 on x86-64, NEON on ARM),
// and the per-ISA choice.
#include "winograd_f2x3_transforms_impl.h"
#include "winograd_f2x3s2_transforms_impl.h"
#include "winograd_f4x3_transforms_impl.h"

namespace osmi::kernels::detail {

WinoTransforms winograd_f2x3_transforms_baseline() { return {&wino_input_impl, &wino_output_impl, &wino_s2_input_impl, &wino_s2_output_impl,
          &wino_f4_input_impl, &wino_f4_output_impl}; }

WinoTransforms winograd_f2x3_transforms_for(Isa isa) {
#if OSMI_KERNELS_X86
  if (isa == Isa::Avx512) return winograd_f2x3_transforms__avx512();
  if (isa == Isa::Avx2) return winograd_f2x3_transforms__avx2();
#endif
  (void)isa;
  return winograd_f2x3_transforms_baseline();
}

}  // namespace osmi::kernels::detail
