#!/usr/bin/env python3
"""`osmi eval` (spec §16, issue 6) on a small osmi-synth-v1 dataset written here for the tiny model:
  * per sample, the IoU equals numpy's IoU of `osmi run --mask` (the same pipeline) against the GT mask,
    and the PML equals an independent numpy §11 Sinkhorn of the normalised vertices vs gt_polygon/[W,H];
  * mIoU = mean IoU, P@k counts IoU > k strictly (one sample's GT is built to give IoU exactly 0.5,
    another's IoU 1), all in %; latency p50 <= p99; text mode prints the same numbers;
  * samples may give texts + a PLY cloud or the .npy alternatives; unknown keys and nulls are ignored;
  * the error matrix: each bad dataset exits non-zero with one exact line naming the sample and key.
usage: test_eval_cli.py OSMI OSMI_CONVERT TINY_CHECKPOINT REPO_ROOT"""
import copy
import json
import os
import shutil
import sys
import tempfile

import numpy as np
from PIL import Image

osmi, convert, ckpt, root = sys.argv[1:5]
sys.path.insert(0, os.path.join(root, "models"))
sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
import raster  # noqa: E402
import text_embed  # noqa: E402
from osmi_cli_util import Checks, checkpoint_config, ok_run, run, sinkhorn_cost, with_metadata  # noqa: E402

checks = Checks()
check, fails_with = checks.check, checks.fails_with
tmp = tempfile.mkdtemp(prefix="osmi_eval_")
cfg = checkpoint_config(ckpt)
H, W, D_OS, N_NEAR = cfg["H"], cfg["W"], cfg["d_os"], cfg["N_near"]
model = os.path.join(tmp, "te.osmi")
ok_run(convert, "--weights", with_metadata(ckpt, os.path.join(tmp, "te.safetensors"), text_encoder="osmi-hash-v1"),
       "-o", model)
plain_model = os.path.join(tmp, "plain.osmi")
ok_run(convert, "--weights", ckpt, "-o", plain_model)


def write_ply(path, xyz, feats):
    props = "".join(f"property float {c}\n" for c in ["x", "y", "z"] + [f"f{j}" for j in range(feats.shape[1])])
    head = f"ply\nformat binary_little_endian 1.0\nelement vertex {len(xyz)}\n{props}end_header\n".encode()
    with open(path, "wb") as f:
        f.write(head + np.concatenate([xyz, feats], 1).astype("<f4").tobytes())


def random_polygon(rng):
    """10 vertices around a centre, in pixels, in angular order (a simple polygon)."""
    c = rng.uniform(0.3, 0.7, 2) * [W, H]
    ang = np.sort(rng.uniform(0, 2 * np.pi, 10))
    r = rng.uniform(0.1, 0.3, 10) * min(W, H)
    return np.stack([c[0] + r * np.cos(ang), c[1] + r * np.sin(ang)], 1)


# ---- the dataset: s0..s3 texts + PLY, s4 .npy alternatives ----
ds = os.path.join(tmp, "ds")
rng = np.random.default_rng(16)
samples, run_args = [], {}
TEXTS = ["Go to the kitchen. Bring me the red cup left of the plant.", "Fetch the blue bottle closest to the lamp.",
         "Walk into the office. Find the second chair from the left.", "Bring me the green box on top of the table.",
         "Pick up the small yellow ball."]
