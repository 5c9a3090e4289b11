#include "safetensors.h"

#include <gtest/gtest.h>

#include <cmath>
#include <cstdio>
#include <cstring>
#include <fstream>
#include <iterator>
#include <string>

using namespace osmi::st;
using osmi::Status;

namespace {
std::string tmp_path(const std::string& name) {
  return ::testing::TempDir() + "/osmi_st_" + name;
}
std::string read_all(const std::string& p) {
  std::ifstream f(p, std::ios::binary);
  return std::string(std::istreambuf_iterator<char>(f), {});
}
void write_all(const std::string& p, const std::string& s) {
  std::ofstream f(p, std::ios::binary);
  f.write(s.data(), static_cast<std::streamsize>(s.size()));
}
std::string raw_file(const std::string& header_json, const std::string& body) {
  uint64_t n = header_json.size();
  std::string s(reinterpret_cast<const char*>(&n), 8);
  return s + header_json + body;
}
}  // namespace

TEST(Safetensors, RoundTripF32AndMetadata) {
  std::map<std::string, TensorOut> t;
  t["a.weight"] = make_f32({2, 3}, {1, 2, 3, 4, 5, 6});
  t["b"] = make_f32({1}, {-0.5f});
  std::string p = tmp_path("rt.safetensors");
  ASSERT_TRUE(write_file(p, t, {{"config", "{\"H\":64}"}}).ok());
  File f;
  Status s = File::open(p, &f);
  ASSERT_TRUE(s.ok()) << s.message();
  ASSERT_EQ(f.tensors().size(), 2u);
  const TensorView* a = f.find("a.weight");
  ASSERT_NE(a, nullptr);
  EXPECT_EQ(a->shape, (std::vector<int64_t>{2, 3}));
  EXPECT_EQ(to_f32(*a), (std::vector<float>{1, 2, 3, 4, 5, 6}));
  EXPECT_EQ(to_f64(*f.find("b")), (std::vector<double>{-0.5}));
  EXPECT_EQ(f.metadata().at("config"), "{\"H\":64}");
  // The header is space-padded to a multiple of 8 (spec §6.3).
  std::string bytes = read_all(p);
  uint64_t n;
  std::memcpy(&n, bytes.data(), 8);
  EXPECT_EQ(n % 8, 0u);
}

TEST(Safetensors, HalfAndBfloatConversion) {
  // IEEE half: 1.0, -2.0, 65504 (max), smallest subnormal 2^-24, smallest normal 2^-14, inf.
  const uint16_t h[] = {0x3C00, 0xC000, 0x7BFF, 0x0001, 0x0400, 0x7C00, 0x0000, 0x8000};
  const float want[] = {1.0f, -2.0f, 65504.0f, 5.9604644775390625e-08f, 6.103515625e-05f,
                        INFINITY, 0.0f, -0.0f};
  for (int i = 0; i < 8; ++i) EXPECT_EQ(f16_to_f32(h[i]), want[i]) << i;
  EXPECT_TRUE(std::signbit(f16_to_f32(0x8000)));
  EXPECT_EQ(bf16_to_f32(0x3F80), 1.0f);
  EXPECT_EQ(bf16_to_f32(0xC0A0), -5.0f);
}

TEST(Safetensors, RejectsTruncatedAndGarbled) {
  std::map<std::string, TensorOut> t;
  t["x"] = make_f32({4}, {1, 2, 3, 4});
  std::string p = tmp_path("trunc.safetensors");
  ASSERT_TRUE(write_file(p, t, {}).ok());
  std::string full = read_all(p);
  for (size_t len = 0; len < full.size(); ++len) {
    std::string q = tmp_path("trunc_cut.safetensors");
    write_all(q, full.substr(0, len));
    File f;
    Status s = File::open(q, &f);
    EXPECT_FALSE(s.ok()) << "accepted a file cut at " << len;
    EXPECT_EQ(s.message().find('\n'), std::string::npos);
  }
}

TEST(Safetensors, SpecificMessages) {
  auto expect_error = [](const std::string& bytes, const std::string& needle) {
    std::string q = tmp_path("msg.safetensors");
    write_all(q, bytes);
    File f;
    Status s = File::open(q, &f);
    ASSERT_FALSE(s.ok());
    EXPECT_NE(s.message().find(needle), std::string::npos) << s.message();
  };
  std::string huge(8, '\xff');
  expect_error(huge + "{}", "runs past the end");
  expect_error(raw_file("{not json}", ""), "not valid JSON");
  expect_error(raw_file(R"({"x":{"dtype":"Q8","shape":[1],"data_offsets":[0,1]}})", "a"), "unknown dtype Q8");
  expect_error(raw_file(R"({"x":{"dtype":"F32","shape":[2],"data_offsets":[0,4]}})", "abcd"), "needs 8");
  expect_error(raw_file(R"({"x":{"dtype":"F32","shape":[1],"data_offsets":[0,8]}})", "abcd"), "outside");
  expect_error(raw_file(R"({"x":{"dtype":"F32","shape":[-1],"data_offsets":[0,4]}})", "abcd"), "negative");
  expect_error(raw_file(R"({"x":{"dtype":"F32","shape":[1],"data_offsets":[0,4]},)"
                        R"("y":{"dtype":"F32","shape":[1],"data_offsets":[2,6]}})", "abcdefgh"),
               "overlap");
  expect_error(raw_file(R"({"__metadata__":{"config":5}})", ""), "not a string");
  expect_error(raw_file(R"({"x":{"dtype":"F32","shape":[4294967296,4294967296,16],"data_offsets":[0,4]}})", "abcd"),
               "overflows");
}
