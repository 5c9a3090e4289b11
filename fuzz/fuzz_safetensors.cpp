// libFuzzer: the safetensors reader (checkpoints are untrusted input to osmi-convert).
#include "safetensors.h"

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  osmi::st::File f;
  if (osmi::st::File::from_buffer(data, size, "fuzz", &f).ok()) {
    for (const auto& [name, t] : f.tensors()) {
      if (t.numel() <= (1 << 16)) {
        (void)osmi::st::to_f32(t);
        (void)osmi::st::to_f64(t);
      }
    }
  }
  return 0;
}
