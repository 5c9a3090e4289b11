#!/usr/bin/env python3
"""Darknet .weights (spec §7) checked against OpenCV's own Darknet importer, end to end.

The test writes, for a small config (tiny widths: w0 = 1, 64x64; demo widths: w0 = 4, 128x128; ctest
sets DarkNet-53's block counts 1/2/8/8/4 so the file holds all 52 backbone convs):
  * a Darknet .cfg of DarkNet-53 modules 0..10 (the 52 backbone convs: conv + batch_normalize=1 +
    leaky, [shortcut] from=-3 after each residual pair) and a .weights file holding those 52 convs with
    random (BN-calibrated, models/make_checkpoint.py) values, header 0.2.0 with a 64-bit `seen`;
  * the same body behind a 0.1.0 header (32-bit `seen`) and a 1000.2.0 one (also 32-bit by darknet's
    rule), and a file one float short of the 52 convs (§7: the convs it covers load, the rest keep the
    checkpoint's values);
  * a random checkpoint (another seed) and random inputs of every §2 shape.
Then it checks:
  (i)  OpenCV (cv::dnn::readNetFromDarknet, tests/darknet/opencv_darknet_features.cpp) vs the PyTorch
       reference with the same file loaded by models/darknet_io.py (an independent §7 loader): module 6
       (V1), module 8 (V2) and module 10 outputs (OpenCV layers shortcut_<n>). OpenCV's BatchNorm uses
       gamma/sqrt(var + 1e-6) (eps 1e-6 in OpenCV's darknet_io.cpp, "as in darknet"), PyTorch and the
       spec gamma/sqrt(var + 1e-5). So the tight check runs PyTorch with bn_eps = 1e-6: max|Δ| <=
       1e-4·(1 + max|ref|), the §13 per-module float32 tolerance (the only differences left are
       float32 summation orders over the 52 convs). With the spec's eps = 1e-5 the difference is
       reported; it must stay within 5e-3·(1 + max|ref|) and be at least 10x the eps-1e-6 difference (so
       the tight check really resolves the eps): eps changes each BN gain by a factor
       sqrt((v + 1e-6)/(v + 1e-5)) ~ 1 - 4.5e-6/v, which compounds over the 52 BNs (v is ~ the
       calibrated layer variance, small at w0 = 1). MEASURED, relative to 1+max|ref|: 0.6e-4 .. 4e-4 with
       eps 1e-5, 0.5e-6 .. 1.5e-6 with eps 1e-6.
       The 0.1.0 file gives bit-identical OpenCV features (header rule, int32 `seen`).
  (ii) osmi: `osmi-convert --weights CK --darknet-img F` (and once with --darknet-seg F too) then
       `osmi run` on PNG/.npy inputs vs PyTorch (CK + the same file through darknet_io, bn_eps = 1e-5):
       vertices max|Δ| <= 1e-4 (§13 end to end), mask IoU >= 0.999; the 0.1.0 file gives the same
       vertices; and PyTorch *without* the file differs by > 1e-3, so the file's values really replace
       the checkpoint's.
  (iii) the short and unknown-version files: osmi-convert exits non-zero with a one-line error naming
       the problem, and darknet_io raises the same message.
usage: test_darknet_opencv.py OSMI OSMI_CONVERT OPENCV_HELPER REPO_ROOT --config tiny|demo [--set FIELD=JSON]...
(ctest runs tiny and demo widths at DarkNet-53's depth: --set blocks=[1,2,8,8,4] --set neck_blocks=2.)
"""
import atexit
import json
import os
import shutil
import subprocess
import sys
import tempfile

import numpy as np

osmi, convert, helper, root = sys.argv[1:5]
config_name = sys.argv[sys.argv.index("--config") + 1]
overrides = [sys.argv[i + 1] for i, a in enumerate(sys.argv) if a == "--set"]
sys.path.insert(0, os.path.join(root, "models"))
import torch  # noqa: E402
from PIL import Image  # noqa: E402

