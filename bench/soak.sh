#!/usr/bin/env bash
# Soak (issue 8 item 5): 10,000 whole frames (bench/soak_driver.cpp: Pipeline with preprocessing,
# inference, polygon, mask and the point-cloud nearest-point path) on the demo model, reporting
# RSS after the first frame and at the end (no growth beyond noise) and the latency drift (median
# of the first vs the last 1000 frames). Writes bench/results/soak.json.
# Usage: bench/soak.sh [iters=10000] [threads=1]   (OSMI_BUILD=dir picks the build, default
# build/release; it is built if the driver is missing)
set -euo pipefail
cd "$(dirname "$0")/.."
ITERS="${1:-10000}"
THREADS="${2:-1}"
B="${OSMI_BUILD:-build/release}"
OUT=bench/results
mkdir -p "$OUT" out/bench
if [ ! -x "$B/bench/soak_driver" ] || [ ! -x "$B/converter/osmi-convert" ]; then
  [ "$B" = build/release ] && bash scripts/build.sh release
fi
ck=out/bench/demo.safetensors model=out/bench/demo.osmi
# The random-weight demo checkpoint (seed 0), converted by this tree's converter.
[ -f "$ck" ] || /usr/bin/python3 models/make_checkpoint.py --config demo --seed 0 -o "$ck" >/dev/null
"$B/converter/osmi-convert" --weights "$ck" -o "$model" >/dev/null
commit=$(git rev-parse --short HEAD 2>/dev/null || echo unknown)
"$B/bench/soak_driver" "$model" --iters "$ITERS" --threads "$THREADS" > "$OUT/soak.json"
/usr/bin/python3 - "$OUT/soak.json" "$commit" <<'PY'
import json, sys
j = json.load(open(sys.argv[1]))
mib = 1 << 20
print(f"soak at {sys.argv[2]}: {j['iters']} frames, {j['threads']} thread(s), {j['wall_s']:.0f} s, "
      f"loadavg {j['loadavg_start']} -> {j['loadavg_end']}")
print(f"RSS {j['rss_start_bytes'] / mib:.2f} MiB after the first frame -> {j['rss_end_bytes'] / mib:.2f} MiB at the end "
      f"(delta {j['rss_delta_bytes'] / 1024:+.0f} KiB); minor faults in the loop {j['steady_minor_faults']}")
f, l = j["first_1000_ms"], j["last_1000_ms"]
print(f"latency p50 first 1000 {f['p50']:.3f} ms, last 1000 {l['p50']:.3f} ms (drift {j['median_drift_percent']:+.2f}%); "
      f"p99 {f['p99']:.3f} -> {l['p99']:.3f} ms")
PY
