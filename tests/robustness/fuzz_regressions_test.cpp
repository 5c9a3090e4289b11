// Inputs the fuzzers (scripts/fuzz.sh) found, kept as regression tests with their reproducers in
// tests/robustness/fuzz_regressions/. Each must now fail cleanly with its exact message.
#include <gtest/gtest.h>

#include <string>

#include "io/ply.h"

namespace {

const std::string kDir = OSMI_ROBUSTNESS_DIR "/fuzz_regressions/";

// fuzz_ply, out-of-memory: an ASCII header declaring 222,222,222 vertices in a 220-byte file made
// the reader allocate 2.7 GB of coordinates before reading the first record.
TEST(FuzzRegressions, PlyHugeVertexCountIsRefusedBeforeAllocating) {
  const std::string path = kDir + "ply_oom_huge_vertex_count.ply";
  const double cam[3] = {0.1, 0.2, 0.3};  // the fuzz target's call
  osmi::io::PlyNearest near;
  const osmi::Status s = osmi::io::read_ply_nearest(path, cam, 3, 2, &near);
  ASSERT_FALSE(s.ok());
  EXPECT_EQ(s.message(), path + ": header declares 222222222 vertices, more than the 22 bytes after the "
                                "header can hold (truncated?)");
}

// fuzz_ply, timeout: a binary header declaring an element twice, the first time with 5.5e13
// records and no properties. A record without properties takes no bytes, so the reader looped
// over 5.5e13 empty records.
TEST(FuzzRegressions, PlyDuplicateElementIsRefused) {
  const std::string path = kDir + "ply_timeout_duplicate_vertex_element.ply";
  const double cam[3] = {0.1, 0.2, 0.3};
  osmi::io::PlyNearest near;
  const osmi::Status s = osmi::io::read_ply_nearest(path, cam, 3, 2, &near);
  ASSERT_FALSE(s.ok());
  EXPECT_EQ(s.message(), path + ": element 'vertex' is declared twice");
}

// The same hang without the duplicate: an element with a huge count and no properties.
TEST(FuzzRegressions, PlyElementWithoutPropertiesIsRefused) {
  const std::string path = kDir + "ply_timeout_empty_element.ply";
  const double cam[3] = {0.1, 0.2, 0.3};
  osmi::io::PlyNearest near;
  const osmi::Status s = osmi::io::read_ply_nearest(path, cam, 3, 2, &near);
  ASSERT_FALSE(s.ok());
  EXPECT_EQ(s.message(), path + ": element 'face' has no properties");
}

}  // namespace
