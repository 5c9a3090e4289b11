#!/usr/bin/env python3
"""End to end as a user runs it: osmi-convert a checkpoint, `osmi info --json`, then `osmi run` on
PNG images and .npy features taken from the PyTorch golden, and compare (spec §13):
  * vertices_normalized vs PyTorch's vertices: max |Δ| <= 1e-4 (end-to-end float32 tolerance);
  * the --mask PNG vs models/raster.py applied to osmi's own vertices: bit-identical (§10 rule,
    float64, same vertex array);
  * the mask vs PyTorch's golden mask: IoU >= 0.999;
  * info: MACs recomputed from shapes == the converter's record; param_count == the checkpoint's
    trainable scalars; for the demo config, both equal spec §8 (3,401,050 / 71,834,368);
  * an image twice the model size: vertices are the normalised ones scaled to the original size.
Needs only numpy and PIL (no torch): the goldens may be the committed tiny ones.
usage: test_cli_e2e.py OSMI OSMI_CONVERT CHECKPOINT GOLDEN REPO_ROOT [--demo]"""
import json
import os
import struct
import subprocess
import sys
import tempfile

import numpy as np
from PIL import Image

osmi, convert, ckpt, golden, root = sys.argv[1:6]
is_demo = "--demo" in sys.argv
sys.path.insert(0, os.path.join(root, "models"))
import raster  # noqa: E402  (numpy-only §10 rasteriser of the reference)

DT = {"F32": np.float32, "F16": np.float16, "F64": np.float64, "I64": np.int64, "U8": np.uint8, "BF16": None}


def read_safetensors(path):
    with open(path, "rb") as f:
        n = struct.unpack("<Q", f.read(8))[0]
        header = json.loads(f.read(n))
        body = f.read()
    meta = header.pop("__metadata__", {})
    out = {}
    for k, v in header.items():
        b, e = v["data_offsets"]
        if DT[v["dtype"]] is None:
            out[k] = (v["dtype"], v["shape"], None)
            continue
        out[k] = (v["dtype"], v["shape"], np.frombuffer(body[b:e], DT[v["dtype"]]).reshape(v["shape"]))
    return out, meta


def run(*argv):
    p = subprocess.run(list(argv), capture_output=True, text=True, timeout=900)
    if p.returncode != 0:
        sys.exit(f"FAIL: {' '.join(argv)} -> rc {p.returncode}: {p.stderr.strip()}")
    return p.stdout


failures = []


def check(ok, what):
    print(("ok   " if ok else "FAIL ") + what)
    if not ok:
        failures.append(what)


tmp = tempfile.mkdtemp(prefix="osmi_e2e_")
model = os.path.join(tmp, "m.osmi")
run(convert, "--weights", ckpt, "-o", model)

tensors, meta = read_safetensors(ckpt)
cfg = json.loads(meta["config"])
trainable = sum(int(np.prod(s)) for k, (dt, s, _) in tensors.items()
                if not (k.endswith("running_mean") or k.endswith("running_var") or k.endswith("num_batches_tracked")))
info = json.loads(run(osmi, "info", model, "--json"))
check(info["macs"] == info["macs_recorded"], f"info MACs recomputed {info['macs']} == converter's {info['macs_recorded']}")
check(info["param_count"] == trainable, f"info param_count {info['param_count']} == checkpoint trainable {trainable}")
check(info["arena_bytes"] >= info["arena_lower_bound_bytes"] > 0, "arena >= lower bound > 0")
if is_demo:
    check(info["param_count"] == 3401050, "demo params == spec §8 3,401,050")
    check(info["macs"] == 71834368, "demo MACs == spec §8 71,834,368")

g, _ = read_safetensors(golden)
H, W = cfg["H"], cfg["W"]
args = [osmi, "run", "--model", model, "--json"]
Image.fromarray(np.ascontiguousarray(g["img_u8"][2])).save(os.path.join(tmp, "img.png"))
args += ["--image", os.path.join(tmp, "img.png")]
if cfg.get("use_seg", True):
    Image.fromarray(np.ascontiguousarray(g["seg_u8"][2])).save(os.path.join(tmp, "seg.png"))
    args += ["--seg", os.path.join(tmp, "seg.png")]
np.save(os.path.join(tmp, "llp.npy"), g["h_llp"][2].astype(np.float32))
args += ["--llp", os.path.join(tmp, "llp.npy")]
if cfg.get("use_vci", True):
    np.save(os.path.join(tmp, "vci.npy"), g["h_vci"][2].astype(np.float32))
    args += ["--vci", os.path.join(tmp, "vci.npy")]
