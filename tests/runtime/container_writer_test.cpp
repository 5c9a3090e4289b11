#include "osmi/container_writer.h"

#include <gtest/gtest.h>

#include <cstdio>
#include <cstring>
#include <fstream>
#include <iterator>

#include "osmi/format.h"

namespace {

using osmi::format::FileHeader;

TEST(ContainerWriter, HeaderPaddingAndChecksum) {
  std::vector<uint8_t> fb(100);
  for (size_t i = 0; i < fb.size(); ++i) fb[i] = static_cast<uint8_t>(i + 1);
  std::vector<uint8_t> data(130, 0xab);
  const std::vector<uint8_t> img = osmi::build_container(fb.data(), fb.size(), data.data(), data.size());

  FileHeader h;
  ASSERT_GE(img.size(), sizeof(h));
  std::memcpy(&h, img.data(), sizeof(h));
  EXPECT_EQ(std::memcmp(h.magic, osmi::format::kMagic, 8), 0);
  EXPECT_EQ(h.container_version, osmi::format::kContainerVersion);
  EXPECT_EQ(h.header_size, 64u);
  EXPECT_EQ(h.flatbuffer_offset, 64u);
  EXPECT_EQ(h.flatbuffer_size, 100u);
  EXPECT_EQ(h.data_offset, 192u);  // align_up(64 + 100, 64)
  EXPECT_EQ(h.data_size, 130u);
  EXPECT_EQ(h.file_size, 192u + 130u);
  EXPECT_EQ(img.size(), h.file_size);
  EXPECT_EQ(std::memcmp(img.data() + 64, fb.data(), fb.size()), 0);
  for (size_t i = 164; i < 192; ++i) EXPECT_EQ(img[i], 0) << "padding byte " << i;
  EXPECT_EQ(std::memcmp(img.data() + 192, data.data(), data.size()), 0);
  EXPECT_EQ(h.checksum, osmi::format::container_checksum(img.data(), img.size()));
}

TEST(ContainerWriter, FlatbufferEndingOnBoundaryNeedsNoPadding) {
  std::vector<uint8_t> fb(128, 1);
  const auto img = osmi::build_container(fb.data(), fb.size(), nullptr, 0);
  FileHeader h;
  std::memcpy(&h, img.data(), sizeof(h));
  EXPECT_EQ(h.data_offset, 192u);
  EXPECT_EQ(h.file_size, 192u);
  EXPECT_EQ(img.size(), 192u);
}

TEST(ContainerWriter, FileEqualsInMemoryImage) {
  std::vector<uint8_t> fb(77, 3), data(64, 9);
  const std::string path = testing::TempDir() + "/osmi_writer_test.osmi";
  ASSERT_TRUE(osmi::write_container(path, fb.data(), fb.size(), data.data(), data.size()).ok());
  std::ifstream f(path, std::ios::binary);
  std::vector<uint8_t> on_disk((std::istreambuf_iterator<char>(f)), std::istreambuf_iterator<char>());
  EXPECT_EQ(on_disk, osmi::build_container(fb.data(), fb.size(), data.data(), data.size()));
  std::remove(path.c_str());
}

TEST(ContainerWriter, UnwritablePathIsIoError) {
  uint8_t fb[8] = {};
  const osmi::Status s = osmi::write_container("/nonexistent-dir/x.osmi", fb, 8, nullptr, 0);
  EXPECT_EQ(s.code(), osmi::StatusCode::kIoError);
  EXPECT_NE(s.message().find("/nonexistent-dir/x.osmi"), std::string::npos) << s.message();
}

}  // namespace
