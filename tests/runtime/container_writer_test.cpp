// readdir on a 32-bit target (armhf, under qemu on a 64-bit host's file system) fails with
// EOVERFLOW unless it is the 64-bit-offset variant.
#define _FILE_OFFSET_BITS 64
#include "osmi/container_writer.h"

#include <gtest/gtest.h>

#include <dirent.h>
#include <sys/stat.h>
#include <unistd.h>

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

// Rewriting keeps a symlink at the path (its target is replaced) and the old file's mode, and
// leaves no temporary file behind.
TEST(ContainerWriter, RewriteFollowsASymlinkAndKeepsTheMode) {
  const std::string dir = testing::TempDir() + "/osmi_writer_link_" + std::to_string(::getpid());
  ::mkdir(dir.c_str(), 0700);
  const std::string real = dir + "/v3.osmi", link = dir + "/current.osmi";
  std::vector<uint8_t> fb(16, 1), fb2(32, 2);
  ASSERT_TRUE(osmi::write_container(real, fb.data(), fb.size(), nullptr, 0).ok());
  ASSERT_EQ(::chmod(real.c_str(), 0640), 0);
  ASSERT_EQ(::symlink("v3.osmi", link.c_str()), 0);
  ASSERT_TRUE(osmi::write_container(link, fb2.data(), fb2.size(), nullptr, 0).ok());
  struct stat st;
  ASSERT_EQ(::lstat(link.c_str(), &st), 0);
  EXPECT_TRUE(S_ISLNK(st.st_mode));
  ASSERT_EQ(::stat(real.c_str(), &st), 0);
  EXPECT_EQ(st.st_mode & 07777, 0640u);
  std::ifstream f(real, std::ios::binary);
  std::vector<uint8_t> on_disk((std::istreambuf_iterator<char>(f)), std::istreambuf_iterator<char>());
  EXPECT_EQ(on_disk, osmi::build_container(fb2.data(), fb2.size(), nullptr, 0));
  int entries = 0;
  if (DIR* d = ::opendir(dir.c_str())) {
    while (const dirent* e = ::readdir(d)) entries += e->d_name[0] != '.';
    ::closedir(d);
  }
  EXPECT_EQ(entries, 2);  // v3.osmi and the link: no leftover temporary
  std::remove(link.c_str());
  std::remove(real.c_str());
  ::rmdir(dir.c_str());
}

TEST(ContainerWriter, UnwritablePathIsIoError) {
  uint8_t fb[8] = {};
  const osmi::Status s = osmi::write_container("/nonexistent-dir/x.osmi", fb, 8, nullptr, 0);
  EXPECT_EQ(s.code(), osmi::StatusCode::kIoError);
  EXPECT_EQ(s.message().rfind("cannot write '/nonexistent-dir/x.osmi': ", 0), 0u) << s.message();
}

}  // namespace
