#!/usr/bin/env bash
# Whole-model benchmark (issue 4): `osmi bench` on the paper config (B = 1, 139 GMAC) next to the
# PyTorch 1.13 reference at its best (bench/model_peer.py) on the same checkpoint, at 1 and 2
# threads, in one run, with the FMA peak measured in the same run (gemm_bench's probe).
# Writes bench/results/NAME.md and NAME.json (NAME default: model; e.g. model_zen3 for another host).
#   bench/run_model.sh [BUILD_DIR=build/release] [OSMI_ITERS=10] [TORCH_RUNS=5] [NAME=model]
# Environment: OSMI_MODEL_ROUNDS (default 2) alternating rounds of osmi and PyTorch.
set -euo pipefail
root="$(cd "$(dirname "$0")/.." && pwd)"
cd "$root"
B="${1:-build/release}"
ITERS="${2:-10}"
RUNS="${3:-5}"
NAME="${4:-model}"
CFG="${OSMI_MODEL_CONFIG:-paper}"   # another config (tiny, demo) only to try the script quickly
for t in tools/osmi converter/osmi-convert bench/gemm_bench; do
  [ -x "$B/$t" ] || { echo "run_model.sh: $B/$t is missing (build a Release tree first)" >&2; exit 1; }
done
mkdir -p out/bench bench/results
tmp="$(mktemp -d)"
trap 'rm -rf "$tmp"' EXIT
ck=out/bench/$CFG.safetensors
model=out/bench/$CFG.osmi
[ -f "$ck" ] || /usr/bin/python3 models/make_checkpoint.py --config "$CFG" --seed 0 -o "$ck" >/dev/null
[ -f "$model" ] || "$B/converter/osmi-convert" --weights "$ck" -o "$model" >/dev/null
export OMP_WAIT_POLICY=PASSIVE
. bench/openblas_env.sh
osmi_openblas_env
load_before=$(cut -d' ' -f1-3 /proc/loadavg)
"$B/bench/gemm_bench" --benchmark_filter='^$' > "$tmp/peak.txt" 2>&1 || true
grep -q "measured single-core FMA peak" "$tmp/peak.txt" || { echo "run_model.sh: no FMA peak from gemm_bench" >&2; exit 1; }
# ROUNDS alternating rounds (default 2): each round times osmi and then PyTorch at 1 thread, then
# both at 2, so the two sides of a ratio are measured minutes apart at most, not a whole run
# apart, on a host whose load drifts. The report takes each side's best round and also prints
# every round's own ratio.
ROUNDS="${OSMI_MODEL_ROUNDS:-2}"
case "$ROUNDS" in ''|*[!0-9]*|0) echo "run_model.sh: OSMI_MODEL_ROUNDS must be a positive integer, got '$ROUNDS'" >&2; exit 1;; esac
osmi_json=() torch_json=()
for r in $(seq 1 "$ROUNDS"); do
  for t in 1 2; do
    "$B/tools/osmi" bench --model "$model" --iters "$ITERS" --warmup 2 --threads "$t" --json > "$tmp/osmi_${r}_$t.json"
    /usr/bin/python3 bench/model_peer.py --checkpoint "$ck" --threads "$t" --runs "$RUNS" --json "$tmp/torch_${r}_$t.json"
    osmi_json+=("$tmp/osmi_${r}_$t.json") torch_json+=("$tmp/torch_${r}_$t.json")
  done
done
/usr/bin/python3 models/count.py --config "$CFG" --json > "$tmp/count.json"
"$B/bench/gemm_bench" --benchmark_filter='^$' >> "$tmp/peak.txt" 2>&1 || true  # second probe: best counts
load_after=$(cut -d' ' -f1-3 /proc/loadavg)
/usr/bin/python3 bench/report_model.py --peak "$tmp/peak.txt" --osmi "${osmi_json[@]}" \
  --torch "${torch_json[@]}" --count "$tmp/count.json" --config "$CFG" --load "$load_before" "$load_after" \
  --md "bench/results/$NAME.md" --json "bench/results/$NAME.json"
echo "wrote bench/results/$NAME.md"
