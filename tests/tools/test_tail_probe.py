#!/usr/bin/env python3
"""bench/tail_probe and bench/noise_floor on the committed tiny model: tail_probe's JSON has the
model and its three floors with one time per run each, the slow-run counts are consistent
(`slow_beside_model` counts runs slow in both series, recomputed here from the samples), the
stream floor reads the session's working set; bad arguments get a one-line error and exit 2, an
unreadable model exit 1.
usage: test_tail_probe.py TAIL_PROBE NOISE_FLOOR OSMI_CONVERT CHECKPOINT"""
import json
import os
import subprocess
import sys
import tempfile

probe, floor, convert, ckpt = sys.argv[1:5]


def percentile(v, q):  # NumPy's default "linear" method, as the C++ tools
    s = sorted(v)
    pos = q * (len(s) - 1)
    lo = int(pos)
    hi = min(lo + 1, len(s) - 1)
    return s[lo] + (pos - lo) * (s[hi] - s[lo])


def fails(cmd, code, text):
    r = subprocess.run(cmd, capture_output=True, text=True)
    assert r.returncode == code, (cmd, r.returncode, r.stderr)
    lines = r.stderr.strip().splitlines()
    assert len(lines) == 1 and text in lines[0], (cmd, r.stderr)


with tempfile.TemporaryDirectory() as d:
    model = os.path.join(d, "tiny.osmi")
    subprocess.run([convert, "--weights", ckpt, "-o", model], check=True, capture_output=True)
    iters = 15
    r = subprocess.run([probe, model, "--iters", str(iters), "--warmup", "1"], capture_output=True, text=True)
    assert r.returncode == 0, r.stderr
    j = json.loads(r.stdout)
    assert j["iters"] == iters and j["threads"] == 1 and j["slow_factor"] == 1.3, j
    series = j["series"]
    assert list(series) == ["model", "register", "stream", "gemm_l2"], list(series)
    assert j["stream_bytes"] > 0 and j["stream_bytes"] % 64 == 0, j
    slow_model = [t > 1.3 * series["model"]["p50_ms"] for t in series["model"]["samples_ms"]]
    for name, s in series.items():
        v = s["samples_ms"]
        assert len(v) == iters and all(t > 0 for t in v), (name, v)
        assert s["reps"] >= 1, (name, s)
        assert abs(s["p50_ms"] - percentile(v, 0.5)) <= 1e-4 and abs(s["min_ms"] - min(v)) <= 1e-4, (name, s)
        slow = [t > 1.3 * s["p50_ms"] for t in v]
        assert s["slow"] == sum(slow), (name, s["slow"], slow)
        assert s["slow_beside_model"] == sum(a and b for a, b in zip(slow_model, slow)), (name, s)
    assert series["model"]["slow_beside_model"] == series["model"]["slow"], series["model"]

    fails([probe], 2, "usage: tail_probe MODEL.osmi")
    fails([probe, model, "--iters", "0"], 2, "--iters: expected a number in [1, 1e+07], got '0'")
    fails([probe, model, "--threads"], 2, "unknown or incomplete argument '--threads'")
    fails([probe, model, "--bogus", "1"], 2, "unknown or incomplete argument '--bogus'")
    fails([probe, os.path.join(d, "missing.osmi")], 1, "tail_probe: ")

    r = subprocess.run([floor, "--ms", "0.05", "--iters", "20"], capture_output=True, text=True)
    assert r.returncode == 0, r.stderr
    f = json.loads(r.stdout)
    assert f["iters"] == 20 and f["reps"] >= 1 and f["p50_ms"] > 0, f
    fails([floor, "--ms", "abc"], 2, "noise_floor: --ms: expected a number in [0.01, 1000], got 'abc'")
print("ok")
