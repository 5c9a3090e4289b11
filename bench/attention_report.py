#!/usr/bin/python3
"""Regenerates bench/results/attention.md (+ attention.json): runs bench/attention_bench and
bench/sinkhorn_bench (Google Benchmark) and their peers bench/transformer_bench.py (PyTorch 1.13)
and bench/sinkhorn_bench.py (POT) on this machine in interleaved rounds (ours, peer, ours,
peer, ...), so that slow drifts of a shared machine's load hit both sides alike, and reports
the median over rounds; then writes the ratio tables and the issue-4 target checks.

Usage: bench/attention_report.py [--build build/simd-attn] [--reps 5] [--min-time 0.5] [--name attention]
--name writes bench/results/NAME.md / NAME.json (another host's run, e.g. attention_zen5, leaves the
reference machine's report alone; attention_notes.md is appended to the reference report only).
An inherited OPENBLAS_CORETYPE / OPENBLAS_L2_SIZE is dropped so PyTorch's OpenBLAS picks its own
kernels for this CPU (bench/openblas_env.sh says why).
"""
import argparse
import json
import os
import platform
import subprocess
import sys

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))


def gbench(binary, min_time, flt=None):
    cmd = [binary, "--benchmark_format=json", f"--benchmark_min_time={min_time}"]
    if flt:
        cmd.append(f"--benchmark_filter={flt}")
    out = json.loads(subprocess.run(cmd, check=True, capture_output=True, text=True).stdout)
    return out["context"], {b["run_name"].replace("/real_time", ""): b for b in out["benchmarks"]}


