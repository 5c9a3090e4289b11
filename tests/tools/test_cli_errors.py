#!/usr/bin/env python3
"""Bad input to the osmi CLI: every case must exit non-zero (not by a signal) with exactly one
line on stderr that names the problem (spec §16; issue 8's bad-input matrix grows from here)."""
import os
import subprocess
import sys
import tempfile

import numpy as np

osmi, root = sys.argv[1], sys.argv[2]
tmp = tempfile.mkdtemp()
good_pts = os.path.join(tmp, "pts.npy")
np.save(good_pts, np.random.default_rng(0).random((5, 2)))
bad_shape = os.path.join(tmp, "bad_shape.npy")
np.save(bad_shape, np.zeros((5, 3)))
nan_pts = os.path.join(tmp, "nan.npy")
a = np.zeros((4, 2)); a[2, 1] = np.nan
np.save(nan_pts, a)
int_pts = os.path.join(tmp, "int.npy")
np.save(int_pts, np.zeros((4, 2), np.int32))
garbage = os.path.join(tmp, "garbage.npy")
with open(garbage, "wb") as f:
    f.write(b"\x93NUMPY\x01\x00\xff\xffnot a header")
empty = os.path.join(tmp, "empty.osmi")
open(empty, "wb").close()
notmodel = os.path.join(tmp, "text.osmi")
with open(notmodel, "w") as f:
    f.write("hello, this is not a model file at all" * 10)

cases = [
    (["frobnicate"], "unknown command"),
    (["ot", "--source", good_pts], "--target is required"),
    (["ot", "--source", good_pts, "--target", good_pts, "--bogus"], "unknown flag --bogus"),
    (["ot", "--source", good_pts, "--target", good_pts, "--reg", "abc"], "--reg"),
    (["ot", "--source", good_pts, "--target", good_pts, "--reg", "-1"], "out of range"),
    (["ot", "--source", good_pts, "--target", good_pts, "--max-iters", "0"], "out of range"),
    (["ot", "--source", good_pts, "--target", good_pts, "--max-iters", "1.5"], "expected an integer"),
    (["ot", "--source", good_pts, "--target", good_pts, "--reg"], "missing value"),
    (["ot", "--source", bad_shape, "--target", good_pts], "expected shape [n,2]"),
    (["ot", "--source", nan_pts, "--target", good_pts], "non-finite"),
    (["ot", "--source", int_pts, "--target", good_pts], "not little-endian float32"),
    (["ot", "--source", garbage, "--target", good_pts], "runs past the end"),
    (["ot", "--source", os.path.join(tmp, "missing.npy"), "--target", good_pts], "cannot open"),
    (["info", empty], "empty.osmi"),
    (["info", notmodel], "text.osmi"),
    (["info", os.path.join(tmp, "nope.osmi")], "nope.osmi"),
    (["run", "--model", empty, "--image", "x.png", "--camera", "1,2"], "empty.osmi"),
    (["run", "--image", "x.png"], "--model is required"),
    (["run", "--model", empty, "--image", "x.png", "--threads", " 2"], "expected an integer"),
    (["run", "--model", empty, "--image", "x.png", "--budget-ms", "0x10"], "expected a finite decimal number"),
    (["ot", "--source", good_pts, "--target", good_pts, "--reg", " 0.1"], "expected a finite decimal number"),
    ([], "missing command"),
    (["bogus"], "unknown command 'bogus'"),
    (["run", "--model", empty, "--image", "x.png", "--threads", "0"], "--threads"),
    (["run", "--model", empty, "--image", "x.png", "--budget-ms", "nan"], "--budget-ms"),
]
failures = 0
for argv, needle in cases:
    p = subprocess.run([osmi] + argv, capture_output=True, text=True, timeout=60)
    lines = p.stderr.strip().splitlines()
    ok = p.returncode > 0 and len(lines) == 1 and needle in lines[0]
    print(f"{'ok  ' if ok else 'FAIL'} rc={p.returncode} {argv[:3]} -> {p.stderr.strip()!r}")
    failures += not ok
sys.exit(1 if failures else 0)
