#include "osmi/kernels/dispatch.h"

#include <gtest/gtest.h>

#include <cstdio>
#include <cstdlib>

using namespace osmi::kernels;

TEST(Dispatch, DetectsAndOverrides) {
  const Isa best = best_isa();
  const Isa prev = active_isa();  // an OSMI_ISA override stays in force for later tests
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
  ASSERT_TRUE(set_isa(prev));
}

TEST(Dispatch, ParsesNames) {
  Isa i;
  EXPECT_TRUE(parse_isa("avx2", &i));
  EXPECT_EQ(i, Isa::Avx2);
  EXPECT_FALSE(parse_isa("sse9", &i));
  EXPECT_FALSE(parse_isa(nullptr, &i));
  EXPECT_STREQ(isa_name(Isa::Avx512), "avx512");
}

TEST(Dispatch, ArmFeatureOverride) {
  const unsigned det = arm_features_detected();
  const Isa prev = active_isa();
  const unsigned prev_arm = arm_features_active();
#if !defined(__aarch64__)
  EXPECT_EQ(det, 0u);  // the extensions are aarch64-only
#endif
  // A feature the CPU lacks is refused; every subset of the detected set is accepted.
  if (det != kArmAllFeatures) {
    EXPECT_FALSE(set_arm_features(kArmAllFeatures));
  }
  for (unsigned m = 0; m <= kArmAllFeatures; ++m) EXPECT_EQ(set_arm_features(m), (m & ~det) == 0u) << m;
  // The extensions sit on top of NEON: with the scalar ISA none is active.
  ASSERT_TRUE(set_arm_features(det));
  ASSERT_TRUE(set_isa(Isa::Scalar));
  EXPECT_EQ(arm_features_active(), 0u);
  ASSERT_TRUE(set_isa(best_isa()));
  EXPECT_EQ(arm_features_active(), best_isa() == Isa::Neon ? det : 0u);
  set_isa(prev);
  set_arm_features(prev_arm);
}

TEST(Dispatch, ParsesArmFeatures) {
  unsigned m = 99;
  EXPECT_TRUE(parse_arm_features("none", &m));
  EXPECT_EQ(m, 0u);
  EXPECT_TRUE(parse_arm_features("fhm,dotprod", &m));
  EXPECT_EQ(m, unsigned(kArmDotProd | kArmFhm));
  EXPECT_TRUE(parse_arm_features("all", &m));
  EXPECT_EQ(m, kArmAllFeatures);
  EXPECT_FALSE(parse_arm_features("dotprod,", &m));
  EXPECT_FALSE(parse_arm_features("sve", &m));
  EXPECT_FALSE(parse_arm_features("", &m));
  char buf[32];
  format_arm_features(kArmDotProd | kArmFp16, buf, sizeof buf);
  EXPECT_STREQ(buf, "dotprod,fp16");
  format_arm_features(0, buf, sizeof buf);
  EXPECT_STREQ(buf, "none");
  format_arm_features(kArmAllFeatures, buf, sizeof buf);
  EXPECT_STREQ(buf, "dotprod,fp16,fhm");
}

// scripts/test_cpu_variants.sh runs this under several qemu -cpu models and states what each
// must report: OSMI_EXPECT_ISA (best_isa name) and OSMI_EXPECT_ARM_FEATURES (detected
// extensions, format_arm_features spelling), and optionally OSMI_EXPECT_ACTIVE_ARM_FEATURES
// (after an OSMI_ARM_FEATURES override). So a wrong detection or a wrong fallback fails here.
TEST(Dispatch, MatchesExpectedCpu) {
  const char* want_isa = std::getenv("OSMI_EXPECT_ISA");
  const char* want_arm = std::getenv("OSMI_EXPECT_ARM_FEATURES");
  if (!want_isa && !want_arm) GTEST_SKIP() << "set by scripts/test_cpu_variants.sh only";
  char buf[32];
  format_arm_features(arm_features_detected(), buf, sizeof buf);
  std::printf("cpu: best_isa=%s arm_features=%s active=%s\n", isa_name(best_isa()), buf,
              isa_name(active_isa()));
  if (want_isa) {
    EXPECT_STREQ(isa_name(best_isa()), want_isa);
  }
  if (want_arm) {
    EXPECT_STREQ(buf, want_arm);
  }
  if (const char* want_active = std::getenv("OSMI_EXPECT_ACTIVE_ARM_FEATURES")) {
    format_arm_features(arm_features_active(), buf, sizeof buf);
    EXPECT_STREQ(buf, want_active);
  }
}