def median(xs):
    xs = sorted(xs)
    return xs[len(xs) // 2] if len(xs) % 2 else 0.5 * (xs[len(xs) // 2 - 1] + xs[len(xs) // 2])


def merge_rounds(rounds):
    """Per benchmark: the round whose real_time is the median (keeps its counters)."""
    out = {}
    for name in rounds[0]:
        runs = sorted((r[name] for r in rounds if name in r), key=lambda b: b["real_time"])
        out[name] = runs[len(runs) // 2]
    return out


def ms(b):
    scale = {"ns": 1e-6, "us": 1e-3, "ms": 1.0, "s": 1e3}[b["time_unit"]]
    return b["real_time"] * scale


def machine():
    try:
        for line in open("/proc/cpuinfo"):
            if line.startswith("model name"):
                return line.split(":", 1)[1].strip() + f", {os.cpu_count()} logical CPUs"
    except OSError:
        pass
    return platform.processor()


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--build", default=os.path.join(ROOT, "build", "simd-attn"))
    ap.add_argument("--reps", type=int, default=5)
    ap.add_argument("--min-time", type=float, default=0.5)
    ap.add_argument("--name", default="attention")
    args = ap.parse_args()
    for v in ("OPENBLAS_CORETYPE", "OPENBLAS_L2_SIZE"):
        os.environ.pop(v, None)
    if os.environ.get("OSMI_BENCH_OPENBLAS_CORETYPE"):
        os.environ["OPENBLAS_CORETYPE"] = os.environ["OSMI_BENCH_OPENBLAS_CORETYPE"]
    commit = subprocess.run(["git", "-C", ROOT, "rev-parse", "--short", "HEAD"],
                            capture_output=True, text=True).stdout.strip()
    dirty = subprocess.run(["git", "-C", ROOT, "status", "--porcelain", "kernels", "bench"],
                           capture_output=True, text=True).stdout.strip()
    att_rounds, sk_rounds, torch_rounds, pot_rounds = [], [], [], []
    tmp = os.path.join(ROOT, "bench", "results", ".attention_torch.json")
    for rnd in range(args.reps):
        print(f"round {rnd + 1}/{args.reps}", file=sys.stderr)
        actx, a = gbench(os.path.join(args.build, "bench", "attention_bench"), args.min_time)
        att_rounds.append(a)
        subprocess.run([sys.executable, os.path.join(ROOT, "bench", "transformer_bench.py"), "--json", tmp],
                       check=True, capture_output=True, text=True)
        torch_rounds.append(json.load(open(tmp)))
        os.remove(tmp)
        sctx, s = gbench(os.path.join(args.build, "bench", "sinkhorn_bench"), args.min_time, "10x10")
        sk_rounds.append(s)
        pot_rounds.append(json.loads(subprocess.run(
            [sys.executable, os.path.join(ROOT, "bench", "sinkhorn_bench.py")], check=True,
            capture_output=True, text=True).stdout.strip().splitlines()[-1]))
    att, sk = merge_rounds(att_rounds), merge_rounds(sk_rounds)
    pot = dict(pot_rounds[0], median_us=median([p["median_us"] for p in pot_rounds]))
    torch_res = {"torch": torch_rounds[0]["torch"], "results": []}
    for i, r in enumerate(torch_rounds[0]["results"]):
        torch_res["results"].append(dict(r, ms=median([t["results"][i]["ms"] for t in torch_rounds])))
    peaks = {"avx512": float(actx.get("fma_peak_avx512_gflops_1core", 0)),
             "avx2": float(actx.get("fma_peak_avx2_gflops_1core", 0))}
    # peak_GFLOPS counters carry each run's own measurement: use the median round's.
    for isa in ("avx512", "avx2"):
        key = f"core/300x300_h8_dh32/{isa}/t1"
        if all(key in r for r in att_rounds):
            peaks[isa] = median([r[key]["peak_GFLOPS"] for r in att_rounds])
    peer = {(r["kind"], r["name"], r["threads"]): r["ms"] for r in torch_res["results"]}

    lines = ["# Attention, transformer layers and Sinkhorn: osmi vs peers", "",
             f"Generated by `bench/attention_report.py` (do not edit by hand). Machine: {machine()}; "
             f"commit {commit}{' (+ uncommitted changes in kernels/ or bench/)' if dirty else ''}; "
             f"PyTorch {torch_res['torch']}, POT {pot['pot']}. Measured single-core FMA peak: "
             f"AVX-512 {peaks['avx512']:.1f} GFLOP/s, AVX2 {peaks['avx2']:.1f} GFLOP/s (bench/peak_fma.h); "
             "% peak = GFLOP/s / (threads x that peak for the ISA used). Times are medians of "
             f"{args.reps} interleaved rounds (ours, then the peers, per round; wall clock). The FMA peak is "
             "measured at the start of each attention_bench run (the median round's value is shown); on "
             "a shared, loaded machine it drops with the load, which keeps % peak honest.", "",
             "## Fused MHA, attention core, transformer layers (float32)", "",
             "PyTorch peer: `bench/transformer_bench.py` (OPENBLAS_NUM_THREADS = OMP_NUM_THREADS = "
             "torch.set_num_threads = threads, OMP_WAIT_POLICY=PASSIVE, inference_mode, eval). "
             "ratio = PyTorch time / ours (AVX-512). GFLOP/s counts the module's model FLOPs (spec §8).", "",
             "| kernel | shape | threads | ours AVX-512 ms | ours AVX2 ms | PyTorch ms | ratio | GFLOP/s (AVX-512) | % peak (AVX-512) | % peak (AVX2) |",
             "|---|---|---|---|---|---|---|---|---|---|"]
    for key in sorted({k.rsplit("/", 2)[0] for k in att}, key=lambda s: (s.split("/")[0], s)):
        kind, name = key.split("/", 1)
        for t in (1, 2):
            a5, a2 = att.get(f"{key}/avx512/t{t}"), att.get(f"{key}/avx2/t{t}")
            if not a5:
                continue
            p = peer.get((kind, name, t))
            g5 = a5["GFLOPS"]  # the counter is already GFLOP/s
            # Each row against the peak measured in the same run (peak_GFLOPS = threads x peak).
            pk5 = 100 * g5 / a5["peak_GFLOPS"] if a5["peak_GFLOPS"] else float("nan")
            pk2 = 100 * a2["GFLOPS"] / a2["peak_GFLOPS"] if a2 and a2["peak_GFLOPS"] else float("nan")
            lines.append(f"| {kind} | {name} | {t} | {ms(a5):.3f} | {ms(a2):.3f} | "
                         f"{p:.3f} | {p / ms(a5):.2f}x | {g5:.1f} | {pk5:.0f}% | {pk2:.0f}% |" if p else
                         f"| {kind} | {name} | {t} | {ms(a5):.3f} | {ms(a2):.3f} | - | - | {g5:.1f} | {pk5:.0f}% | {pk2:.0f}% |")
    lines += ["", "sbae_cross (one memory token) takes the exact lk = 1 shortcut (attention.h): its "
              "GFLOP/s is effective (nominal 2.5 GMAC), not executed; so is that of layer/sbae_decoder, "
              "which contains it (hence > 100% of peak there).", "",
              "## Sinkhorn 10x10, 1000 iterations, float64 (reg 0.01, tol 1e-9)", "",
              f"Same 64 problems on both sides (bench/sinkhorn_problems.h). Mean loss: POT {pot['mean_loss']:.12f}, "
              f"sinkhorn_log_ref {float(sctx.get('mean_loss_10x10_ref', 'nan')):.12f}.", "",
              "| implementation | time per problem (us) | vs POT | vs scalar reference |", "|---|---|---|---|"]
    ref_us = ms(sk["sinkhorn_f64/10x10/ref"]) * 1e3
    rows = [("POT 0.8 ot.bregman.sinkhorn_log (python)", pot["median_us"])]
    names = [("sinkhorn_log_ref (scalar reference)", "sinkhorn_f64/10x10/ref"),
             ("Eigen (plain log-domain)", "sinkhorn_f64/10x10/eigen"),
             ("ours AVX-512", "sinkhorn_f64/10x10/ours_avx512"), ("ours AVX2", "sinkhorn_f64/10x10/ours_avx2"),
             ("ours scalar", "sinkhorn_f64/10x10/ours_scalar")]
    for label, key in names:
        if key in sk:
            rows.append((label, ms(sk[key]) * 1e3))
    for isa in ("avx512", "avx2", "scalar"):
        key = f"sinkhorn_f64/10x10/batch64_{isa}"
        if key in sk:
            rows.append((f"ours batched x64, {isa} (per problem)", ms(sk[key]) * 1e3 / 64))
    for isa in ("avx512", "avx2"):
        key = f"sinkhorn_f32/10x10/ours_{isa}"
        if key in sk:
            rows.append((f"ours float32, {isa}", ms(sk[key]) * 1e3))
    for label, us in rows:
        lines.append(f"| {label} | {us:.1f} | {pot['median_us'] / us:.0f}x | {ref_us / us:.2f}x |")
    best = ms(sk["sinkhorn_f64/10x10/ours_avx512"]) * 1e3
    lines += ["", "## Issue 4 targets", "",
              f"* Sinkhorn 10x10 f64 >= 200x POT: {pot['median_us'] / best:.0f}x "
              f"({'met' if pot['median_us'] / best >= 200 else 'MISSED'}); >= 3x scalar reference: "
              f"{ref_us / best:.1f}x ({'met' if ref_us / best >= 3 else 'MISSED'}).", ""]
    out = os.path.join(ROOT, "bench", "results", args.name + ".md")
    notes = os.path.join(ROOT, "bench", "results", "attention_notes.md")
    with open(out, "w") as f:
        f.write("\n".join(lines) + "\n")
        if args.name == "attention" and os.path.exists(notes):
            f.write("\n" + open(notes).read())
    with open(os.path.join(ROOT, "bench", "results", args.name + ".json"), "w") as f:
        json.dump({"commit": commit, "machine": machine(), "peaks": peaks,
                   "attention": {k: ms(v) for k, v in att.items()},
                   "sinkhorn_us": {k: ms(v) * 1e3 for k, v in sk.items()}, "torch": torch_res, "pot": pot},
                  f, indent=1)
    print(open(out).read())


if __name__ == "__main__":
    main()