for i in range(5):
    sid = f"s{i}"
    d = os.path.join(ds, sid)
    os.makedirs(d)
    Image.fromarray(rng.integers(0, 256, (H, W, 3), dtype=np.uint8)).save(os.path.join(d, "image.png"))
    Image.fromarray(rng.integers(0, 256, (H, W, 3), dtype=np.uint8)).save(os.path.join(d, "seg.png"))
    poly = random_polygon(rng)
    s = {"id": sid, "image": f"{sid}/image.png", "seg": f"{sid}/seg.png", "gt_mask": f"{sid}/mask.png",
         "gt_polygon": poly.tolist(), "num_objects": 2, "objects": [{"category": "cup"}]}
    description = f"A room with {i + 1} objects."
    args = ["--image", os.path.join(d, "image.png"), "--seg", os.path.join(d, "seg.png")]
    if i < 4:
        xyz = rng.normal(0, 1, (50, 3)).astype(np.float32)
        feats = rng.normal(0, 1, (50, D_OS)).astype(np.float32)
        write_ply(os.path.join(d, "points.ply"), xyz, feats)
        cam = rng.normal(0, 0.5, 3).tolist()
        s.update(instruction=TEXTS[i], description=description, points=f"{sid}/points.ply", camera=cam, h_llp=None)
        args += ["--instruction", TEXTS[i], "--description", description, "--points", os.path.join(d, "points.ply"),
                 "--camera", ",".join(repr(c) for c in cam)]
    else:
        np.save(os.path.join(d, "llp.npy"), text_embed.embed(TEXTS[i], cfg["d_llp"]).astype(np.float32))
        np.save(os.path.join(d, "vci.npy"), text_embed.embed(description, cfg["d_vci"]).astype(np.float32))
        np.save(os.path.join(d, "ova.npy"), rng.normal(0, 1, (N_NEAR, D_OS)).astype(np.float32))
        s.update(h_llp=f"{sid}/llp.npy", h_vci=f"{sid}/vci.npy", ova_feats=f"{sid}/ova.npy")
        args += ["--llp", os.path.join(d, "llp.npy"), "--vci", os.path.join(d, "vci.npy"),
                 "--ova", os.path.join(d, "ova.npy")]
    samples.append(s)
    run_args[sid] = args

# osmi run gives each sample's predicted mask and vertices; the GT masks are then chosen so that s0 has
# IoU 1 and s1 IoU exactly 0.5 (P@0.5 must not count it); the others are their polygon's rasterisation.
pred = {}
for s in samples:
    mpath = os.path.join(tmp, s["id"] + "_pred.png")
    out = json.loads(ok_run(osmi, "run", "--model", model, *run_args[s["id"]], "--mask", mpath, "--json"))
    pred[s["id"]] = (np.array(Image.open(mpath)) > 127, np.array(out["vertices_normalized"], np.float64))
check(all(p[0].any() for p in pred.values()), "the tiny model's predicted masks are non-empty")
for s in samples:
    pm = pred[s["id"]][0]
    if s["id"] == "s0":
        gt = pm.copy()
    elif s["id"] == "s1":
        free = np.flatnonzero(~pm.ravel())
        gt = pm.copy().ravel()
        gt[free[: pm.sum()]] = True
        gt = gt.reshape(pm.shape)
    else:
        gt = raster.rasterize(np.array(s["gt_polygon"]), H, W)
    Image.fromarray(gt.astype(np.uint8) * 255).save(os.path.join(ds, s["gt_mask"]))


def write_json(dirname, meta):
    with open(os.path.join(dirname, "dataset.json"), "w") as f:
        json.dump(meta, f)


META = {"format": "osmi-synth-v1", "split": "test", "width": W, "height": H, "text_encoder": "osmi-hash-v1",
        "d_os": D_OS, "seed": 1, "samples": samples}
write_json(ds, META)

# ---- metrics against the independent computation ----
res = json.loads(ok_run(osmi, "eval", "--model", model, "--dataset", ds, "--json"))
check(res["samples"] == 5 and [p["id"] for p in res["per_sample"]] == [s["id"] for s in samples],
      "5 samples, in dataset order")
want_iou, want_pml = [], []
for s in samples:
    pm, uv = pred[s["id"]]
    gt = np.array(Image.open(os.path.join(ds, s["gt_mask"]))) > 127
    want_iou.append(np.logical_and(pm, gt).sum() / np.logical_or(pm, gt).sum())
    want_pml.append(sinkhorn_cost(uv, np.array(s["gt_polygon"]) / [W, H], cfg["pml_reg"]))