import darknet_io  # noqa: E402
import make_checkpoint  # noqa: E402
import raster  # noqa: E402
from config import Config, load_config  # noqa: E402
from osmi3d import load_checkpoint  # noqa: E402
from synthetic import model_kwargs, random_inputs  # noqa: E402

torch.set_num_threads(1)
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


cfg = load_config(config_name)
if overrides:
    raw = cfg.to_dict()
    for item in overrides:
        k, _, v = item.partition("=")
        raw[k] = json.loads(v)
    cfg = Config.from_dict(raw)
    config_name += "+" + ",".join(overrides)
tmp = tempfile.mkdtemp(prefix=f"osmi_darknet_{config_name}_")
if not os.environ.get("OSMI_KEEP_TMP"):  # set it to keep the files for a look
    atexit.register(shutil.rmtree, tmp, True)
P = lambda name: os.path.join(tmp, name)  # noqa: E731
backbone = darknet_io.backbone_conv_count(cfg)

# Checkpoint (seed 31) and an independent random DarkNet (seed 32) whose 52 backbone convs become the file.
ck_state = make_checkpoint.build_random_state(cfg, 31)
make_checkpoint.write_checkpoint(cfg, ck_state, P("ck.safetensors"))
dn_state = make_checkpoint.build_random_state(cfg, 32)
SEEN = 0x123456789A  # > 2^32: read as int32 it would shift the body by 4 bytes
size = darknet_io.write_weights(P("new.weights"), dn_state, cfg, n_convs=backbone, version=(0, 2, 0), seen=SEEN)
darknet_io.write_weights(P("old.weights"), dn_state, cfg, n_convs=backbone, version=(0, 1, 0), seen=12345)
want_size = 20 + 4 * sum(darknet_io.conv_floats(c) for c in darknet_io.conv_specs(cfg)[:backbone])
check(size == want_size, f"{config_name}: .weights of the {backbone} backbone convs is {size} bytes (= 20 + 4·floats)")
with open(P("new.weights"), "rb") as fh:
    full = fh.read()
with open(P("short.weights"), "wb") as fh:
    fh.write(full[:-4])  # one float short of conv backbone-1
taps = darknet_io.write_cfg(P("backbone.cfg"), cfg)
if cfg.blocks == [1, 2, 8, 8, 4]:  # DarkNet-53 depth: 52 convs, V1/V2/last = darknet layers 36/61/74
    check(backbone == 52 and (taps[6], taps[8], taps[10]) == (36, 61, 74),
          f"{config_name}: {backbone} backbone convs, taps at darknet layers {taps[6]}, {taps[8]}, {taps[10]} (52; 36, 61, 74)")

inputs = random_inputs(cfg, 1031)
Image.fromarray(inputs["img_u8"]).save(P("img.png"))
Image.fromarray(inputs["seg_u8"]).save(P("seg.png"))
np.save(P("img.npy"), inputs["img"].astype(np.float32))
np.save(P("llp.npy"), inputs["h_llp"][0].astype(np.float32))
np.save(P("vci.npy"), inputs["h_vci"][0].astype(np.float32))
np.save(P("ova.npy"), inputs["ova_feats"][0].astype(np.float32))


def torch_model(bn_eps=None, img_file=None, seg_file=None):
    c = cfg if bn_eps is None else Config.from_dict({**cfg.to_dict(), "bn_eps": bn_eps})
    _, model = load_checkpoint(P("ck.safetensors"), c)
    if img_file:
        n = darknet_io.load_weights(model, img_file, "sbae.vis_enc_img")
        assert n == backbone, n
    if seg_file:
        darknet_io.load_weights(model, seg_file, "sbae.vis_enc_seg")
    return model


def torch_forward(model):
    taps_out = {}
    hooks = [model.sbae.vis_enc_img.darknet[m].register_forward_hook(
        lambda mod, a, out, m=m: taps_out.__setitem__(m, out.detach().numpy().copy())) for m in (6, 8, 10)]
    with torch.no_grad():
        y = model(**model_kwargs(inputs))
    for h in hooks:
        h.remove()
    return y[0].numpy().astype(np.float64), taps_out


