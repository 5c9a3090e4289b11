// PLY reading and nearest-point selection (spec §2 row 5) against a brute-force reference:
// sort all points by (squared distance in double, index) and take the first k.
#include "io/ply.h"

#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <fstream>
#include <numeric>
#include <random>
#include <sstream>

#include "osmi/kernels/select_nearest.h"

using osmi::io::PlyNearest;
using osmi::io::read_ply_nearest;

namespace {

std::vector<uint32_t> brute_force(const std::vector<float>& xyz, const double cam[3], size_t k) {
  const size_t n = xyz.size() / 3;
  std::vector<uint32_t> idx(n);
  std::iota(idx.begin(), idx.end(), 0u);
  auto d2 = [&](uint32_t i) {
    double s = 0;
    for (int a = 0; a < 3; ++a) s += (double(xyz[3 * i + a]) - cam[a]) * (double(xyz[3 * i + a]) - cam[a]);
    return s;
  };
  std::stable_sort(idx.begin(), idx.end(), [&](uint32_t a, uint32_t b) { return d2(a) < d2(b); });
  idx.resize(k);
  return idx;
}

struct Cloud {
  std::vector<float> xyz, feats;
  size_t d;
};

Cloud random_cloud(size_t n, size_t d, unsigned seed, bool quantised) {
  std::mt19937 g(seed);
  std::uniform_real_distribution<float> u(-2, 2);
  Cloud c{std::vector<float>(3 * n), std::vector<float>(n * d), d};
  for (auto& v : c.xyz) v = quantised ? std::round(u(g)) : u(g);  // quantised: many exact ties
  for (auto& v : c.feats) v = u(g);
  return c;
}

std::string write_ply(const Cloud& c, bool binary, bool with_faces_first) {
  const size_t n = c.xyz.size() / 3;
  std::ostringstream h;
  h << "ply\nformat " << (binary ? "binary_little_endian" : "ascii") << " 1.0\ncomment osmi test\n";
  if (with_faces_first) h << "element face 2\nproperty list uchar int vertex_indices\n";
  h << "element vertex " << n << "\nproperty float x\nproperty double y\nproperty float z\nproperty uchar red\n";
  for (size_t j = 0; j < c.d; ++j) h << "property float f" << j << "\n";
  h << "end_header\n";
  std::string s = h.str();
  auto put = [&](const void* p, size_t len) { s.append(static_cast<const char*>(p), len); };
  if (with_faces_first) {
    if (binary) {
      for (int f = 0; f < 2; ++f) {
        uint8_t cnt = 3;
        put(&cnt, 1);
        for (int i = 0; i < 3; ++i) put(&i, 4);
      }
    } else {
      s += "3 0 1 2\n3 1 2 3\n";
    }
  }
  for (size_t i = 0; i < n; ++i) {
    if (binary) {
      double y = c.xyz[3 * i + 1];
      uint8_t red = 7;
      put(&c.xyz[3 * i], 4);
      put(&y, 8);
      put(&c.xyz[3 * i + 2], 4);
      put(&red, 1);
      put(&c.feats[i * c.d], 4 * c.d);
    } else {
      std::ostringstream l;
      l.precision(9);
      l << c.xyz[3 * i] << ' ' << c.xyz[3 * i + 1] << ' ' << c.xyz[3 * i + 2] << " 7";
      for (size_t j = 0; j < c.d; ++j) l << ' ' << c.feats[i * c.d + j];
      s += l.str() + "\n";
    }
  }
  std::string path = ::testing::TempDir() + "/osmi_ply_" + std::to_string(std::hash<std::string>()(s)) + ".ply";
  std::ofstream(path, std::ios::binary).write(s.data(), static_cast<std::streamsize>(s.size()));
  return path;
}

}  // namespace

TEST(SelectNearest, MatchesBruteForceIncludingTies) {
  for (unsigned seed = 0; seed < 20; ++seed) {
    for (bool quantised : {false, true}) {
      Cloud c = random_cloud(500 + seed * 37, 0, seed, quantised);
      const double cam[3] = {0.25 * seed - 2, 0.5, quantised ? 0.0 : -0.3};
      for (size_t k : {size_t(1), size_t(10), size_t(100)}) {
        std::vector<uint32_t> got(k);
        osmi::kernels::select_nearest(c.xyz.data(), c.xyz.size() / 3, 3, cam, k, got.data());
        EXPECT_EQ(got, brute_force(c.xyz, cam, k)) << "seed " << seed << " k " << k << " quantised " << quantised;
      }
    }
  }
}

TEST(Ply, AsciiAndBinaryGiveTheNearestFeatures) {
  for (bool binary : {false, true}) {
    for (bool faces : {false, true}) {
      Cloud c = random_cloud(300, 8, binary * 2 + faces, /*quantised=*/true);
      const std::string path = write_ply(c, binary, faces);
      const double cam[3] = {0.1, -0.2, 0.3};
      PlyNearest near;
      osmi::Status s = read_ply_nearest(path, cam, 10, 8, &near);
      ASSERT_TRUE(s.ok()) << s.message();
      EXPECT_EQ(near.num_points, 300u);
      std::vector<uint32_t> want = brute_force(c.xyz, cam, 10);
      EXPECT_EQ(near.indices, want);
      for (size_t i = 0; i < 10; ++i)
        for (size_t j = 0; j < 8; ++j)
          EXPECT_FLOAT_EQ(near.features[i * 8 + j], c.feats[want[i] * 8 + j]) << binary << faces;
    }
  }
}