got_iou = [p["iou"] for p in res["per_sample"]]
got_pml = [p["pml"] for p in res["per_sample"]]
check(np.allclose(got_iou, want_iou, rtol=0, atol=1e-12), f"per-sample IoU {np.round(got_iou, 4).tolist()} == numpy on osmi run's masks")
check(got_iou[0] == 1.0 and got_iou[1] == 0.5, "the built IoU 1 and IoU 0.5 samples")
check(np.allclose(got_pml, want_pml, rtol=1e-9, atol=1e-12), f"per-sample PML == numpy §11 Sinkhorn (max |Δ| {np.max(np.abs(np.subtract(got_pml, want_pml))):.1e})")
check([p["mask_area"] for p in res["per_sample"]] == [int(pred[s["id"]][0].sum()) for s in samples], "mask_area per sample")
check(abs(res["miou"] - 100 * np.mean(want_iou)) < 1e-9, f"mIoU {res['miou']:.4f} = mean IoU in %")
check(res["p_at_0_5"] == 100 * np.mean(np.array(want_iou) > 0.5), f"P@0.5 {res['p_at_0_5']} counts IoU > 0.5 strictly")
check(res["p_at_0_7"] == 100 * np.mean(np.array(want_iou) > 0.7), f"P@0.7 {res['p_at_0_7']}")
check(abs(res["mean_pml"] - np.mean(want_pml)) < 1e-9, f"mean PML {res['mean_pml']:.6f}")
lat = res["latency_ms"]
check(0 < lat["p50"] <= lat["p99"], f"latency p50 {lat['p50']:.2f} <= p99 {lat['p99']:.2f} ms")
again = json.loads(ok_run(osmi, "eval", "--model", model, "--dataset", ds, "--json", "--threads", "2"))
check([p["iou"] for p in again["per_sample"]] == got_iou and again["threads"] == 2, "--threads 2: same IoUs")
text = ok_run(osmi, "eval", "--model", model, "--dataset", ds)
check(f"{res['miou']:8.2f} %" in text and "P@0.5" in text and "mean PML" in text and "p99" in text,
      "text mode prints the table")

# ---- the error matrix ----
def variant(name, mutate=None, raw=None):
    """A copy of the dataset (files shared by absolute path) with dataset.json changed."""
    d = os.path.join(tmp, name)
    os.makedirs(d)
    meta = copy.deepcopy(META)
    for s in meta["samples"]:
        for k in ("image", "seg", "gt_mask", "points", "h_llp", "h_vci", "ova_feats"):
            if s.get(k):
                s[k] = os.path.join(ds, s[k])
    if mutate:
        mutate(meta)
    if raw is not None:
        with open(os.path.join(d, "dataset.json"), "w") as f:
            f.write(raw)
    else:
        write_json(d, meta)
    return d


def eval_fails(d, message, what, m=model):
    fails_with([osmi, "eval", "--model", m, "--dataset", d, "--json"], "osmi eval: " + message, what)


empty = os.path.join(tmp, "empty")
os.makedirs(empty)
eval_fails(empty, f"{empty}: no dataset.json (cannot open '{empty}/dataset.json')", "missing dataset.json")
d = variant("badjson", raw='{"format": "osmi-synth-v1", "width": 64,, }')
eval_fails(d, f"{d}/dataset.json: not valid JSON (parse error at byte 41)", "bad JSON")  # the 41st byte is the second comma
d = variant("fmt", lambda m: m.update(format="osmi-synth-v0"))
eval_fails(d, f'{d}/dataset.json: format "osmi-synth-v0" is not supported (this osmi reads "osmi-synth-v1")',
           "wrong format string")