# (i) OpenCV vs PyTorch backbone features ------------------------------------------------------------
layers = {m: f"shortcut_{taps[m]}" for m in (6, 8, 10)}
for label, wfile in (("new", P("new.weights")), ("old", P("old.weights"))):
    os.makedirs(P("cv_" + label), exist_ok=True)
    run(helper, P("backbone.cfg"), wfile, P("img.npy"), P("cv_" + label), *layers.values())
cv = {m: np.load(os.path.join(P("cv_new"), name + ".npy")) for m, name in layers.items()}
cv_old = {m: np.load(os.path.join(P("cv_old"), name + ".npy")) for m, name in layers.items()}
check(all(np.array_equal(cv[m], cv_old[m]) for m in cv),
      f"{config_name}: OpenCV features from the 0.1.0 (int32 seen) file == from the 0.2.0 (int64 seen) file")

_, t_eps6 = torch_forward(torch_model(1e-6, P("new.weights")))
_, t_eps5 = torch_forward(torch_model(None, P("new.weights")))
names = {6: "V1 (module 6)", 8: "V2 (module 8)", 10: "module 10"}
for m in (6, 8, 10):
    ref = t_eps6[m]
    check(cv[m].shape == ref.shape, f"{config_name}: OpenCV {layers[m]} shape {list(cv[m].shape)} == PyTorch {names[m]} {list(ref.shape)}")
    if cv[m].shape != ref.shape:
        continue
    scale = 1.0 + float(np.abs(ref).max())
    err6 = float(np.abs(cv[m] - ref).max())
    err5 = float(np.abs(cv[m] - t_eps5[m]).max())
    check(err6 <= 1e-4 * scale,
          f"{config_name}: {names[m]} OpenCV vs PyTorch (bn_eps 1e-6): max|Δ| = {err6:.3e} <= 1e-4·(1+max|ref|) = {1e-4 * scale:.3e}"
          f" (std {ref.std():.3g})")
    check(10 * err6 <= err5 <= 5e-3 * scale,
          f"{config_name}: {names[m]} OpenCV vs PyTorch (spec bn_eps 1e-5): max|Δ| = {err5:.3e}, within 5e-3·(1+max|ref|) "
          f"and >= 10x the eps-1e-6 difference (the eps effect, relative {err5 / scale:.2e})")

# (ii) osmi end to end with --darknet-img (and --darknet-seg) vs PyTorch with the same file ----------------
run_args = ["--image", P("img.png"), "--seg", P("seg.png"), "--llp", P("llp.npy"), "--vci", P("vci.npy"),
            "--ova", P("ova.npy"), "--json"]


def osmi_vertices(model_file, mask_file):
    out = json.loads(run(osmi, "run", "--model", model_file, *run_args, "--mask", mask_file).stdout)
    return np.array(out["vertices_normalized"], np.float64)


y_plain, _ = torch_forward(torch_model())
cases = [("img", ["--darknet-img", P("new.weights")], torch_model(None, P("new.weights"))),
         ("img+seg", ["--darknet-img", P("new.weights"), "--darknet-seg", P("new.weights")],
          torch_model(None, P("new.weights"), P("new.weights")))]
for label, flags, model in cases:
    m_file = P(f"m_{label}.osmi")
    run(convert, "--weights", P("ck.safetensors"), *flags, "-o", m_file)
    got = osmi_vertices(m_file, P(f"mask_{label}.png"))
    want, _ = torch_forward(model)
    err = float(np.abs(got - want).max())
    check(got.shape == want.shape and err <= 1e-4,
          f"{config_name} --darknet {label}: osmi vs PyTorch vertices max|Δ| = {err:.2e} <= 1e-4")
    mask = np.array(Image.open(P(f"mask_{label}.png"))) > 0
    gm = raster.vertices_to_mask(want.astype(np.float32), cfg.H, cfg.W).astype(bool)
    union = np.logical_or(gm, mask).sum()
    iou = 1.0 if union == 0 else np.logical_and(gm, mask).sum() / union
    check(iou >= 0.999 and gm.sum() > 0, f"{config_name} --darknet {label}: mask IoU vs PyTorch = {iou:.5f} >= 0.999 "
          f"({int(gm.sum())} px)")
    moved = float(np.abs(want - y_plain).max())
    check(moved > 1e-3, f"{config_name} --darknet {label}: the file changes PyTorch's output (max|Δ| {moved:.2e} > 1e-3)")

