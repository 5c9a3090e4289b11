// XXH64 (format.cpp) against known digests. The table was computed once with Python's xxhash
// module (python3-xxhash 3.0.0, xxhash.xxh64(bytes, seed=0)) over the byte pattern
// b[i] = (31*i + 7) & 0xff; xxh64_vs_python.py re-checks every length 0..200 live when python3
// has xxhash. Lengths cover the < 32-byte path, exact stripes and every tail branch (8/4/1).
#include <gtest/gtest.h>

#include <cstdint>
#include <vector>

#include "osmi/format.h"

namespace {

std::vector<unsigned char> pattern(size_t n) {
  std::vector<unsigned char> b(n);
  for (size_t i = 0; i < n; ++i) b[i] = static_cast<unsigned char>((i * 31 + 7) & 0xff);
  return b;
}

uint64_t one_shot(const std::vector<unsigned char>& b) {
  osmi::format::Xxh64 h(0);
  h.update(b.data(), b.size());
  return h.digest();
}

struct Golden { size_t len; uint64_t digest; };
constexpr Golden kGoldens[] = {
    {0, 0xEF46DB3751D8E999ULL},   {1, 0xA96C7F0CE858BBB7ULL},   {3, 0x56E6957632A487F9ULL},
    {4, 0xC60D15B1E3FF8F04ULL},   {7, 0xAFBEFC3D6C6F9A8EULL},   {8, 0x3DA5C7AA269683E0ULL},
    {15, 0xAE2A37EB9357CAA7ULL},  {31, 0x4A74F3A1A39AD4A1ULL},  {32, 0x8D57D6A4671CC43DULL},
    {33, 0x62C9FD21ED857664ULL},  {63, 0x5C320A0D2707057FULL},  {64, 0x7BBABBC45729D17EULL},
    {100, 0xEFA0AD2D3E70C151ULL}, {127, 0x4822F4E67F60EA91ULL}, {128, 0x725A5B9B3BEDFE94ULL},
    {199, 0xA030DFDC7F934631ULL}, {200, 0x95D9A0C977B4B6FBULL},
};

TEST(Xxh64, EmptyInputKnownVector) {
  osmi::format::Xxh64 h(0);
  EXPECT_EQ(h.digest(), 0xEF46DB3751D8E999ULL);
}

TEST(Xxh64, AbcKnownVector) {
  osmi::format::Xxh64 h(0);
  h.update("abc", 3);
  EXPECT_EQ(h.digest(), 0x44BC2CF5AD770999ULL);
}

TEST(Xxh64, MatchesPythonXxhashGoldens) {
  for (const Golden& g : kGoldens) {
    EXPECT_EQ(one_shot(pattern(g.len)), g.digest) << "length " << g.len;
  }
}

// Streaming in uneven chunks must give the one-shot digest (the reader hashes the header with
// the checksum field replaced by zeros as three separate updates).
TEST(Xxh64, ChunkedUpdatesEqualOneShot) {
  const std::vector<unsigned char> b = pattern(200);
  for (size_t chunk : {1u, 5u, 31u, 32u, 33u, 64u}) {
    osmi::format::Xxh64 h(0);
    for (size_t i = 0; i < b.size(); i += chunk) h.update(b.data() + i, std::min(chunk, b.size() - i));
    EXPECT_EQ(h.digest(), one_shot(b)) << "chunk " << chunk;
  }
}

TEST(Xxh64, ContainerChecksumReadsChecksumFieldAsZero) {
  std::vector<unsigned char> b = pattern(150);
  const uint64_t before = osmi::format::container_checksum(b.data(), b.size());
  for (size_t i = 56; i < 64; ++i) b[i] ^= 0xff;
  EXPECT_EQ(osmi::format::container_checksum(b.data(), b.size()), before);
  b[10] ^= 1;
  EXPECT_NE(osmi::format::container_checksum(b.data(), b.size()), before);
  for (size_t i = 56; i < 64; ++i) b[i] = 0;
  b[10] ^= 1;
  EXPECT_EQ(one_shot(b), before);
}

}  // namespace
