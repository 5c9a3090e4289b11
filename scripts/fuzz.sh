#!/usr/bin/env bash
# Builds the libFuzzer targets (clang, ASan + UBSan) and runs each for a bounded time on its seed
# corpus. Usage: scripts/fuzz.sh [seconds per target, default 60]. A crash, leak or timeout makes
# the script fail and leaves the reproducer in build/fuzz/artifacts/<target>/. The mutation seed is
# fixed (OSMI_FUZZ_SEED, default 1) so a CI run is repeatable; set another seed to explore further.
set -euo pipefail
cd "$(dirname "$0")/.."
SECS="${1:-60}"
cmake --preset fuzz >/dev/null
cmake --build --preset fuzz -j "$(nproc)"
B=build/fuzz
# Real converted models seed the loader: the tiny checkpoint converted by this tree's converter.
mkdir -p "$B/corpus"
cmake --build build/fuzz --target osmi-convert -j "$(nproc)" >/dev/null
rm -rf "$B/corpus"/*
for t in fuzz_model_loader fuzz_safetensors fuzz_darknet fuzz_npy fuzz_ply; do
  mkdir -p "$B/corpus/$t" "$B/artifacts/$t"
  cp fuzz/corpus/$t/* "$B/corpus/$t/" 2>/dev/null || true
done
ASAN_OPTIONS=detect_leaks=0 "$B/converter/osmi-convert" --weights tests/data/e2e_tiny/checkpoint.safetensors \
  -o "$B/corpus/fuzz_model_loader/tiny.osmi" >/dev/null
# and with stored Winograd weights (a third Conv2d weight, checked against the first at load;
# 1.8 MB, hence -max_len below)
ASAN_OPTIONS=detect_leaks=0 "$B/converter/osmi-convert" --weights tests/data/e2e_tiny/checkpoint.safetensors \
  --winograd-weights -o "$B/corpus/fuzz_model_loader/tiny_winograd.osmi" >/dev/null
cp tests/data/e2e_tiny/checkpoint.safetensors "$B/corpus/fuzz_safetensors/tiny.safetensors"
# One libFuzzer process per target, up to one per CPU at once: each is single-threaded, so on a
# 2-core CI host the five targets take three times SECS instead of five (scripts/parallel.sh).
run_target() {
  local t=$1 log="$B/artifacts/$1/log.txt"
  if "$B/fuzz/$t" "$B/corpus/$t" -seed="${OSMI_FUZZ_SEED:-1}" -max_total_time="$SECS" -timeout=20 -rss_limit_mb=3072 \
       -max_len=1900000 -print_final_stats=1 -artifact_prefix="$B/artifacts/$t/" >"$log" 2>&1; then
    runs=$(grep -o 'stat::number_of_executed_units: *[0-9]*' "$log" | grep -o '[0-9]*$' || echo "?")
    echo "fuzz: $t ok, $runs executions in ${SECS}s"
  else
    echo "fuzz: $t FAILED (see $log)"; tail -20 "$log"; return 1
  fi
}
targets=(fuzz_model_loader fuzz_safetensors fuzz_darknet fuzz_npy fuzz_ply)
source scripts/parallel.sh
for t in "${targets[@]}"; do par_run "$t" run_target "$t"; done
par_wait
