#!/usr/bin/env python3
"""Spec §15 ablation variants at the demo config, end to end against the PyTorch reference:
  (i)   use_vci=false  (no h_vci in h_mix),
  (ii)  use_ova=false  (no ova module, no h_ova),
  (iii) use_seg=false  (no seg DarkNet/fusion; d_sbae = C3 = 128).
For one variant: `make_test_data.py --config demo --set use_X=false [--set d_sbae=128]` writes a random
checkpoint + golden into a temporary directory; then `osmi-convert`, `osmi info --json` and `osmi run`
with only the inputs the model takes (no --vci / --ova / --seg respectively), and:
  * the checkpoint has no keys of the dropped modules, and lang_proj's input width is the §15 sum;
  * info: param_count == the checkpoint's trainable scalars, MACs recomputed == the converter's;
  * vertices_normalized vs PyTorch's golden vertices: max|Δ| <= 1e-4 (§13 end to end, float32);
  * the --mask PNG vs PyTorch's golden mask: IoU >= 0.999 (and the golden mask is not empty);
  * passing the dropped input anyway is a one-line error that names it.
usage: test_ablation_demo.py OSMI OSMI_CONVERT REPO_ROOT --variant vci|ova|seg
"""
import atexit
import json
import os
import shutil
import subprocess
import sys
import tempfile

import numpy as np

osmi, convert, root = sys.argv[1:4]
variant = sys.argv[sys.argv.index("--variant") + 1]
assert variant in ("vci", "ova", "seg"), variant
sys.path.insert(0, os.path.join(root, "models"))
from PIL import Image  # noqa: E402

from safetensors_io import load_file  # noqa: E402

PY = sys.executable
SEEDS = {"vci": 61, "ova": 62, "seg": 63}
failures = []


def check(ok, what):
    print(("ok   " if ok else "FAIL ") + what, flush=True)
    if not ok:
        failures.append(what)


def run(*argv, expect_ok=True):
    p = subprocess.run([str(a) for a in argv], capture_output=True, text=True, timeout=900)
    if expect_ok and p.returncode != 0:
        sys.exit(f"FAIL: {' '.join(map(str, argv))} -> rc {p.returncode}: {p.stderr.strip()}")
    return p


tmp = tempfile.mkdtemp(prefix=f"osmi_ablation_{variant}_")
if not os.environ.get("OSMI_KEEP_TMP"):  # set it to keep the files for a look
    atexit.register(shutil.rmtree, tmp, True)
P = lambda name: os.path.join(tmp, name)  # noqa: E731
sets = ["--set", f"use_{variant}=false"] + (["--set", "d_sbae=128"] if variant == "seg" else [])
run(PY, os.path.join(root, "models", "make_test_data.py"), "--config", "demo", *sets,
    "--seed", SEEDS[variant], "-o", tmp)

tensors, meta = load_file(P("checkpoint.safetensors"))
cfg = json.loads(meta["config"])
check(cfg[f"use_{variant}"] is False, f"demo no_{variant}: checkpoint config has use_{variant}=false")
dropped = {"vci": [], "ova": ["ova."], "seg": ["sbae.vis_enc_seg.", "sbae.fusion_seg."]}[variant]
if dropped:
    check(not any(k.startswith(p) for k in tensors for p in dropped),
          f"demo no_{variant}: no keys of the dropped modules {dropped}")
d_in = cfg["d_llp"] + (cfg["d_vci"] if cfg["use_vci"] else 0) + (cfg["d_ova"] if cfg["use_ova"] else 0)
lp = list(tensors["sbae.lang_proj.weight"].shape)
check(lp == [cfg["d_sbae"], d_in], f"demo no_{variant}: lang_proj.weight {lp} == [d_sbae, {d_in}]")

model = P("m.osmi")
run(convert, "--weights", P("checkpoint.safetensors"), "-o", model)
info = json.loads(run(osmi, "info", model, "--json").stdout)
trainable = sum(int(np.prod(t.shape)) for k, t in tensors.items()
                if not k.endswith(("running_mean", "running_var", "num_batches_tracked")))
check(info["param_count"] == trainable, f"demo no_{variant}: info param_count {info['param_count']} == checkpoint {trainable}")
check(info["macs"] == info["macs_recorded"], f"demo no_{variant}: info MACs {info['macs']} == converter's record")

g, _ = load_file(P("golden.safetensors"))
g = {k: v.numpy() for k, v in g.items()}
Image.fromarray(np.ascontiguousarray(g["img_u8"])).save(P("img.png"))
args = ["--image", P("img.png")]
np.save(P("llp.npy"), g["h_llp"][0].astype(np.float32))
args += ["--llp", P("llp.npy")]
extra = {}
if cfg["use_seg"]:
    Image.fromarray(np.ascontiguousarray(g["seg_u8"])).save(P("seg.png"))
    args += ["--seg", P("seg.png")]
else:
    Image.fromarray(np.ascontiguousarray(g["img_u8"][::-1])).save(P("seg.png"))
    extra = {"--seg": P("seg.png")}
if cfg["use_vci"]:
    np.save(P("vci.npy"), g["h_vci"][0].astype(np.float32))
    args += ["--vci", P("vci.npy")]
else:
    np.save(P("vci.npy"), np.ones(cfg["d_vci"], np.float32) / np.sqrt(cfg["d_vci"]))
    extra = {"--vci": P("vci.npy")}
if cfg["use_ova"]:
    np.save(P("ova.npy"), g["ova_feats"][0].astype(np.float32))
    args += ["--ova", P("ova.npy")]
else:
    np.save(P("ova.npy"), np.zeros((cfg["N_near"], cfg["d_os"]), np.float32))
    extra = {"--ova": P("ova.npy")}

out = json.loads(run(osmi, "run", "--model", model, *args, "--json", "--mask", P("mask.png")).stdout)
want = g["vertices"].astype(np.float64)
got = np.array(out["vertices_normalized"], np.float64)
err = float(np.abs(got - want).max()) if got.shape == want.shape else float("inf")
check(err <= 1e-4, f"demo no_{variant}: vertices_normalized max|Δ| = {err:.2e} <= 1e-4")
mask = np.array(Image.open(P("mask.png"))) > 0
gm = g["mask"].astype(bool)
union = np.logical_or(gm, mask).sum()
iou = 1.0 if union == 0 else np.logical_and(gm, mask).sum() / union
check(iou >= 0.999 and gm.sum() > 0, f"demo no_{variant}: mask IoU vs PyTorch = {iou:.5f} >= 0.999 ({int(gm.sum())} px)")

flag, path = next(iter(extra.items()))
p = run(osmi, "run", "--model", model, *args, flag, path, "--json", expect_ok=False)
e = p.stderr.strip()
check(p.returncode != 0 and "\n" not in e and flag in e and f"use_{variant}=false" in e,
      f"demo no_{variant}: an extra {flag} is a one-line error naming it: {e!r}")

print(f"{len(failures)} failed" if failures else "all checks passed")
sys.exit(1 if failures else 0)
