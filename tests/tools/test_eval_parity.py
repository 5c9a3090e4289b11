#!/usr/bin/env python3
"""Issue 6's criterion: `osmi eval` (C++ runtime) and models/evaluate.py (PyTorch) agree on the same
checkpoint and dataset: mIoU within 0.1 points, P@0.5 / P@0.7 equal or one sample apart, mean PML within
1e-4 relative.

Checkpoints: a random-weight demo checkpoint written here (make_checkpoint.py --config demo
--text-encoder osmi-hash-v1; its vertex head is calibrated so the polygons have area), and the trained
demo model models/trained/demo.safetensors when it is in the tree. Dataset: data/synth/test_small
(texts, PLY clouds, seg PNGs; models/synth_data.py). Random weights predict small polygons at odd
places, so the test also requires non-empty masks on most samples and some overlap with the GT, or
the comparison would be between two zeros.
usage: test_eval_parity.py OSMI OSMI_CONVERT REPO_ROOT"""
import json
import os
import shutil
import sys
import tempfile

osmi, convert, root = sys.argv[1:4]
sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
from osmi_cli_util import Checks, ok_run  # noqa: E402

py = sys.executable
checks = Checks()
check = checks.check
tmp = tempfile.mkdtemp(prefix="osmi_eval_parity_")
dataset = os.path.join(root, "data", "synth", "test_small")

random_ckpt = os.path.join(tmp, "demo_random.safetensors")
ok_run(py, os.path.join(root, "models", "make_checkpoint.py"), "--config", "demo", "--seed", "6",
       "--text-encoder", "osmi-hash-v1", "-o", random_ckpt)
checkpoints = [("random demo", random_ckpt)]
trained = os.path.join(root, "models", "trained", "demo.safetensors")
if os.path.exists(trained):
    checkpoints.append(("trained demo", trained))
else:
    print(f"note: {trained} not in the tree; random weights only")

for label, ckpt in checkpoints:
    model = os.path.join(tmp, os.path.basename(ckpt) + ".osmi")
    ok_run(convert, "--weights", ckpt, "-o", model)
    rt = json.loads(ok_run(osmi, "eval", "--model", model, "--dataset", dataset, "--json"))
    pt = json.loads(ok_run(py, os.path.join(root, "models", "evaluate.py"), "--weights", ckpt, "--dataset", dataset,
                           "--json"))
    n = rt["samples"]
    one = 100.0 / n
    print(f"{label}: runtime mIoU {rt['miou']:.4f} P@0.5 {rt['p_at_0_5']:.2f} P@0.7 {rt['p_at_0_7']:.2f} "
          f"PML {rt['mean_pml']:.8f} | PyTorch mIoU {pt['miou']:.4f} P@0.5 {pt['p50']:.2f} P@0.7 {pt['p70']:.2f} "
          f"PML {pt['pml']:.8f} | n {n}")
    check(n == pt["n"], f"{label}: both evaluated {n} samples")
    check(abs(rt["miou"] - pt["miou"]) <= 0.1, f"{label}: mIoU |Δ| = {abs(rt['miou'] - pt['miou']):.2e} <= 0.1 points")
    check(abs(rt["p_at_0_5"] - pt["p50"]) <= one + 1e-9, f"{label}: P@0.5 within one sample")
    check(abs(rt["p_at_0_7"] - pt["p70"]) <= one + 1e-9, f"{label}: P@0.7 within one sample")
    rel = abs(rt["mean_pml"] - pt["pml"]) / max(abs(pt["pml"]), 1e-12)
    check(rel <= 1e-4, f"{label}: mean PML relative |Δ| = {rel:.2e} <= 1e-4")
    nonempty = sum(p["mask_area"] > 0 for p in rt["per_sample"])
    overlap = sum(p["iou"] > 0 for p in rt["per_sample"])
    check(nonempty >= n // 2 and overlap >= 2,
          f"{label}: {nonempty}/{n} masks non-empty, {overlap}/{n} overlap the GT (a meaningful comparison)")

if not checks.failures and os.environ.get("OSMI_KEEP_TMP") != "1":
    shutil.rmtree(tmp, ignore_errors=True)
checks.exit()