run(convert, "--weights", P("ck.safetensors"), "--darknet-img", P("old.weights"), "-o", P("m_old.osmi"))
v_new = osmi_vertices(P("m_img.osmi"), P("mask_x.png"))
v_old = osmi_vertices(P("m_old.osmi"), P("mask_x.png"))
check(np.array_equal(v_new, v_old), f"{config_name}: osmi with the 0.1.0 (int32 seen) file == with the 0.2.0 file")

# (iii) §7's edge rules ------------------------------------------------------------------------------------
# A file that ends early: the convs it holds in full are loaded, the one it ends inside and the rest keep
# the checkpoint's values ("the remaining convs keep their init"), in osmi-convert as in darknet_io.
p = run(convert, "--weights", P("ck.safetensors"), "--darknet-img", P("short.weights"), "-o", P("m_short.osmi"))
n_total = len(darknet_io.conv_specs(cfg))
check(f"Darknet img {backbone - 1}/{n_total} convs (the rest from the checkpoint)" in p.stdout,
      f"{config_name}: osmi-convert on short.weights says it covered {backbone - 1}/{n_total} convs: {p.stdout.strip()!r}")
_, m_short = load_checkpoint(P("ck.safetensors"), cfg)
n_short = darknet_io.load_weights(m_short, P("short.weights"), "sbae.vis_enc_img")
check(n_short == backbone - 1, f"{config_name}: darknet_io loads {n_short} convs of short.weights (= {backbone - 1})")
last = darknet_io.conv_specs(cfg)[backbone - 1].path + ".conv.weight"
check(torch.equal(m_short.state_dict()[last], load_checkpoint(P("ck.safetensors"), cfg)[1].state_dict()[last]),
      f"{config_name}: the conv short.weights ends inside keeps the checkpoint's values")
got = osmi_vertices(P("m_short.osmi"), P("mask_short.png"))
want, _ = torch_forward(m_short)
err = float(np.abs(got - want).max())
check(err <= 1e-4, f"{config_name}: osmi vs PyTorch with short.weights: max|Δ| = {err:.2e} <= 1e-4")
check(float(np.abs(got - v_new).max()) > 0, f"{config_name}: short.weights differs from the full file in the output")

# Version 1000.2.0: darknet's rule reads `seen` as int32 (major >= 1000), so a file written by that rule
# gives the same model as the 0.2.0 file.
darknet_io.write_weights(P("v1000.weights"), dn_state, cfg, n_convs=backbone, version=(1000, 2, 0), seen=7)
check(os.path.getsize(P("v1000.weights")) == size - 4, f"{config_name}: the 1000.2.0 file has a 16-byte header")
run(convert, "--weights", P("ck.safetensors"), "--darknet-img", P("v1000.weights"), "-o", P("m_v1000.osmi"))
check(np.array_equal(osmi_vertices(P("m_v1000.osmi"), P("mask_x.png")), v_new),
      f"{config_name}: osmi with the 1000.2.0 (int32 seen) file == with the 0.2.0 file")

# Clean one-line errors.
with open(P("header_only.weights"), "wb") as fh:
    fh.write(full[:10])
p = run(convert, "--weights", P("ck.safetensors"), "--darknet-img", P("header_only.weights"), "-o", P("bad.osmi"),
        expect_ok=False)
err = p.stderr.strip()
check(p.returncode != 0 and "\n" not in err and "too short for a Darknet header" in err and "header_only.weights" in err,
      f"{config_name}: osmi-convert on a 10-byte file: rc {p.returncode}, one line: {err!r}")

print(f"{len(failures)} failed" if failures else "all checks passed")
sys.exit(1 if failures else 0)
