#include "io/npy.h"

#include <gtest/gtest.h>

#include <fstream>

using osmi::Status;
using osmi::io::NpyArray;
using osmi::io::parse_npy;

namespace {
std::string npy(const std::string& header, const std::string& body) {
  std::string h = header;
  while ((10 + h.size() + 1) % 64) h.push_back(' ');
  h.push_back('\n');
  std::string s = "\x93NUMPY\x01";
  s.push_back('\0');
  s.push_back(char(h.size() & 0xff));
  s.push_back(char(h.size() >> 8));
  return s + h + body;
}
std::string floats(std::initializer_list<float> v) {
  return std::string(reinterpret_cast<const char*>(std::data(v)), v.size() * 4);
}
}  // namespace

TEST(Npy, ParsesFloat32AndFloat64) {
  NpyArray a;
  ASSERT_TRUE(parse_npy(npy("{'descr': '<f4', 'fortran_order': False, 'shape': (2, 2), }", floats({1, 2, 3, 4})), "t", &a).ok());
  EXPECT_EQ(a.shape, (std::vector<int64_t>{2, 2}));
  EXPECT_EQ(a.data, (std::vector<double>{1, 2, 3, 4}));
  EXPECT_TRUE(a.was_float32);
  double d[2] = {0.1, -7.5};
  ASSERT_TRUE(parse_npy(npy("{'descr': '<f8', 'fortran_order': False, 'shape': (2,), }",
                            std::string(reinterpret_cast<const char*>(d), 16)), "t", &a).ok());
  EXPECT_EQ(a.shape, (std::vector<int64_t>{2}));
  EXPECT_EQ(a.data[0], 0.1);
  ASSERT_TRUE(parse_npy(npy("{'descr': '<f4', 'fortran_order': False, 'shape': (), }", floats({5})), "t", &a).ok());
  EXPECT_TRUE(a.shape.empty());
  EXPECT_EQ(a.data, (std::vector<double>{5}));
}

TEST(Npy, RejectsWithSpecificMessages) {
  auto err = [](const std::string& bytes) {
    NpyArray a;
    Status s = parse_npy(bytes, "f.npy", &a);
    EXPECT_FALSE(s.ok());
    return s.message();
  };
  EXPECT_NE(err("hello").find("bad magic"), std::string::npos);
  EXPECT_NE(err(npy("{'descr': '>f4', 'fortran_order': False, 'shape': (1,), }", floats({1}))).find("'>f4'"), std::string::npos);
  EXPECT_NE(err(npy("{'descr': '<i8', 'fortran_order': False, 'shape': (1,), }", std::string(8, '\0'))).find("'<i8'"), std::string::npos);
  EXPECT_NE(err(npy("{'descr': '<f4', 'fortran_order': True, 'shape': (1,), }", floats({1}))).find("Fortran"), std::string::npos);
  EXPECT_NE(err(npy("{'descr': '<f4', 'fortran_order': False, 'shape': (3,), }", floats({1}))).find("needs 12"), std::string::npos);
  EXPECT_NE(err(npy("{'descr': '<f4', 'fortran_order': False, 'shape': (a,), }", floats({1}))).find("malformed shape"), std::string::npos);
  EXPECT_NE(err(npy("{'descr': '<f4', 'shape': (1,), }", floats({1}))).find("lacks"), std::string::npos);
  EXPECT_NE(err(npy("{'descr': '<f4', 'fortran_order': False, 'shape': (99999999999, 99999999999, 99999999999), }", "")).find("too large"), std::string::npos);
  std::string v2 = npy("{'descr': '<f4', 'fortran_order': False, 'shape': (1,), }", floats({1}));
  v2[6] = 2;
  EXPECT_NE(err(v2).find("version 2.0"), std::string::npos);
  // Every truncation of a valid file is refused.
  std::string ok = npy("{'descr': '<f4', 'fortran_order': False, 'shape': (3,), }", floats({1, 2, 3}));
  for (size_t n = 0; n < ok.size(); ++n) {
    NpyArray a;
    EXPECT_FALSE(parse_npy(ok.substr(0, n), "f.npy", &a).ok()) << n;
  }
}

TEST(Npy, WriteReadRoundTrip) {
  std::string p = ::testing::TempDir() + "/osmi_npy_rt.npy";
  ASSERT_TRUE(osmi::io::write_npy(p, {3, 2}, {1, 2, 3, 4, 5, 6.5}, true).ok());
  NpyArray a;
  ASSERT_TRUE(osmi::io::read_npy(p, &a).ok());
  EXPECT_EQ(a.shape, (std::vector<int64_t>{3, 2}));
  EXPECT_EQ(a.data.back(), 6.5);
  ASSERT_TRUE(osmi::io::write_npy(p, {4}, {1, 2, 3, 4}, false).ok());
  ASSERT_TRUE(osmi::io::read_npy(p, &a).ok());
  EXPECT_EQ(a.shape, (std::vector<int64_t>{4}));
  EXPECT_FALSE(a.was_float32);
}
