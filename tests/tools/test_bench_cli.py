#!/usr/bin/env python3
"""osmi bench on the committed tiny model: the optimized kernels report the ISA in use (the one
forced with OSMI_ISA), --reference-kernels reports the reference path, both report the session's
extra memory, the thread count / pinning options reach the report, and whether the DarkNets run
side by side (default plan, 2 threads) or not (one thread, or osmi-convert --sequential-plan).
--json also carries every run's total and per-stage times, and --host-floors the noise floors
timed between inferences.
usage: test_bench_cli.py OSMI OSMI_CONVERT CHECKPOINT"""
import json
import os
import subprocess
import sys
import tempfile

osmi, convert, ckpt = sys.argv[1:4]
with tempfile.TemporaryDirectory() as d:
    model = os.path.join(d, "tiny.osmi")
    subprocess.run([convert, "--weights", ckpt, "-o", model], check=True, capture_output=True)

    def bench(*extra, isa="scalar"):
        env = dict(os.environ, OSMI_ISA=isa)
        r = subprocess.run([osmi, "bench", "--model", model, "--iters", "5", "--warmup", "1", "--json", *extra],
                           env=env, capture_output=True, text=True)
        assert r.returncode == 0, r.stderr
        return json.loads(r.stdout)

    j = bench()
    assert j["isa"] == "scalar" and j["kernels"] == "optimized", j
    # Every run's time per stage, for the stages the p50s name; one thread runs the stages one
    # after another inside the run, so in each run they sum to at most its total.
    stages = j["stage_samples_ms"]
    assert sorted(stages) == sorted(j["stage_p50_ms"]) and len(stages) >= 5, j
    for name, v in stages.items():
        assert len(v) == j["iters"] and all(t > 0 for t in v), (name, v)
        assert sorted(v)[len(v) // 2] == j["stage_p50_ms"][name], (name, v)  # 5 runs: the middle one
    for i, total in enumerate(j["samples_ms"]):
        assert sum(v[i] for v in stages.values()) <= total, (i, total, stages)
    # By default the 3x3 stride-1 convs run as Winograd: their weights are transformed at create.
    assert j["conv3x3"] == "winograd" and j["session_converted_weight_bytes"] > 0, j
    # --host-floors: as many more inferences, each followed by a run of each fixed-work floor.
    # Every figure is recomputed here from the samples (slow: over 1.3x the series' p50).
    j = bench("--host-floors")
    h = j["host_floors"]
    assert h["slow_factor"] == 1.3 and h["stream_bytes"] > 0 and h["stream_bytes"] % 64 == 0, h
    assert sorted(h["series"]) == ["gemm_l2", "model", "register", "stream"], h["series"].keys()
    slow_model = [t > 1.3 * h["series"]["model"]["p50_ms"] for t in h["series"]["model"]["samples_ms"]]
    for name, s in h["series"].items():
        v = sorted(s["samples_ms"])
        assert s["runs"] == len(v) == j["iters"] and v[0] > 0 and s["reps"] >= 1, (name, s)
        assert (s["min_ms"], s["p50_ms"], s["max_ms"]) == (v[0], v[2], v[-1]), (name, s)  # 5 runs
        slow = [t > 1.3 * s["p50_ms"] for t in s["samples_ms"]]
        assert s["slow"] == sum(slow), (name, s)
        assert s["slow_beside_model"] == sum(a and b for a, b in zip(slow, slow_model)), (name, s)
    assert h["series"]["model"]["reps"] == 1, h
    r = subprocess.run([osmi, "bench", "--model", model, "--iters", "3", "--host-floors"], capture_output=True, text=True)
    assert r.returncode == 0 and "host floors (3 runs" in r.stdout and "gemm_l2" in r.stdout, r.stdout + r.stderr
    # With --direct-conv a pre-packed file on the optimized kernels converts nothing at create.
    j = bench("--direct-conv")
    assert j["conv3x3"] == "direct" and j["session_converted_weight_bytes"] == 0, j
    assert j["concurrent_branches"] is False, j  # one thread
    j = bench("--threads", "2", "--pin")
    assert j["threads"] == 2 and j["pinned_workers"] is True, j
    # osmi-convert's default plan lets a 2-thread session run the two DarkNets side by side...
    assert j["concurrent_branches"] is True, j
    # ...and --sequential-plan does not (a smaller arena, checked by the runtime itself).
    seq = os.path.join(d, "tiny_seq.osmi")
    subprocess.run([convert, "--weights", ckpt, "--sequential-plan", "-o", seq], check=True, capture_output=True)
    r = subprocess.run([osmi, "bench", "--model", seq, "--iters", "3", "--threads", "2", "--json"],
                       capture_output=True, text=True)
    assert r.returncode == 0, r.stderr
    js = json.loads(r.stdout)
    assert js["concurrent_branches"] is False and js["arena_bytes"] < j["arena_bytes"], (js, j)
    # --lock-memory locks what the runs read, and the report says which weights those are and
    # what the process has locked (VmLck): at least the arena, unless mlock locks nothing here
    # (AddressSanitizer makes it a no-op). Where the limit is too small the error names it.
    r = subprocess.run([osmi, "bench", "--model", model, "--iters", "3", "--json", "--lock-memory", "--prefault"],
                       env=dict(os.environ, OSMI_ISA="scalar"), capture_output=True, text=True)
    if r.returncode != 0:
        assert "RLIMIT_MEMLOCK" in r.stderr, r.stderr
    else:
        j = json.loads(r.stdout)
        assert j["lock_memory"] is True and j["prefault"] is True, j
        assert 0 < j["weights_read_bytes"] <= j["weights_bytes"], j
        if j["locked_bytes"] > 0:
            assert j["locked_bytes"] >= j["arena_bytes"], j
    j = bench()
    assert j["lock_memory"] is False and j["locked_bytes"] in (-1, 0), j
    j = bench("--reference-kernels")
    assert j["isa"] == "scalar-reference" and j["kernels"] == "reference", j
    # ...while the reference kernels need the packed weights unpacked once.
    assert j["session_converted_weight_bytes"] > 0, j
    r = subprocess.run([osmi, "bench", "--model", model, "--reference-kernels", "--threads", "2"],
                       capture_output=True, text=True)
    assert r.returncode != 0 and "reference_kernels are single-threaded" in r.stderr, r.stderr
print("ok")
