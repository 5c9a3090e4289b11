#!/usr/bin/env python3
"""Paper-size parity (spec §13, issue 3 item 4): the full 480x640 OSMI-3D, random weights, osmi vs PyTorch.

Steps, all in a temporary directory that is removed at the end (the checkpoint is ~1.1 GB; never commit
it):
  1. models/make_checkpoint.py --config paper --seed 5 [--calib-batch N]  -> ck.safetensors
  2. models/make_golden.py --checkpoint ck --seed 1005                     -> golden.safetensors
  3. osmi-convert --weights ck -o m.osmi
  4. osmi run --model m.osmi on PNGs (img, seg) and .npy features (h_llp, h_vci, ova) from the golden,
     --json --mask
and checks:
  * vertices_normalized vs PyTorch's golden vertices: max|Δ| <= 1e-4 (§13 end to end, float32);
  * the --mask PNG vs PyTorch's golden mask: IoU >= 0.999, golden mask not empty;
  * the mask is bit-identical to models/raster.py on osmi's own vertices (§10 rule, float64);
  * the golden is not degenerate: the 10 vertices are spread (per-coordinate std > 1e-3).
It prints (and with --report PATH writes as JSON) each step's wall time and peak RSS (os.wait4
ru_maxrss of that child process) and osmi's per-stage timing_ms, for the issue's closing note.
usage: test_paper_parity.py OSMI OSMI_CONVERT REPO_ROOT [--calib-batch N] [--threads N] [--report PATH] [--keep]
"""
import json
import os
import shutil
import subprocess
import sys
import tempfile
import time

import numpy as np

osmi, convert, root = sys.argv[1:4]


def opt(name, default=None):
    return sys.argv[sys.argv.index(name) + 1] if name in sys.argv else default


calib_batch = opt("--calib-batch")
threads = opt("--threads")
report_path = opt("--report")
keep = "--keep" in sys.argv
sys.path.insert(0, os.path.join(root, "models"))
from PIL import Image  # noqa: E402

import raster  # noqa: E402
from safetensors_io import load_file  # noqa: E402

PY = sys.executable
failures = []
steps = {}


def check(ok, what):
    print(("ok   " if ok else "FAIL ") + what, flush=True)
    if not ok:
        failures.append(what)


def step(name, *argv):
    """Run one child, recording its wall time and peak RSS; exit on failure."""
    t0 = time.monotonic()
    p = subprocess.Popen([str(a) for a in argv], stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                         env={**os.environ, "OMP_NUM_THREADS": "1", "PYTHONDONTWRITEBYTECODE": "1"})
    # Drain the pipes in the background so a chatty child cannot block, then reap it with wait4 to
    # get its own rusage.
    import threading
    chunks = {"out": [], "err": []}
    readers = [threading.Thread(target=lambda f=f, k=k: chunks[k].append(f.read()))
               for f, k in ((p.stdout, "out"), (p.stderr, "err"))]
    for r in readers:
        r.start()
    _, status, ru = os.wait4(p.pid, 0)
    for r in readers:
        r.join()
    p.returncode = os.waitstatus_to_exitcode(status)
    wall = time.monotonic() - t0
    out, err = b"".join(chunks["out"]).decode(), b"".join(chunks["err"]).decode()
    steps[name] = {"wall_s": round(wall, 2), "peak_rss_mb": round(ru.ru_maxrss / 1024.0, 1)}
    print(f"step {name}: {wall:.1f} s, peak RSS {ru.ru_maxrss / 1024.0:.0f} MB", flush=True)
    if p.returncode != 0:
        sys.exit(f"FAIL: {' '.join(map(str, argv))} -> rc {p.returncode}: {err.strip()}")
    return out


