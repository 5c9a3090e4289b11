#!/usr/bin/env bash
# Runs the kernel tests of the aarch64 cross build under several qemu -cpu models, so the
# optional-extension kernels (SDOT int8 GEMM) and their fallbacks all run, and asserts which path
# the dispatcher picked on each (a wrong detection or fallback fails Dispatch.MatchesExpectedCpu
# or GemmS8Api.DefaultPathMatchesExpectedCpu). Then the armhf build's dispatch test on two armv7
# models. ctest (scripts/test.sh aarch64) already runs everything once under -cpu max; this adds
# the CPUs without the extensions.
# Usage: scripts/test_cpu_variants.sh [aarch64] [armhf]   (default: both; a preset whose build
# tree is missing is configured first). Needs g++-aarch64-linux-gnu, g++-arm-linux-gnueabihf and
# qemu-user (scripts/setup.sh --cross).
set -euo pipefail
cd "$(dirname "$0")/.."
arches=("$@")
[ ${#arches[@]} -gt 0 ] || arches=(aarch64 armhf)
jobs="${OSMI_JOBS:-$(nproc)}"
failed=()
t_all=$(date +%s)

# build <preset> <targets...>: reuse build/<preset> when it is there.
build() {
  local preset=$1; shift
  [ -f "build/$preset/build.ninja" ] || cmake --preset "$preset" >/dev/null
  cmake --build "build/$preset" -j "$jobs" --target "$@" >/dev/null
}

# variant <label> <qemu> <cpu> <sysroot> <gtest filter> <binaries...> -- each binary runs with the
# OSMI_* variables the caller exported for this variant. Variants run side by side, up to $jobs at
# once (each qemu process is one emulated test binary, mostly single-threaded; scripts/parallel.sh);
# their reports are printed in order once all have finished.
par_jobs="$jobs"
source scripts/parallel.sh
variant_run() {
  local label=$1 qemu=$2 cpu=$3 root=$4 filter=$5; shift 5
  local t0 rc=0 bin out
  t0=$(date +%s)
  for bin in "$@"; do
    out=$("$qemu" -cpu "$cpu" -L "$root" -E LD_LIBRARY_PATH="$root/lib" "$bin" \
            --gtest_filter="$filter" --gtest_brief=1 2>&1) || rc=1
    # one line per binary: the dispatcher's own report plus gtest's summary
    printf '%s\n' "$out" | grep -E '^(cpu:|gemm_s8 path:)' | sed 's/^/    /' || true
    printf '%s\n' "$out" | grep -E '^\[  (PASSED|FAILED) |^\[  FAILED  \]|Failure|^Expected|^  Actual|Which is' | sed "s|^|    $(basename "$bin"): |" || true
  done
  if [ $rc -eq 0 ]; then
    echo "  ok    $label ($(( $(date +%s) - t0 )) s)"
  else
    echo "  FAIL  $label ($(( $(date +%s) - t0 )) s)"
  fi
  return $rc
}
variant() { par_run "$1" variant_run "$@"; }

for arch in "${arches[@]}"; do
  case "$arch" in
  aarch64)
    echo "== aarch64: building kernel tests (build/aarch64)"
    build aarch64 osmi_kernels_test osmi_kernels_simd_test osmi_kernels_attn_test
    b=build/aarch64/tests/kernels
    root=/usr/aarch64-linux-gnu
    quick=("$b/osmi_kernels_test" "$b/osmi_kernels_simd_test")
    ext='Dispatch.*:*GemmS8*:*GemmF16w*:F16Convert.*'
    # -cpu model -> what getauxval must report (qemu 7.2: checked with `qemu-aarch64 -cpu help`
    # and a HWCAP probe): max has everything; a76 / neoverse-n1 dotprod + fp16 but no fhm;
    # a64fx fp16 without dotprod; a53 (Pi 3, and Jetson Nano's A57 class) plain ARMv8.0.
    export OSMI_EXPECT_ISA=neon
    # ARMv8.0: every GEMM/conv/attention/norm/Sinkhorn NEON test (qemu's A53 model traps any
    # ARMv8.1+ instruction, so this also shows the baseline binary runs on such a board). Left
    # out for time (~150 s under qemu, same code as under -cpu max in ctest): the ulp sweeps of
    # exp/log and the full encoder layer.
    OSMI_EXPECT_ARM_FEATURES=none OSMI_EXPECT_S8_PATH=neon \
      variant "cortex-a53 (ARMv8.0): kernel tests, NEON paths, int8 on the SMULL/SADALP fallback" \
      qemu-aarch64 cortex-a53 "$root" '*-*/scalar:*Ulp*:*EncoderLayer*' \
      "$b/osmi_kernels_test" "$b/osmi_kernels_simd_test" "$b/osmi_kernels_attn_test"
    OSMI_EXPECT_ARM_FEATURES=dotprod,fp16 OSMI_EXPECT_S8_PATH=neon_dotprod \
      variant "cortex-a76 (dotprod, fp16, no fhm): extension kernels + FP32 GEMM, int8 on SDOT" \
      qemu-aarch64 cortex-a76 "$root" "$ext:*GemmPacked*" "${quick[@]}"
    # Extension kernels and the dispatch assertions only.
    OSMI_EXPECT_ARM_FEATURES=dotprod,fp16,fhm OSMI_EXPECT_S8_PATH=neon_dotprod \
      variant "max (dotprod, fp16, fhm): extension kernels" \
      qemu-aarch64 max "$root" "$ext" "${quick[@]}"
    OSMI_EXPECT_ARM_FEATURES=fp16 OSMI_EXPECT_S8_PATH=neon \
      variant "a64fx (fp16, no dotprod): extension kernels, int8 falls back" \
      qemu-aarch64 a64fx "$root" "$ext" "${quick[@]}"
    OSMI_ARM_FEATURES=none OSMI_EXPECT_ARM_FEATURES=dotprod,fp16,fhm OSMI_EXPECT_ACTIVE_ARM_FEATURES=none \
      OSMI_EXPECT_S8_PATH=neon \
      variant "max with OSMI_ARM_FEATURES=none: SDOT present but disabled" \
      qemu-aarch64 max "$root" "$ext" "${quick[@]}"
    OSMI_ISA=scalar OSMI_EXPECT_ARM_FEATURES=dotprod,fp16,fhm OSMI_EXPECT_ACTIVE_ARM_FEATURES=none \
      OSMI_EXPECT_S8_PATH=scalar \
      variant "max with OSMI_ISA=scalar: no NEON, no extension" \
      qemu-aarch64 max "$root" "$ext" "${quick[@]}"
    unset OSMI_EXPECT_ISA
    ;;
  armhf)
    echo "== armhf: building kernel tests (build/armhf)"
    build armhf osmi_kernels_test osmi_kernels_simd_test
    b=build/armhf/tests/kernels
    root=/usr/arm-linux-gnueabihf
    # The armhf build is -mfpu=neon-vfpv4 throughout (toolchains/arm-linux-gnueabihf.cmake), so
    # it needs an armv7 with NEON + VFPv4 (Cortex-A7/A15/A53 in 32-bit mode: Pi 2 and later);
    # the dispatcher's NEON check (HWCAP_NEON) must still agree, and no ARMv8 extension exists.
    for cpu in cortex-a7 cortex-a15 max; do
      OSMI_EXPECT_ISA=neon OSMI_EXPECT_ARM_FEATURES=none OSMI_EXPECT_S8_PATH=scalar \
        variant "armhf $cpu: dispatch + GEMM kernels" qemu-arm "$cpu" "$root" \
        'Dispatch.*:*GemmS8*:*GemmF16w*:F16Convert.*:*GemmPacked*' "$b/osmi_kernels_test" "$b/osmi_kernels_simd_test"
    done
    ;;
  *) echo "unknown arch '$arch' (aarch64, armhf)" >&2; exit 2 ;;
  esac
done

par_wait || failed=("${PAR_FAILED[@]}")
echo "== cpu variants: $(( $(date +%s) - t_all )) s in all"
if [ ${#failed[@]} -gt 0 ]; then
  printf 'FAILED: %s\n' "${failed[@]}" >&2
  exit 1
fi
echo "all cpu variants passed"
