// Runtime CPU dispatch. Features are detected once (x86: CPUID + XCR0, so an ISA the OS does not
// save registers for is never chosen; aarch64: getauxval(AT_HWCAP)). The active ISA is the best
// detected one, lowered by the OSMI_ISA environment variable (scalar | avx2 | avx512 | neon) or by
// set_isa(), so every kernel path can be tested on one machine. Asking for an ISA the CPU lacks
// is refused, never silently honoured.
#pragma once

namespace osmi::kernels {

enum class Isa { Scalar = 0, Avx2 = 1, Avx512 = 2, Neon = 3 };

struct CpuFeatures {
  // x86 (each bit already requires OS support via XCR0)
  bool avx2 = false, fma = false, f16c = false;
  bool avx512f = false, avx512bw = false, avx512vl = false, avx512dq = false;
  bool avx512vnni = false, avx512bf16 = false, amx_tile = false;
  // aarch64 (fphp = scalar FPHP and vector ASIMDHP FP16 arithmetic; asimdfhm = FMLAL/FMLSL)
  bool neon = false, asimddp = false, fphp = false, asimdfhm = false;
};

const CpuFeatures& cpu_features();
// Highest ISA whose kernels this CPU can run (Avx512 needs F+BW+VL+DQ; Avx2 needs AVX2+FMA).
Isa best_isa();
// The ISA kernels use now: best_isa(), or the override if one is set.
Isa active_isa();
// Forces a lower (or equal) ISA. Returns false, changing nothing, if the CPU cannot run `isa`.
bool set_isa(Isa isa);
// Parses "scalar" | "avx2" | "avx512" | "neon"; returns false on anything else.
bool parse_isa(const char* name, Isa* out);
const char* isa_name(Isa isa);
bool isa_supported(Isa isa);

// Optional aarch64 extensions on top of Isa::Neon (bit mask). A kernel built for one of them
// (file suffix __neon_dotprod.cpp etc., compiled with that -march on that file only) is called
// only while its bit is in arm_features_active(), so a binary built for ARMv8.0 never executes
// an instruction the CPU lacks. OSMI_ARM_FEATURES (none | all | comma list of dotprod, fp16,
// fhm) or set_arm_features() lowers the set, as OSMI_ISA lowers the ISA; asking for a feature
// the CPU does not report is refused. On x86 and 32-bit ARM the detected set is empty.
enum ArmFeature : unsigned { kArmDotProd = 1u << 0, kArmFp16 = 1u << 1, kArmFhm = 1u << 2 };
inline constexpr unsigned kArmAllFeatures = kArmDotProd | kArmFp16 | kArmFhm;
unsigned arm_features_detected();
// The allowed subset of the detected features; 0 whenever active_isa() is not Isa::Neon.
unsigned arm_features_active();
// Allows exactly `mask`. Returns false, changing nothing, if it holds a feature not detected.
bool set_arm_features(unsigned mask);
// Parses "none" | "all" | "dotprod,fp16,fhm" (any subset, comma separated).
bool parse_arm_features(const char* text, unsigned* out);
// "none" or the comma list, e.g. "dotprod,fp16"; writes at most `size` bytes, NUL-terminated.
void format_arm_features(unsigned mask, char* buf, unsigned size);

}  // namespace osmi::kernels
