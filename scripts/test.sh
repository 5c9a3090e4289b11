#!/usr/bin/env bash
# Sets up a fresh Debian 12 machine, then builds and runs the whole test suite:
#   host    release build, every test (PyTorch/POT parity runs live when python3-torch imports)
#   aarch64 cross build, every test under qemu-aarch64 (NEON kernels, dispatch fallback)
#   armhf   32-bit ARM (NEON) cross build, every test under qemu-arm
#   asan    AddressSanitizer + UBSan build, every test (halts on the first error, leaks included)
#   tsan    ThreadSanitizer build of the threaded tests only: thread pool, packed GEMM/conv at
#           2-3 threads, multi-thread sessions, two sessions on one model (CMakePresets.json tsan)
#   cpu_variants  the aarch64/armhf kernel and dispatch tests again under qemu -cpu models without
#           the optional ARMv8.2 extensions (scripts/test_cpu_variants.sh; reuses those builds)
#   fuzz    every libFuzzer target for OSMI_FUZZ_SECONDS (default 20) s on its seed corpus
#   cuda    when nvcc is installed: the CUDA backend builds (-Werror, sm_86/89/90) and its tests
#           run; without a GPU the device tests report Skipped (exit code 77), never Passed
# Usage: scripts/test.sh [stage ...]   (default: all eight, in that order)
set -euo pipefail
cd "$(dirname "$0")/.."
stages=("$@")
[ ${#stages[@]} -gt 0 ] || stages=(host aarch64 armhf cpu_variants asan tsan fuzz cuda)
bash scripts/setup.sh
jobs="$(nproc)"
summary=""
t_all=$(date +%s)
for s in "${stages[@]}"; do
  start=$(date +%s)
  echo "=== test stage: $s ==="
  # One command per line: `set -e` does not stop on a failing left side of `&&`.
  case "$s" in
    host)    bash scripts/build.sh release
             ctest --preset release -j "$jobs" ;;
    aarch64) bash scripts/build.sh aarch64
             ctest --preset aarch64 -j "$jobs" ;;
    armhf)   bash scripts/build.sh armhf
             ctest --preset armhf -j "$jobs" ;;
    asan)    bash scripts/build.sh asan
             ctest --preset asan -j "$jobs" ;;
    tsan)    bash scripts/build.sh tsan
             ctest --preset tsan -j "$jobs" ;;
    cpu_variants) bash scripts/test_cpu_variants.sh ;;
    fuzz)    bash scripts/fuzz.sh "${OSMI_FUZZ_SECONDS:-20}" ;;
    cuda)    if [ -x "${CUDACXX:-/usr/local/cuda/bin/nvcc}" ]; then
               bash scripts/build_cuda.sh -j "$jobs" osmi_runtime osmi osmi_runtime_session_tests \
                 osmi_cuda_plan_tests osmi_cuda_selection_tests osmi_cuda_gpu_tests
               ctest --test-dir build/cuda -R '^cuda\.|^runtime\.Session\.' -j "$jobs" --output-on-failure
             else
               echo "cuda: no nvcc (CUDA toolkit not installed); stage skipped"
             fi ;;
    *) echo "unknown stage '$s' (host, aarch64, armhf, cpu_variants, asan, tsan, fuzz, cuda)" >&2; exit 2 ;;
  esac
  echo "=== stage $s passed in $(( $(date +%s) - start )) s ==="
  summary+=" $s $(( $(date +%s) - start ))s"
done
echo "=== all stages passed:$summary; total $(( $(date +%s) - t_all )) s (loadavg $(cut -d' ' -f1-3 /proc/loadavg)) ==="