// A map-frame cloud stored as double: points 1 mm apart near x = 1e5 m, where a float's step is
// 7.8 mm. Rounded to float they would merge into ties won by lower indices; the spec's distance
// picks the points truly nearest the camera, which sits past the last one.
TEST(Ply, DoubleCoordinatesAreSelectedWithoutFloatRounding) {
  const size_t n = 40, k = 10, d = 2;
  std::vector<double> xyz(3 * n);
  for (size_t i = 0; i < n; ++i) xyz[3 * i] = 100000.0 + 1e-3 * double(i), xyz[3 * i + 1] = 0.5, xyz[3 * i + 2] = -0.25;
  const double cam[3] = {100000.0 + 1e-3 * double(n) + 0.01, 0.5, -0.25};
  std::vector<uint32_t> want(k);
  for (size_t i = 0; i < k; ++i) want[i] = static_cast<uint32_t>(n - 1 - i);  // nearest first
  std::vector<uint32_t> got(k);
  osmi::kernels::select_nearest(xyz.data(), n, 3, cam, k, got.data());
  EXPECT_EQ(got, want);
  std::vector<float> rounded(xyz.begin(), xyz.end());  // what a float reader would have selected
  osmi::kernels::select_nearest(rounded.data(), n, 3, cam, k, got.data());
  EXPECT_NE(got, want) << "the case must tell the two apart";

  for (bool binary : {false, true}) {
    std::ostringstream h;
    h << "ply\nformat " << (binary ? "binary_little_endian" : "ascii") << " 1.0\nelement vertex " << n
      << "\nproperty double x\nproperty double y\nproperty double z\nproperty float f0\nproperty float f1\nend_header\n";
    std::string body = h.str();
    for (size_t i = 0; i < n; ++i) {
      const float f[2] = {float(i), -float(i)};
      if (binary) {
        body.append(reinterpret_cast<const char*>(&xyz[3 * i]), 24);
        body.append(reinterpret_cast<const char*>(f), 8);
      } else {
        std::ostringstream l;
        l.precision(17);
        l << xyz[3 * i] << ' ' << xyz[3 * i + 1] << ' ' << xyz[3 * i + 2] << ' ' << f[0] << ' ' << f[1] << "\n";
        body += l.str();
      }
    }
    const std::string path = ::testing::TempDir() + "/osmi_ply_double_" + std::to_string(binary) + ".ply";
    std::ofstream(path, std::ios::binary).write(body.data(), static_cast<std::streamsize>(body.size()));
    PlyNearest near;
    osmi::Status st = read_ply_nearest(path, cam, k, d, &near);
    ASSERT_TRUE(st.ok()) << st.message();
    EXPECT_EQ(near.indices, want) << "binary " << binary;
    for (size_t i = 0; i < k; ++i) EXPECT_EQ(near.features[i * d], float(want[i])) << "binary " << binary;
  }
}

TEST(Ply, RejectsBadClouds) {
  auto err = [](const std::string& text, size_t k = 10, size_t d = 2) {
    std::string path = ::testing::TempDir() + "/osmi_bad.ply";
    std::ofstream(path, std::ios::binary) << text;
    const double cam[3] = {0, 0, 0};
    PlyNearest near;
    osmi::Status s = read_ply_nearest(path, cam, k, d, &near);
    EXPECT_FALSE(s.ok());
    EXPECT_EQ(s.message().find('\n'), std::string::npos);
    return s.message();
  };
  const std::string hdr = "ply\nformat ascii 1.0\nelement vertex 3\nproperty float x\nproperty float y\nproperty float z\n"
                          "property float f0\nproperty float f1\nend_header\n";
  EXPECT_NE(err(hdr + "0 0 0 1 1\n1 1 1 1 1\n2 2 2 2 2\n").find("cloud has 3 points, the model needs N_near = 10"), std::string::npos);
  EXPECT_NE(err(hdr + "0 0 0 1 1\nnan 1 1 1 1\n2 2 2 2 2\n", 2).find("vertex 1 has a non-finite coordinate"), std::string::npos);
  EXPECT_NE(err(hdr + "0 0 0 1 1\n1 1 1 1 1\n2 2 2 2 2\n", 2, 3).find("no feature property 'f2'"), std::string::npos);
  EXPECT_NE(err(hdr + "0 0 0 1 1\n1 1 1 1 1\n", 2).find("file ends inside element 'vertex'"), std::string::npos);
  EXPECT_NE(err(hdr + "0 0 0 1 inf\n1 1 1 1 1\n2 2 2 2 2\n", 2).find("feature f1 is not finite"), std::string::npos);
  EXPECT_NE(err("hello world").find("not a PLY file"), std::string::npos);
  EXPECT_NE(err("").find("empty file"), std::string::npos);
  EXPECT_NE(err("ply\nformat binary_big_endian 1.0\nelement vertex 1\nproperty float x\nend_header\n").find("binary_big_endian"), std::string::npos);
  EXPECT_NE(err("ply\nformat ascii 1.0\nelement vertex 1\nproperty float x\nproperty float y\nend_header\n0 0\n").find("no 'z' property"), std::string::npos);
  std::string bin = "ply\nformat binary_little_endian 1.0\nelement vertex 20\nproperty float x\nproperty float y\n"
                    "property float z\nproperty float f0\nproperty float f1\nend_header\n" + std::string(50, '\0');
  EXPECT_NE(err(bin).find("truncated"), std::string::npos);
}