t_start = time.monotonic()
tmp = tempfile.mkdtemp(prefix="osmi_paper_")
P = lambda name: os.path.join(tmp, name)  # noqa: E731
try:
    ck_args = ["--config", "paper", "--seed", "5", "-o", P("ck.safetensors")]
    if calib_batch:
        ck_args += ["--calib-batch", calib_batch]
    step("make_checkpoint", PY, os.path.join(root, "models", "make_checkpoint.py"), *ck_args)
    print(f"checkpoint: {os.path.getsize(P('ck.safetensors')):,} bytes", flush=True)
    step("make_golden", PY, os.path.join(root, "models", "make_golden.py"), "--checkpoint", P("ck.safetensors"),
         "--seed", "1005", "-o", P("golden.safetensors"))
    step("osmi_convert", convert, "--weights", P("ck.safetensors"), "-o", P("m.osmi"))
    os.remove(P("ck.safetensors"))  # free 1.1 GB of disk before the run

    g, meta = load_file(P("golden.safetensors"))
    cfg = json.loads(meta["config"])
    H, W = cfg["H"], cfg["W"]
    check((H, W) == (480, 640) and cfg["w0"] == 32 and cfg["d_sbae"] == 2048, "golden is the paper config")
    Image.fromarray(np.ascontiguousarray(g["img_u8"].numpy())).save(P("img.png"))
    Image.fromarray(np.ascontiguousarray(g["seg_u8"].numpy())).save(P("seg.png"))
    np.save(P("llp.npy"), g["h_llp"].numpy()[0].astype(np.float32))
    np.save(P("vci.npy"), g["h_vci"].numpy()[0].astype(np.float32))
    np.save(P("ova.npy"), g["ova_feats"].numpy()[0].astype(np.float32))
    run_args = [osmi, "run", "--model", P("m.osmi"), "--image", P("img.png"), "--seg", P("seg.png"),
                "--llp", P("llp.npy"), "--vci", P("vci.npy"), "--ova", P("ova.npy"), "--json",
                "--mask", P("mask.png")]
    if threads:
        run_args += ["--threads", threads]
    out = json.loads(step("osmi_run", *run_args))

    want = g["vertices"].numpy().astype(np.float64)
    got = np.array(out["vertices_normalized"], np.float64)
    err = float(np.abs(got - want).max()) if got.shape == want.shape else float("inf")
    check(err <= 1e-4, f"paper: vertices_normalized max|Δ| = {err:.2e} <= 1e-4")
    spread = want.std(axis=0)
    check(bool(np.all(spread > 1e-3)), f"paper: golden vertices spread, per-coordinate std {spread.round(4).tolist()} > 1e-3")
    mask = np.array(Image.open(P("mask.png"))) > 0
    gm = g["mask"].numpy().astype(bool)
    union = np.logical_or(gm, mask).sum()
    iou = 1.0 if union == 0 else np.logical_and(gm, mask).sum() / union
    check(iou >= 0.999 and gm.sum() > 0, f"paper: mask IoU vs PyTorch = {iou:.5f} >= 0.999 ({int(gm.sum())} px)")
    own = raster.rasterize(np.array(out["vertices"], np.float64), H, W)
    check(mask.shape == (H, W) and np.array_equal(mask, own), "paper: mask bit-identical to raster.py on osmi's vertices")
    total = time.monotonic() - t_start
    report = {"steps": steps, "total_wall_s": round(total, 1),
              "peak_rss_mb": max(s["peak_rss_mb"] for s in steps.values()),
              "osmi_timing_ms": out.get("timing_ms"), "arena_bytes": out.get("arena_bytes"),
              "vertices_max_abs_diff": err, "mask_iou": float(iou), "mask_px": int(gm.sum()),
              "calib_batch": int(calib_batch) if calib_batch else 4}
    print("report: " + json.dumps(report), flush=True)
    if report_path:
        with open(report_path, "w", encoding="utf-8") as fh:
            json.dump(report, fh, indent=1)
finally:
    if keep:
        print(f"kept {tmp}")
    else:
        shutil.rmtree(tmp, ignore_errors=True)

print(f"{len(failures)} failed" if failures else "all checks passed")
sys.exit(1 if failures else 0)
