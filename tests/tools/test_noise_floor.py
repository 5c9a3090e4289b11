#!/usr/bin/env python3
"""bench/noise_floor: its JSON (calibrated repetitions, statistics consistent with each other) and
its one-line argument errors with exit code 2.
usage: test_noise_floor.py NOISE_FLOOR"""
import json
import subprocess
import sys

floor = sys.argv[1]
r = subprocess.run([floor, "--ms", "0.5", "--iters", "20"], capture_output=True, text=True)
assert r.returncode == 0, r.stderr
f = json.loads(r.stdout)
assert f["iters"] == 20 and f["reps"] >= 1, f
assert 0 < f["min_ms"] <= f["p50_ms"] <= f["p99_ms"] <= f["p999_ms"] <= f["max_ms"], f
# The JSON has 4 decimals: at 0.5 ms each figure is within 1e-4 relative of the one it prints.
assert abs(f["p99_over_p50"] - f["p99_ms"] / f["p50_ms"]) <= 1e-3, f
for args, text in ((["--ms", "abc"], "noise_floor: --ms: expected a number in [0.01, 1000], got 'abc'"),
                   (["--iters", "5"], "noise_floor: --iters: expected a number in [10, 1e+07], got '5'"),
                   (["--ms"], "noise_floor: unknown or incomplete argument '--ms'")):
    r = subprocess.run([floor, *args], capture_output=True, text=True)
    lines = r.stderr.strip().splitlines()
    assert r.returncode == 2 and len(lines) == 1 and text in lines[0], (args, r.returncode, r.stderr)
print("ok")
