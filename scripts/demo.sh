#!/usr/bin/env bash
# Sets up, builds, converts a random-weight demo-config checkpoint (spec §9) written by the
# PyTorch reference, and runs `osmi run` on the bundled sample scene. Outputs go to out/demo/.
# (Until the trained demo model exists the polygon is that of random weights: this shows the
# pipeline, not learned behaviour.)
set -euo pipefail
cd "$(dirname "$0")/.."
bash scripts/setup.sh
bash scripts/build.sh release
B=build/release
OUT=out/demo
mkdir -p "$OUT"
/usr/bin/python3 models/make_checkpoint.py --config demo --seed 0 -o "$OUT/demo.safetensors"
"$B/converter/osmi-convert" --weights "$OUT/demo.safetensors" -o "$OUT/demo.osmi"
"$B/tools/osmi" info "$OUT/demo.osmi"
S=data/sample
"$B/tools/osmi" run --model "$OUT/demo.osmi" --image "$S/image.png" --seg "$S/seg.png" \
  --llp "$S/h_llp.npy" --vci "$S/h_vci.npy" --ova "$S/ova_feats.npy" \
  --mask "$OUT/mask.png" --overlay "$OUT/overlay.png" --json | tee "$OUT/result.json"
echo "demo: wrote $OUT/mask.png, $OUT/overlay.png and $OUT/result.json"
