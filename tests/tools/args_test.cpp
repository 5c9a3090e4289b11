#include "cli/args.h"

#include <gtest/gtest.h>

using osmi::cli::ArgError;
using osmi::cli::Args;
using osmi::cli::parse_triple;

TEST(Args, ParsesValuesSwitchesAndRanges) {
  Args a({"--reg", "0.5", "--json", "--max-iters=20", "pos"}, {"--reg", "--max-iters"}, {"--json"});
  EXPECT_TRUE(a.has("--json"));
  EXPECT_EQ(a.number("--reg", 1, 0, 1), 0.5);
  EXPECT_EQ(a.integer("--max-iters", 1, 1, 100), 20);
  EXPECT_EQ(a.integer("--absent", 7, 1, 100), 7);
  EXPECT_EQ(a.positional(), (std::vector<std::string>{"pos"}));
}

TEST(Args, RejectsBadInput) {
  EXPECT_THROW(Args({"--nope"}, {"--reg"}, {}), ArgError);
  EXPECT_THROW(Args({"--reg"}, {"--reg"}, {}), ArgError);
  EXPECT_THROW(Args({"--reg", "1", "--reg", "2"}, {"--reg"}, {}), ArgError);
  EXPECT_THROW(Args({"--json=1"}, {}, {"--json"}), ArgError);
  Args a({"--reg", "1e999", "--n", "3x", "--m", "-5", "--s", "inf"}, {"--reg", "--n", "--m", "--s"}, {});
  EXPECT_THROW(a.number("--reg", 0, 0, 1), ArgError);
  EXPECT_THROW(a.integer("--n", 0, 0, 10), ArgError);
  EXPECT_THROW(a.integer("--m", 0, 0, 10), ArgError);
  EXPECT_THROW(a.number("--s", 0, -1e300, 1e300), ArgError);
  EXPECT_THROW(a.str("--missing"), ArgError);
  // Only plain decimals: no leading blank (strtod/strtol skip it), no hex (strtod reads 0x10 as 16).
  Args b({"--x", "0x10", "--y", " 2", "--z", "0X1p3", "--w", "\t1"}, {"--x", "--y", "--z", "--w"}, {});
  EXPECT_THROW(b.number("--x", 0, 0, 100), ArgError);
  EXPECT_THROW(b.integer("--y", 0, 0, 10), ArgError);
  EXPECT_THROW(b.number("--y", 0, 0, 10), ArgError);
  EXPECT_THROW(b.number("--z", 0, 0, 100), ArgError);
  EXPECT_THROW(b.integer("--w", 0, 0, 10), ArgError);
  try {
    a.integer("--m", 0, 0, 10);
  } catch (const ArgError& e) {
    EXPECT_STREQ(e.what(), "--m: -5 is out of range [0, 10]");
  }
}

TEST(Args, CameraTriple) {
  EXPECT_EQ(parse_triple("--camera", "1,-2.5,3e1"), (std::vector<double>{1, -2.5, 30}));
  EXPECT_EQ(parse_triple("--camera", "1, -2.5 ,3e1 "), (std::vector<double>{1, -2.5, 30}));  // blanks around numbers
  for (const char* bad : {"1,2", "1,2,3,4", "a,b,c", "1,,3", "", "1,2,nan", "1, ,3", "0x1,2,3", "1 2,3,4"})
    EXPECT_THROW(parse_triple("--camera", bad), ArgError) << bad;
}
