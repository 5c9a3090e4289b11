#include "osmi/kernels/dispatch.h"

#include <atomic>
#include <cstdio>
#include <cstdlib>
#include <cstring>

#if defined(__x86_64__) || defined(__i386__)
#include <cpuid.h>
#define OSMI_X86 1
#elif defined(__aarch64__) || defined(__arm__)
#include <sys/auxv.h>
#if defined(__aarch64__)
#include <asm/hwcap.h>
#endif
#define OSMI_ARM 1
#endif

namespace osmi::kernels {
namespace {

#if OSMI_X86
uint64_t xgetbv0() {
  uint32_t eax, edx;
  __asm__ volatile("xgetbv" : "=a"(eax), "=d"(edx) : "c"(0));
  return (uint64_t(edx) << 32) | eax;
}
#endif

CpuFeatures detect() {
  CpuFeatures f;
#if OSMI_X86
  unsigned a, b, c, d;
  if (!__get_cpuid(1, &a, &b, &c, &d)) return f;
  const bool osxsave = c & (1u << 27), avx = c & (1u << 28);
  const bool fma = c & (1u << 12), f16c = c & (1u << 29);
  if (!osxsave || !avx) return f;
  const uint64_t xcr0 = xgetbv0();
  const bool ymm_os = (xcr0 & 0x6) == 0x6;            // SSE + AVX state
  const bool zmm_os = (xcr0 & 0xe6) == 0xe6;          // + opmask, ZMM_Hi256, Hi16_ZMM
  const bool amx_os = (xcr0 & (3ull << 17)) == (3ull << 17);  // XTILECFG + XTILEDATA
  if (!ymm_os) return f;
  f.fma = fma;
  f.f16c = f16c;
  if (__get_cpuid_max(0, nullptr) >= 7) {
    __cpuid_count(7, 0, a, b, c, d);
    f.avx2 = b & (1u << 5);
    if (zmm_os) {
      f.avx512f = b & (1u << 16);
      f.avx512dq = b & (1u << 17);
      f.avx512bw = b & (1u << 30);
      f.avx512vl = b & (1u << 31);
      f.avx512vnni = c & (1u << 11);
    }
    f.amx_tile = amx_os && (d & (1u << 24));
    unsigned a1, b1, c1, d1;
    __cpuid_count(7, 1, a1, b1, c1, d1);
    f.avx512bf16 = zmm_os && (a1 & (1u << 5));
  }
#elif OSMI_ARM
#if defined(__aarch64__)
  const unsigned long hw = getauxval(AT_HWCAP);
  f.neon = hw & HWCAP_ASIMD;
  f.asimddp = hw & HWCAP_ASIMDDP;
  f.fphp = (hw & HWCAP_FPHP) && (hw & HWCAP_ASIMDHP);
  f.asimdfhm = hw & HWCAP_ASIMDFHM;
#else
  const unsigned long hw = getauxval(AT_HWCAP);
  f.neon = hw & (1ul << 12);  // HWCAP_NEON on 32-bit ARM
#endif
#endif
  return f;
}

Isa detect_best(const CpuFeatures& f) {
  if (f.avx512f && f.avx512bw && f.avx512vl && f.avx512dq && f.fma) return Isa::Avx512;
  if (f.avx2 && f.fma) return Isa::Avx2;
  if (f.neon) return Isa::Neon;
  return Isa::Scalar;
}

int rank(Isa i) { return i == Isa::Scalar ? 0 : 1 + (i == Isa::Avx512); }

std::atomic<int> g_active{-1};

Isa initial_isa() {
  Isa best = best_isa();
  if (const char* env = std::getenv("OSMI_ISA"); env && *env) {
    Isa want;
    if (!parse_isa(env, &want)) {
      std::fprintf(stderr, "osmi: ignoring OSMI_ISA=%s (expected scalar, avx2, avx512 or neon)\n", env);
    } else if (!isa_supported(want)) {
      std::fprintf(stderr, "osmi: ignoring OSMI_ISA=%s: this CPU supports at most %s\n", env, isa_name(best));
    } else {
      return want;
    }
  }
  return best;
}

unsigned detect_arm_features(const CpuFeatures& f) {
  if (!f.neon) return 0;
  return (f.asimddp ? kArmDotProd : 0u) | (f.fphp ? kArmFp16 : 0u) |
         (f.asimdfhm && f.fphp ? kArmFhm : 0u);
}

std::atomic<int> g_arm_allowed{-1};

unsigned initial_arm_features() {
  const unsigned det = arm_features_detected();
  if (const char* env = std::getenv("OSMI_ARM_FEATURES"); env && *env) {
    unsigned want;
    char have[32];
    format_arm_features(det, have, sizeof have);
    if (!parse_arm_features(env, &want)) {
      std::fprintf(stderr, "osmi: ignoring OSMI_ARM_FEATURES=%s (expected none, all or a comma list of dotprod, fp16, fhm)\n", env);
    } else if (want == kArmAllFeatures) {
      return det;  // "all" means whatever this CPU has
    } else if (want & ~det) {
      std::fprintf(stderr, "osmi: ignoring OSMI_ARM_FEATURES=%s: this CPU reports only %s\n", env, have);
    } else {
      return want;
    }
  }
  return det;
}

}  // namespace

const CpuFeatures& cpu_features() {
  static const CpuFeatures f = detect();
  return f;
}

Isa best_isa() {
  static const Isa b = detect_best(cpu_features());
  return b;
}

bool isa_supported(Isa isa) {
  const Isa best = best_isa();
  if (isa == Isa::Scalar) return true;
  if (isa == Isa::Neon) return best == Isa::Neon;
  if (best == Isa::Neon) return false;
  return rank(isa) <= rank(best);
}

Isa active_isa() {
  int v = g_active.load(std::memory_order_acquire);
  if (v < 0) {
    int init = static_cast<int>(initial_isa());
    g_active.compare_exchange_strong(v, init, std::memory_order_acq_rel);
    v = g_active.load(std::memory_order_acquire);
  }
  return static_cast<Isa>(v);
}

bool set_isa(Isa isa) {
  if (!isa_supported(isa)) return false;
  g_active.store(static_cast<int>(isa), std::memory_order_release);
  return true;
}

unsigned arm_features_detected() {
  static const unsigned d = detect_arm_features(cpu_features());
  return d;
}

unsigned arm_features_active() {
  if (active_isa() != Isa::Neon) return 0;
  int v = g_arm_allowed.load(std::memory_order_acquire);
  if (v < 0) {
    int init = static_cast<int>(initial_arm_features());
    g_arm_allowed.compare_exchange_strong(v, init, std::memory_order_acq_rel);
    v = g_arm_allowed.load(std::memory_order_acquire);
  }
  return static_cast<unsigned>(v);
}

bool set_arm_features(unsigned mask) {
  if (mask & ~arm_features_detected()) return false;
  g_arm_allowed.store(static_cast<int>(mask), std::memory_order_release);
  return true;
}

bool parse_arm_features(const char* text, unsigned* out) {
  if (!text || !*text) return false;
  if (!std::strcmp(text, "none")) { *out = 0; return true; }
  if (!std::strcmp(text, "all")) { *out = kArmAllFeatures; return true; }
  unsigned mask = 0;
  const char* p = text;
  for (;;) {
    const char* end = std::strchr(p, ',');
    const size_t len = end ? size_t(end - p) : std::strlen(p);
    auto is = [&](const char* w) { return std::strlen(w) == len && !std::strncmp(p, w, len); };
    if (is("dotprod")) mask |= kArmDotProd;
    else if (is("fp16")) mask |= kArmFp16;
    else if (is("fhm")) mask |= kArmFhm;
    else return false;
    if (!end) break;
    p = end + 1;
  }
  *out = mask;
  return true;
}

void format_arm_features(unsigned mask, char* buf, unsigned size) {
  if (!buf || size == 0) return;
  buf[0] = '\0';
  if (!(mask & kArmAllFeatures)) {
    std::snprintf(buf, size, "none");
    return;
  }
  std::snprintf(buf, size, "%s%s%s%s%s", (mask & kArmDotProd) ? "dotprod" : "",
                (mask & kArmDotProd) && (mask & (kArmFp16 | kArmFhm)) ? "," : "",
                (mask & kArmFp16) ? "fp16" : "", (mask & kArmFp16) && (mask & kArmFhm) ? "," : "",
                (mask & kArmFhm) ? "fhm" : "");
}

bool parse_isa(const char* name, Isa* out) {
  if (!name) return false;
  if (!std::strcmp(name, "scalar")) *out = Isa::Scalar;
  else if (!std::strcmp(name, "avx2")) *out = Isa::Avx2;
  else if (!std::strcmp(name, "avx512")) *out = Isa::Avx512;
  else if (!std::strcmp(name, "neon")) *out = Isa::Neon;
  else return false;
  return true;
}

const char* isa_name(Isa isa) {
  switch (isa) {
    case Isa::Scalar: return "scalar";
    case Isa::Avx2: return "avx2";
    case Isa::Avx512: return "avx512";
    case Isa::Neon: return "neon";
  }
  return "?";
}

}  // namespace osmi::kernels
