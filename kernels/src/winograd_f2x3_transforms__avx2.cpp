// winograd_f2x3_transforms_impl.h compiled for AVX2 (8 lanes).
#include "winograd_f2x3_transforms_impl.h"
#include "winograd_f2x3s2_transforms_impl.h"
#include "winograd_f4x3_transforms_impl.h"

namespace osmi::kernels::detail {
WinoTransforms winograd_f2x3_transforms__avx2() { return {&wino_input_impl, &wino_output_impl, &wino_s2_input_impl, &wino_s2_output_impl,
          &wino_f4_input_impl, &wino_f4_output_impl}; }
}  // namespace osmi::kernels::detail