if cfg.get("use_ova", True):
    np.save(os.path.join(tmp, "ova.npy"), g["ova_feats"][2][0].astype(np.float32))
    args += ["--ova", os.path.join(tmp, "ova.npy")]
mask_path = os.path.join(tmp, "mask.png")
out = json.loads(run(*(args + ["--mask", mask_path])))

want = g["vertices"][2].astype(np.float64)
got = np.array(out["vertices_normalized"], np.float64)
err = float(np.max(np.abs(got - want)))
check(got.shape == want.shape and err <= 1e-4, f"vertices_normalized max|Δ| = {err:.2e} <= 1e-4")
mask = np.array(Image.open(mask_path))
check(mask.shape == (H, W) and set(np.unique(mask)) <= {0, 255}, f"mask is {H}x{W} 0/255")
ref_own = raster.rasterize(np.array(out["vertices"], np.float64), H, W)
check(np.array_equal(mask > 0, ref_own), "mask bit-identical to raster.py on osmi's vertices")
gm = g["mask"][2].astype(bool)
union = np.logical_or(gm, mask > 0).sum()
iou = 1.0 if union == 0 else np.logical_and(gm, mask > 0).sum() / union
check(iou >= 0.999, f"mask IoU vs PyTorch golden = {iou:.5f} >= 0.999")
# §16: --mask is an 8-bit PNG whatever its name says (not a lossy JPEG for ".jpg", not an error
# without an extension), with the same bytes as the ".png" one.
for other in ("mask.jpg", "mask_no_extension"):
    other_path = os.path.join(tmp, other)
    run(*(args + ["--mask", other_path]))
    with open(other_path, "rb") as f_other, open(mask_path, "rb") as f_png:
        same = f_other.read() == f_png.read()
    check(same and Image.open(other_path).format == "PNG", f"--mask {other} is the same 8-bit PNG")
check(set(out["timing_ms"]) >= {"total", "preprocess", "postprocess"}, "timing_ms has total/preprocess/postprocess")
check(isinstance(out["deadline_met"], bool) and out["arena_bytes"] == info["session_arena_bytes"],
      "deadline_met is bool and arena_bytes == info's session arena")

# An image of another size is resized to the model's and the vertices map back (§10.1).
big = Image.fromarray(np.ascontiguousarray(g["img_u8"][2])).resize((2 * W, 3 * H), Image.NEAREST)
big.save(os.path.join(tmp, "big.png"))
args2 = [a if a != os.path.join(tmp, "img.png") else os.path.join(tmp, "big.png") for a in args]
out2 = json.loads(run(*(args2 + ["--mask", mask_path])))
v2 = np.array(out2["vertices"]); n2 = np.array(out2["vertices_normalized"])
check(np.allclose(v2, n2 * [2 * W, 3 * H], rtol=0, atol=1e-9), "resized input: vertices = normalized * original size")
check(np.array(Image.open(mask_path)).shape == (3 * H, 2 * W), "resized input: mask at original size")

# osmi-convert --winograd-weights: the same model with each Winograd conv's transform stored.
# Same outputs bit for bit (the runtime's own transform, read instead of computed), same counts,
# a bigger file, and osmi info reports the stored transforms.
model_w = os.path.join(tmp, "m_winograd.osmi")
run(convert, "--weights", ckpt, "--winograd-weights", "-o", model_w)
info_w = json.loads(run(osmi, "info", model_w, "--json"))
check(info_w["winograd_weight_tensors"] > 0 and info["winograd_weight_tensors"] == 0,
      f"--winograd-weights: info reports {info_w['winograd_weight_tensors']} stored transforms (plain file 0)")
# Each transform is 16 planes x 4 bytes x ..., a multiple of the 64-byte alignment: exact growth.
check(info_w["weights_bytes"] == info["weights_bytes"] + info_w["winograd_weight_bytes"],
      "--winograd-weights: the weights section grows by exactly the stored transforms")
check(all(info_w[k] == info[k] for k in ("param_count", "weight_scalars", "macs", "arena_bytes")),
      "--winograd-weights: same params, weight scalars, MACs and arena")
out_w = json.loads(run(*([a if a != model else model_w for a in args] + ["--mask", mask_path])))
check(out_w["vertices_normalized"] == out["vertices_normalized"],
      "--winograd-weights: osmi run vertices identical to the plain file's")

print(f"{len(failures)} failed" if failures else "all checks passed")
sys.exit(1 if failures else 0)
