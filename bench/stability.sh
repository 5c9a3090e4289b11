#!/usr/bin/env bash
# Latency stability (issue 5): runs `osmi bench` on the demo config (and, if asked, the paper
# config) for many iterations at 1 thread and reports p99/p50 and p99.9/p50 with the machine's load.
# Usage: bench/stability.sh [demo_iters=3000] [paper_iters=0]
# Targets on the 2-core dev machine (demo, 1 thread): p99/p50 <= 1.05, p99.9/p50 <= 1.10.
# After each model it runs bench/tail_probe for as many runs: inferences alternated run by run
# with three fixed-work noise floors of the same duration (register-only arithmetic, a read
# stream over the run's working set, an L2-resident GEMM on the runtime's kernels; floor_work.h),
# so the floors sample the same moments as the model and show whether its slow runs are the host's.
set -euo pipefail
cd "$(dirname "$0")/.."
DEMO_ITERS="${1:-3000}"
PAPER_ITERS="${2:-0}"
B="${OSMI_BUILD:-build/release}"
OUT=bench/results
mkdir -p "$OUT" out/bench
[ -x "$B/tools/osmi" ] && [ -x "$B/bench/tail_probe" ] || bash scripts/build.sh release
run_one() {  # name config iters
  local name=$1 cfg=$2 iters=$3
  local ck=out/bench/$name.safetensors model=out/bench/$name.osmi
  [ -f "$model" ] || { /usr/bin/python3 models/make_checkpoint.py --config "$cfg" --seed 0 -o "$ck" >/dev/null &&
                       "$B/converter/osmi-convert" --weights "$ck" -o "$model" >/dev/null; }
  local load_before; load_before=$(cut -d' ' -f1-3 /proc/loadavg)
  "$B/tools/osmi" bench --model "$model" --iters "$iters" --warmup 20 --threads 1 --json > "$OUT/stability_$name.json"
  local load_after; load_after=$(cut -d' ' -f1-3 /proc/loadavg)
  /usr/bin/python3 - "$OUT/stability_$name.json" "$name" "$load_before" "$load_after" <<'PY'
import json, sys
j = json.load(open(sys.argv[1]))
s = j["steady_ms"]
print(f"{sys.argv[2]}: {j['iters']} runs, isa {j['isa']}, p50 {s['p50']:.3f} ms, p99/p50 {j['p99_over_p50']:.3f}, "
      f"p99.9/p50 {j['p999_over_p50']:.3f}, std/mean {s['std']/s['mean']:.3%}, minor faults in steady state "
      f"{j['steady_minor_faults']}, loadavg before {sys.argv[3]} after {sys.argv[4]}")
PY
  "$B/bench/tail_probe" "$model" --iters "$iters" --warmup 20 --threads 1 > "$OUT/tail_probe_$name.json"
  /usr/bin/python3 - "$OUT/tail_probe_$name.json" "$name" <<'PY'
import json, sys
j = json.load(open(sys.argv[1]))
for k, s in j["series"].items():
    beside = f", {s['slow_beside_model']} of them right after a slow inference" if k != "model" else ""
    print(f"{sys.argv[2]} tail_probe {k} (p50 {s['p50_ms']:.3f} ms): p99/p50 {s['p99_over_p50']:.3f}, "
          f"p99.9/p50 {s['p999_over_p50']:.3f}, {s['slow']} runs over {j['slow_factor']}x p50{beside}")
PY
}
run_one demo demo "$DEMO_ITERS"
if [ "$PAPER_ITERS" -gt 0 ]; then run_one paper paper "$PAPER_ITERS"; fi