d = variant("nofmt", lambda m: m.pop("format"))
eval_fails(d, f"{d}/dataset.json: missing key 'format'", "missing format")
d = variant("nofile", lambda m: m["samples"][2].update(image="nope/image.png"))
eval_fails(d, f"{d}/dataset.json: sample 's2': key 'image': file '{d}/nope/image.png' not found", "missing image file")
d = variant("noply", lambda m: m["samples"][1].update(points=os.path.join(ds, "s1/gone.ply")))
eval_fails(d, f"{d}/dataset.json: sample 's1': key 'points': file '{ds}/s1/gone.ply' not found", "missing PLY file")
d = variant("width", lambda m: m.update(width=W // 2))
eval_fails(d, f"{d}/dataset.json: width x height {W // 2}x{H} differs from the model's W x H {W}x{H}", "width mismatch")
d = variant("dos", lambda m: m.update(d_os=D_OS + 1))
eval_fails(d, f"{d}/dataset.json: d_os {D_OS + 1} differs from the model's d_os {D_OS}", "d_os mismatch")
d = variant("te", lambda m: m.update(text_encoder="ada-002"))
eval_fails(d, f"{d}/dataset.json: text_encoder 'ada-002' differs from the model's 'osmi-hash-v1'", "text_encoder mismatch")
d = variant("nopoly", lambda m: m["samples"][1].pop("gt_polygon"))
eval_fails(d, f"{d}/dataset.json: sample 's1': missing key 'gt_polygon'", "missing gt_polygon")
d = variant("camtype", lambda m: m["samples"][0].update(camera="1,2,3"))
eval_fails(d, f'{d}/dataset.json: sample \'s0\': key \'camera\': expected [x, y, z], got "1,2,3"', "camera of the wrong type")
d = variant("widthtype", lambda m: m.update(width="64"))
eval_fails(d, f'{d}/dataset.json: key \'width\': expected an integer 1..65536, got "64"', "width of the wrong type")
d = variant("polytype", lambda m: m["samples"][3].update(gt_polygon=[[1, 2], [3, "x"], [5, 6]]))
eval_fails(d, f"{d}/dataset.json: sample 's3': key 'gt_polygon': expected a number, got string", "gt_polygon with a string")
d = variant("polypad", lambda m: m["samples"][2].update(gt_polygon=[[-1, -1]] * 10))
eval_fails(d, f"{d}/dataset.json: sample 's2': key 'gt_polygon': no valid vertex (every row has a negative "
              "coordinate: -1 padding only)", "gt_polygon of padding rows only")
d = variant("dup", lambda m: m["samples"][3].update(id="s1"))
eval_fails(d, f"{d}/dataset.json: sample #3: key 'id': 's1' appears twice", "duplicate id")
d = variant("noid", lambda m: m["samples"][2].pop("id"))
eval_fails(d, f"{d}/dataset.json: sample #2: missing key 'id'", "missing id")
d = variant("nosamples", lambda m: m.update(samples=[]))
eval_fails(d, f"{d}/dataset.json: key 'samples': expected a non-empty array, got array of 0", "no samples")
d = variant("toplist", raw="[1, 2]")
eval_fails(d, f"{d}/dataset.json: top level must be a JSON object", "top level not an object")
d = variant("both", lambda m: m["samples"][4].update(instruction="Pick up the ball."))
eval_fails(d, "sample 's4': give h_llp or instruction, not both", "both instruction and h_llp")
d = variant("neither", lambda m: m["samples"][2].pop("instruction"))
eval_fails(d, "sample 's2': h_llp H.npy or instruction TEXT is required (instruction, [16])", "neither instruction nor h_llp")
d = variant("wordless", lambda m: m["samples"][3].update(description="  ...  "))
eval_fails(d, "sample 's3': description: text has no words to embed ('  ...  ')", "wordless description")
eval_fails(ds, "sample 's0': instruction: this model has no text encoder; pass the instruction's embedding as h_llp "
           "H.npy ([16] float32)", "texts with a model that has no text encoder", m=plain_model)
small = os.path.join(tmp, "small.png")
Image.fromarray(np.zeros((H // 2, W // 2, 3), np.uint8)).save(small)
d = variant("imgsize", lambda m: m["samples"][3].update(image=small))
eval_fails(d, f"sample 's3': image is {W // 2}x{H // 2}, dataset.json says {W}x{H}", "image of the wrong size")
small_mask = os.path.join(tmp, "small_mask.png")
Image.fromarray(np.zeros((H // 2, W // 2), np.uint8)).save(small_mask)
d = variant("masksize", lambda m: m["samples"][1].update(gt_mask=small_mask))
eval_fails(d, f"sample 's1': gt_mask {small_mask}: mask is {W // 2}x{H // 2}, the image is {W}x{H}", "GT mask of the wrong size")
d = variant("maskrgb", lambda m: m["samples"][1].update(gt_mask=os.path.join(ds, "s1/image.png")))
eval_fails(d, f"sample 's1': gt_mask {ds}/s1/image.png: expected an 8-bit single-channel mask, got 3 channel(s) of 8 bits",
           "RGB GT mask")
p = run(osmi, "eval", "--model", model)
check(p.returncode > 0 and p.stderr.strip() == "osmi eval: --dataset is required", f"--dataset required: {p.stderr.strip()!r}")

if not checks.failures and os.environ.get("OSMI_KEEP_TMP") != "1":
    shutil.rmtree(tmp, ignore_errors=True)
checks.exit()
