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
  // aarch64
  bool neon = false, asimddp = false, fphp = false;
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

}  // namespace osmi::kernels
