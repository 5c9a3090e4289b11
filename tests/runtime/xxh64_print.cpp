// Prints "length digest" for the test byte pattern at every length 0..200, for
// xxh64_vs_python.py to compare with Python's xxhash module.
#include <cinttypes>
#include <cstdio>
#include <vector>

#include "osmi/format.h"

int main() {
  for (size_t n = 0; n <= 200; ++n) {
    std::vector<unsigned char> b(n);
    for (size_t i = 0; i < n; ++i) b[i] = static_cast<unsigned char>((i * 31 + 7) & 0xff);
    osmi::format::Xxh64 h(0);
    h.update(b.data(), b.size());
    std::printf("%zu %016" PRIx64 "\n", n, h.digest());
  }
  return 0;
}
