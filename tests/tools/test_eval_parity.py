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

full_gt_eval = {}
for label, ckpt in checkpoints:
    model = os.path.join(tmp, os.path.basename(ckpt) + ".osmi")
    ok_run(convert, "--weights", ckpt, "-o", model)
    rt = json.loads(ok_run(osmi, "eval", "--model", model, "--dataset", dataset, "--json"))
    full_gt_eval[label] = rt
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

# Spec §11: a GT with n < 10 valid vertices is padded with -1 rows, and PML uses the n valid ones.
# The same samples with gt_polygon cut to 7 vertices, once as they are and once padded back to 10
# rows with [-1, -1] (at the end and in the middle): the runtime's PML must be identical, and the
# PyTorch evaluator must agree on the padded set.
with open(os.path.join(dataset, "dataset.json")) as f:
    manifest = json.load(f)
for key in ("image", "seg", "points", "gt_mask", "h_llp", "h_vci", "ova_feats"):
    for smp in manifest["samples"]:
        if key in smp:
            smp[key] = os.path.join(dataset, smp[key])
cut, padded = json.loads(json.dumps(manifest)), json.loads(json.dumps(manifest))
for c, p in zip(cut["samples"], padded["samples"]):
    c["gt_polygon"] = c["gt_polygon"][:7]
    p["gt_polygon"] = c["gt_polygon"][:3] + [[-1.0, -1.0]] + c["gt_polygon"][3:] + [[-1.0, -1.0]] * 2
results = {}
for name, m in (("cut", cut), ("padded", padded)):
    d = os.path.join(tmp, name)
    os.makedirs(d)
    with open(os.path.join(d, "dataset.json"), "w") as f:
        json.dump(m, f)
    results[name] = d
model = os.path.join(tmp, os.path.basename(random_ckpt) + ".osmi")
rt_cut = json.loads(ok_run(osmi, "eval", "--model", model, "--dataset", results["cut"], "--json"))
rt_pad = json.loads(ok_run(osmi, "eval", "--model", model, "--dataset", results["padded"], "--json"))
pt_pad = json.loads(ok_run(py, os.path.join(root, "models", "evaluate.py"), "--weights", random_ckpt,
                           "--dataset", results["padded"], "--json"))
check([p["pml"] for p in rt_pad["per_sample"]] == [p["pml"] for p in rt_cut["per_sample"]],
      "-1 padded GT: per-sample PML identical to the unpadded 7-vertex GT")
check(rt_pad["mean_pml"] != full_gt_eval["random demo"]["mean_pml"], "the 7-vertex GT changes PML (the comparison is not vacuous)")
rel = abs(rt_pad["mean_pml"] - pt_pad["pml"]) / max(abs(pt_pad["pml"]), 1e-12)
check(rel <= 1e-4, f"-1 padded GT: runtime vs PyTorch mean PML relative |Δ| = {rel:.2e} <= 1e-4")

if not checks.failures and os.environ.get("OSMI_KEEP_TMP") != "1":
    shutil.rmtree(tmp, ignore_errors=True)
checks.exit()
