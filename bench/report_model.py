#!/usr/bin/python3
"""Writes bench/results/NAME.md + NAME.json (default model) from one bench/run_model.sh run: osmi bench (paper
config, B = 1) and the PyTorch peer (best of its variants) at each thread count, with the MAC count
of models/count.py and the FMA peak measured in the same run. % of peak = MACs·2 / latency /
(threads × single-core peak of the ISA osmi ran). With several alternating rounds (run_model.sh's
OSMI_MODEL_ROUNDS), each side's best round counts and every round's own ratio is listed too."""
import argparse
import json
import re
import subprocess
import sys


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--peak", required=True)
    ap.add_argument("--osmi", nargs="+", required=True)
    ap.add_argument("--torch", nargs="+", required=True,
                    help="model_peer.py JSONs: one for all --osmi files, or one per --osmi file, "
                         "paired in order (one alternating round of run_model.sh each)")
    ap.add_argument("--count", required=True)
    ap.add_argument("--load", nargs=2, default=["?", "?"])
    ap.add_argument("--config", default="paper")
    ap.add_argument("--md", required=True)
    ap.add_argument("--json", required=True)
    a = ap.parse_args()
    # The probe runs before and after the timed runs; a probe that shared its core with another
    # process reads low and would inflate every % of peak, so the best one counts.
    # gemm_bench prints "avx512 X GFLOP/s, avx2 Y GFLOP/s", or "avx2 Y GFLOP/s (no AVX-512 ...)"
    # on a CPU without AVX-512, where the AVX2 path is the one osmi runs.
    text = open(a.peak).read()
    probes = re.findall(r"avx512 ([0-9.]+) GFLOP/s, avx2 ([0-9.]+) GFLOP/s", text)
    probes += [(None, p) for p in re.findall(r"peak: avx2 ([0-9.]+) GFLOP/s \(no AVX-512", text)]
    if not probes:
        sys.exit(f"report_model.py: no FMA peak in {a.peak}")
    peak = {"avx2": max(float(p[1]) for p in probes)}
    if any(p[0] is not None for p in probes):
        peak["avx512"] = max(float(p[0]) for p in probes if p[0] is not None)
    macs = json.load(open(a.count))["macs"]
    torch_docs = [json.load(open(p)) for p in a.torch]
    if len(torch_docs) not in (1, len(a.osmi)):
        sys.exit(f"report_model.py: {len(a.osmi)} --osmi files need 1 or {len(a.osmi)} --torch files, got {len(torch_docs)}")
    # One round = one osmi bench run and the PyTorch run paired with it, at one thread count.
    rounds = {}
    for i, path in enumerate(a.osmi):
        o = json.load(open(path))
        t = o["threads"]
        peers = [r for r in torch_docs[i if len(torch_docs) > 1 else 0]["rows"] if r["threads"] == t]
        if not peers:
            sys.exit(f"report_model.py: no PyTorch run at {t} threads to pair with {path}")
        if o["isa"] not in peak:
            sys.exit(f"report_model.py: osmi ran {o['isa']}, the probe measured only {sorted(peak)}")
        rounds.setdefault(t, []).append((o, peers))
    rows = []
    gflop = 2.0 * macs / 1e9
    for t, rs in sorted(rounds.items()):
        # Each side's best round: a round that shared the host with a busy neighbour reads slow.
        osmi_ms = [o["steady_ms"]["p50"] for o, _ in rs]
        torch_ms = [min(r["median_ms"] for r in peers) for _, peers in rs]
        o = rs[osmi_ms.index(min(osmi_ms))][0]
        isa = o["isa"]
        core_peak = peak[isa]
        variants = {}
        for _, peers in rs:
            for r in peers:
                variants[r["variant"]] = min(variants.get(r["variant"], float("inf")), r["median_ms"])
        best_variant = min(variants, key=variants.get)
        best_ms = variants[best_variant]
        ours = min(osmi_ms)
        rows.append({"threads": t, "isa": isa, "osmi_p50_ms": ours, "osmi_iters": o["iters"],
                     "rounds": len(rs), "osmi_p50_ms_per_round": osmi_ms, "torch_best_ms_per_round": torch_ms,
                     "speedup_per_round": [p / q for p, q in zip(torch_ms, osmi_ms)],
                     "torch_best_ms": best_ms, "torch_best_variant": best_variant,
                     "torch_variants_ms": variants,
                     "speedup_vs_torch": best_ms / ours,
                     "osmi_pct_peak": 100.0 * gflop / (ours / 1e3) / (t * core_peak),
                     "torch_pct_peak": 100.0 * gflop / (best_ms / 1e3) / (t * core_peak),
                     "core_peak_gflops": core_peak, "commit": o.get("build_commit", "?")})
    try:
        cpu = subprocess.run(["sh", "-c", "grep -m1 'model name' /proc/cpuinfo | cut -d: -f2"],
                             capture_output=True, text=True).stdout.strip()
    except OSError:
        cpu = "?"
    # The OpenBLAS kernels PyTorch's nn.Linear ran (gemm_bench's probe line, same environment:
    # bench/openblas_env.sh lets OpenBLAS choose for the CPU).
    cores = re.findall(r"^openblas core: (\S+)", text, re.M)
    openblas_core = cores[0] if cores else "?"
    doc = {"config": a.config, "openblas_core": openblas_core, "macs": macs, "peak_gflops_1core": peak, "torch": torch_docs[0]["torch"], "cpu": cpu,
           "loadavg_before": a.load[0], "loadavg_after": a.load[1], "rows": rows}
    with open(a.json, "w") as f:
        json.dump(doc, f, indent=1)
        f.write("\n")
    lines = [f"# Whole model, {a.config} config (generated by bench/run_model.sh — do not edit)", "",
             f"- commit `{rows[0]['commit']}`, CPU `{cpu}`, load average before {a.load[0]} / after {a.load[1]}",
             f"- {macs / 1e9:.2f} GMAC per sample (models/count.py, spec §8), B = 1; single-core FMA peak "
             f"measured in the same run (best of {len(probes)} probes, before and after): "
             + (f"AVX-512 {peak['avx512']:.1f}, " if "avx512" in peak else "no AVX-512 on this CPU, ")
             + f"AVX2 {peak['avx2']:.1f} GFLOP/s",
             f"- PyTorch {torch_docs[0]['torch']} CPU at its best (bench/model_peer.py): the fastest of eager, "
             "channels-last and jit-frozen channels-last, OPENBLAS/OMP threads = thread count, OMP_WAIT_POLICY=PASSIVE, "
             f"OpenBLAS kernels {openblas_core}",
             "- latency: osmi p50 of `osmi bench` steady-state runs; PyTorch median of its timed runs; "
             "% peak = 2·MACs / latency / (threads × single-core peak)",
             f"- {max(r['rounds'] for r in rows)} alternating round(s) per thread count (osmi, then PyTorch, "
             "in each): the table takes each side's best round; `per round` is each round's own ratio", "",
             "| threads | osmi ms | PyTorch ms (variant) | osmi / PyTorch speed | per round | osmi % peak | PyTorch % peak |",
             "|---|---|---|---|---|---|---|"]
    for r in rows:
        lines.append(f"| {r['threads']} | {r['osmi_p50_ms']:.1f} | {r['torch_best_ms']:.1f} ({r['torch_best_variant']}) "
                     f"| {r['speedup_vs_torch']:.2f}× | " + ", ".join(f"{x:.2f}×" for x in r["speedup_per_round"])
                     + f" | {r['osmi_pct_peak']:.0f}% | {r['torch_pct_peak']:.0f}% |")
    lines += ["", "All PyTorch variants (best median ms over the rounds): " + "; ".join(
        f"{r['threads']} thr: " + ", ".join(f"{k} {v:.0f}" for k, v in r["torch_variants_ms"].items()) for r in rows), ""]
    with open(a.md, "w") as f:
        f.write("\n".join(lines))


if __name__ == "__main__":
    main()
