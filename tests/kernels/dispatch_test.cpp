#include "osmi/kernels/dispatch.h"

#include <gtest/gtest.h>

using namespace osmi::kernels;

TEST(Dispatch, DetectsAndOverrides) {
  const Isa best = best_isa();
  EXPECT_TRUE(isa_supported(Isa::Scalar));
  EXPECT_TRUE(isa_supported(best));
  // Forcing scalar is always possible and is reflected by active_isa().
  ASSERT_TRUE(set_isa(Isa::Scalar));
  EXPECT_EQ(active_isa(), Isa::Scalar);
  ASSERT_TRUE(set_isa(best));
  EXPECT_EQ(active_isa(), best);
#if defined(__x86_64__)
  EXPECT_FALSE(set_isa(Isa::Neon));
  const CpuFeatures& f = cpu_features();
  // __builtin_cpu_supports is an independent detector (it also consults XCR0 for AVX state).
  EXPECT_EQ(f.avx2, bool(__builtin_cpu_supports("avx2")));
  EXPECT_EQ(f.avx512f, bool(__builtin_cpu_supports("avx512f")));
  if (best == Isa::Avx512) {
    EXPECT_TRUE(set_isa(Isa::Avx2));
  }
#endif
  ASSERT_TRUE(set_isa(best));
}

TEST(Dispatch, ParsesNames) {
  Isa i;
  EXPECT_TRUE(parse_isa("avx2", &i));
  EXPECT_EQ(i, Isa::Avx2);
  EXPECT_FALSE(parse_isa("sse9", &i));
  EXPECT_FALSE(parse_isa(nullptr, &i));
  EXPECT_STREQ(isa_name(Isa::Avx512), "avx512");
}
