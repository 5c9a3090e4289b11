#!/usr/bin/env bash
# Sets up and builds (the build converts the trained demo model models/trained/demo.safetensors into
# build/release/models/trained/demo.osmi), then runs the whole pipeline on one scene of the bundled
# synthetic test split from its instruction TEXT, description text, point cloud and camera position
# (no .npy files: the model carries its osmi-hash-v1 text encoder), and evaluates the model on the
# bundled 24-sample split. Outputs go to out/demo/ (overlay.png, mask.png, result.json, eval.json).
# Usage: scripts/demo.sh [SAMPLE_ID]   (default test_00014)
set -euo pipefail
cd "$(dirname "$0")/.."
bash scripts/setup.sh
bash scripts/build.sh release
B="${OSMI_DEMO_BUILD:-build/release}"
OUT=out/demo
D=data/synth/test_small
ID="${1:-test_00014}"
mkdir -p "$OUT"
MODEL="$B/models/trained/demo.osmi"
"$B/tools/osmi" info "$MODEL"
# One sample's fields from the dataset index (paths there are relative to $D).
field() {
  /usr/bin/python3 -c 'import json, sys
d = json.load(open(sys.argv[1] + "/dataset.json"))
s = [s for s in d["samples"] if s["id"] == sys.argv[2]]
if not s: sys.exit("demo: no sample " + sys.argv[2] + " in " + sys.argv[1])
v = s[0][sys.argv[3]]
print(",".join(map(repr, v)) if isinstance(v, list) else v)' "$D" "$ID" "$1"
}
INSTRUCTION="$(field instruction)"
echo "demo: $ID: \"$INSTRUCTION\""
"$B/tools/osmi" run --model "$MODEL" --image "$D/$(field image)" --seg "$D/$(field seg)" \
  --instruction "$INSTRUCTION" --description "$(field description)" \
  --points "$D/$(field points)" --camera "$(field camera)" \
  --mask "$OUT/mask.png" --overlay "$OUT/overlay.png" --json | tee "$OUT/result.json"
"$B/tools/osmi" eval --model "$MODEL" --dataset "$D" --json > "$OUT/eval.json"
"$B/tools/osmi" eval --model "$MODEL" --dataset "$D"
echo "demo: wrote $OUT/overlay.png, $OUT/mask.png, $OUT/result.json and $OUT/eval.json"
