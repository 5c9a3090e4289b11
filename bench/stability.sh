#!/usr/bin/env bash
# Latency stability (issue 5): runs `osmi bench` on the demo config (and, if asked, the paper
# config) for many iterations at 1 thread and reports p99/p50 and p99.9/p50 with the machine's load.
# Usage: bench/stability.sh [demo_iters=3000] [paper_iters=0]
# Targets on the 2-core dev machine (demo, 1 thread): p99/p50 <= 1.05, p99.9/p50 <= 1.10.
# With --host-floors, osmi bench then runs as many more inferences, each followed by one run of
# three fixed-work noise floors of the same duration (register-only arithmetic, a read stream
# over the run's working set, an L2-resident GEMM on the runtime's kernels;
# tools/stats/floor_work.h), so the floors sample the same moments as the model and show whether
# its slow runs are the host's.
set -euo pipefail
cd "$(dirname "$0")/.."
DEMO_ITERS="${1:-3000}"
PAPER_ITERS="${2:-0}"
B="${OSMI_BUILD:-build/release}"
OUT=bench/results
mkdir -p "$OUT" out/bench
[ -x "$B/tools/osmi" ] || bash scripts/build.sh release
run_one() {  # name config iters
  local name=$1 cfg=$2 iters=$3
  local ck=out/bench/$name.safetensors model=out/bench/$name.osmi
  [ -f "$model" ] || { /usr/bin/python3 models/make_checkpoint.py --config "$cfg" --seed 0 -o "$ck" >/dev/null &&
                       "$B/converter/osmi-convert" --weights "$ck" -o "$model" >/dev/null; }
  local load_before; load_before=$(cut -d' ' -f1-3 /proc/loadavg)
  "$B/tools/osmi" bench --model "$model" --iters "$iters" --warmup 20 --threads 1 --host-floors --json \
    > "$OUT/stability_$name.json"
  local load_after; load_after=$(cut -d' ' -f1-3 /proc/loadavg)
  /usr/bin/python3 - "$OUT/stability_$name.json" "$name" "$load_before" "$load_after" <<'PY'
import json, sys
j = json.load(open(sys.argv[1]))
s = j["steady_ms"]
print(f"{sys.argv[2]}: {j['iters']} runs, isa {j['isa']}, p50 {s['p50']:.3f} ms, p99/p50 {j['p99_over_p50']:.3f}, "
      f"p99.9/p50 {j['p999_over_p50']:.3f}, std/mean {s['std']/s['mean']:.3%}, minor faults in steady state "
      f"{j['steady_minor_faults']}, loadavg before {sys.argv[3]} after {sys.argv[4]}")
PY
  /usr/bin/python3 - "$OUT/stability_$name.json" "$name" <<'PY'
import json, sys
h = json.load(open(sys.argv[1]))["host_floors"]
for k in ("model", "register", "stream", "gemm_l2"):
    s = h["series"][k]
    beside = f", {s['slow_beside_model']} of them right after a slow inference" if k != "model" else ""
    print(f"{sys.argv[2]} host floors, {k} (p50 {s['p50_ms']:.3f} ms): p99/p50 {s['p99_over_p50']:.3f}, "
          f"p99.9/p50 {s['p999_over_p50']:.3f}, {s['slow']} runs over {h['slow_factor']}x p50{beside}")
PY
}
run_one demo demo "$DEMO_ITERS"
if [ "$PAPER_ITERS" -gt 0 ]; then run_one paper paper "$PAPER_ITERS"; fi
