// libFuzzer: the .npy reader used for --llp/--vci/--ova/--source/--target.
#include <string>

#include "io/npy.h"

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  osmi::io::NpyArray a;
  (void)osmi::io::parse_npy(std::string(reinterpret_cast<const char*>(data), size), "fuzz", &a);
  return 0;
}
