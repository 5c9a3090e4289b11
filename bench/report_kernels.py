#!/usr/bin/env python3
"""Turns the Google Benchmark JSON of gemm_bench / conv_bench into bench/results/kernels.md.

Usage: report_kernels.py OUT.md OUT.json GEMM.json CONV.json [TORCH_BACKBONE.json]

TORCH_BACKBONE.json (bench/model_peer.py --part backbone) adds PyTorch to the backbone table: per
thread count its fastest variant's fastest run, as a rate over the same backbone FLOPs.

Rates are per-repetition maxima of GFLOP/s computed from *CPU time* of the timing thread when
threads == 1 (time slices lost to other processes on a shared machine do not count) and from
real time for threads > 1 (where CPU time of the main thread says nothing); `% peak` divides by
threads x the single-core FMA peak measured in the same binary (bench/peak_fma.h).
"""
import collections
import json
import platform
import subprocess
import sys


def load(path):
    with open(path) as f:
        return json.load(f)


def in_registration_order(benchmarks):
    """With --benchmark_enable_random_interleaving the JSON lists each benchmark when its last
    repetition ends, in a random order; the report's rows keep the order the binary registered
    them in (Google Benchmark's family_index / per_family_instance_index). A JSON without those
    fields keeps its own order (sorted() is stable)."""
    return sorted(benchmarks, key=lambda b: (b.get("family_index", 0), b.get("per_family_instance_index", 0)))


PEAK = {"avx512": 0.0, "avx2": 0.0}  # best single-core peaks seen by any of the binaries


def rates(doc):
    """name -> (best GFLOP/s, peak GFLOP/s, count) over repetitions. The peak is threads x the
    best single-core peak measured by either binary for the ISA the implementation runs (a probe
    that lost its core to another process must not inflate % of peak)."""
    out = collections.OrderedDict()
    for b in in_registration_order(doc["benchmarks"]):
        if b.get("run_type") == "aggregate" or "error_occurred" in b:
            continue
        name = b["name"].split("/real_time")[0]
        threads = int(b.get("threads", 1)) if "threads" not in b["name"] else int(b["name"].split("threads:")[1].split("/")[0])
        g = b["GFLOPS"]
        if threads == 1:
            g = g * b["real_time"] / b["cpu_time"]
        isa = "avx2" if any(f"/{i}_avx2/" in b["name"] for i in ("ours", "ours_winograd", "ours_winograd4")) else "avx512"
        peak1 = PEAK[isa] or b["peak_GFLOPS"] / max(threads, 1)
        best, peak, count = out.get(name, (0.0, peak1 * threads, b.get("count", 1)))
        out[name] = (max(best, g), peak, count)
    return out


def add_torch_backbone(rc, conv, torch_doc):
    """Adds backbone/pytorch/SHAPE/threads:N to rc from model_peer.py's rows. The FLOPs are the
    backbone rows' own (GFLOPS x real time of conv_bench's ours row at that thread count)."""
    flops = {}
    for b in conv["benchmarks"]:
        if b.get("run_type") == "aggregate" or not b["name"].startswith("backbone/ours_"):
            continue
        name = b["name"].split("/real_time")[0]
        _, _, shape, t = split(name)
        scale = {"ns": 1e-9, "us": 1e-6, "ms": 1e-3, "s": 1.0}[b.get("time_unit", "ns")]
        flops[t] = (shape, b["GFLOPS"] * 1e9 * b["real_time"] * scale, b["peak_GFLOPS"])
    best = {}
    for row in torch_doc["rows"]:
        t = int(row["threads"])
        best[t] = min(best.get(t, float("inf")), float(row["min_ms"]))
    for t, ms in best.items():
        if t in flops:
            shape, f, peak = flops[t]
            rc[f"backbone/pytorch/{shape}/threads:{t}"] = (f / (ms * 1e-3) / 1e9, peak, 1)


def split(name):
    # family/impl/shape/threads:N
    fam, impl, shape, thr = name.split("/")
    return fam, impl, shape, int(thr.split(":")[1])


def table(r, family, peers, isa="avx512", wino=False):
    """wino: also the Winograd rows (conv_bench's ours_winograd_* and ours_winograd4_*), whose GF/s
    count the direct convolution's FLOPs (effective rates: the Winograd path multiplies 4/9 as
    often, F(4x4, 3x3) 1/4), so their "% peak" can pass 100%."""
    rows = collections.OrderedDict()
    for name, (g, peak, count) in r.items():
        fam, impl, shape, t = split(name)
        if fam != family:
            continue
        rows.setdefault((shape, t), {})[impl] = (g, peak, count)
    # isa: the best ISA of the host, whose rows are "ours"; on an AVX2-only host (no ours_avx512
    # rows) the AVX2 rows are ours and the forced-AVX2 columns would repeat them.
    base, wbest, w2 = f"ours_{isa}", f"ours_winograd_{isa}", "ours_winograd_avx2"
    w4 = f"ours_winograd4_{isa}"
    lower = isa != "avx2"
    impls = [base] + ([wbest, w4] if wino else []) + (["ours_avx2"] + ([w2] if wino else []) if lower else []) + peers
    ratios = [(base, p) for p in peers] + ([(wbest, p) for p in peers] + [(wbest, base)] if wino else []) + \
             ([(w4, p) for p in peers] + [(w4, wbest)] if wino else [])
    short = lambda a: a.replace("ours_", "").replace(f"_{isa}", "")
    head = ["shape", "thr"] + [f"{i} GF/s" for i in impls] + \
           [f"{short(a) if a != base else 'ours'}/{(short(b) if b.startswith('ours_') else b) if b != base else 'direct'}" for a, b in ratios] + \
           ["ours % peak"] + (["winograd % peak (effective)", "winograd4 % peak (effective)"] if wino else []) + \
           (["avx2 % avx2-peak"] if lower else [])
    lines = ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    for (shape, t), d in rows.items():
        cells = [shape, str(t)]
        for i in impls:
            cells.append(f"{d[i][0]:.1f}" if i in d else "—")
        for a, b in ratios:
            cells.append(f"{d[a][0] / d[b][0]:.2f}×" if a in d and b in d else "—")
        cells.append(f"{100 * d[base][0] / d[base][1]:.0f}%" if base in d else "—")
        if wino:
            cells.append(f"{100 * d[wbest][0] / d[wbest][1]:.0f}%" if wbest in d else "—")
            cells.append(f"{100 * d[w4][0] / d[w4][1]:.0f}%" if w4 in d else "—")
        if lower:
            cells.append(f"{100 * d['ours_avx2'][0] / d['ours_avx2'][1]:.0f}%" if "ours_avx2" in d else "—")
        lines.append("| " + " | ".join(cells) + " |")
    return "\n".join(lines), rows


def probe_table(r, isa):
    """conv_bench's cache probes (probe/ours_ISA/LAYER@HxW/threads:N): a high-resolution layer on a
    16x smaller map that stays in the caches, against the full-size layer (conv/ours_ISA/LAYER) in
    the same run. Same channels and weights, so the rate ratio is what the full map's memory
    traffic costs the layer; its change from 1 to 2 threads is how much of the 2-thread scaling it
    takes."""
    lines = ["| layer | probe map | thr | full-size GF/s | probe GF/s | probe/full |", "|---|---|---|---|---|---|"]
    rows = collections.OrderedDict()
    for name, (g, _, _) in r.items():
        fam, impl, shape, t = split(name)
        if fam != "probe" or impl != f"ours_{isa}" or "@" not in shape:
            continue
        layer, hw = shape.split("@", 1)
        full = r.get(f"conv/{impl}/{layer}/threads:{t}")
        fg = full[0] if full else None
        rows[(layer, hw, t)] = (fg, g)
        lines.append(f"| {layer} | {hw} | {t} | " + (f"{fg:.1f}" if fg is not None else "—") + f" | {g:.1f} | "
                     + (f"{g / fg:.2f}×" if fg is not None else "—") + " |")
    return ("\n".join(lines) if rows else ""), rows


def main():
    out_md, out_json, gemm_path, conv_path = sys.argv[1:5]
    torch_backbone = load(sys.argv[5]) if len(sys.argv) > 5 else None
    gemm, conv = load(gemm_path), load(conv_path)
    # run_kernels.sh records its choice in the context (--benchmark_context).
    interleaved = all(d["context"].get("osmi_random_interleaving") == "true" for d in (gemm, conv))
    for isa in PEAK:
        PEAK[isa] = max(float(d["context"].get(f"fma_peak_{isa}_gflops_1core", 0)) for d in (gemm, conv))
    rg, rc = rates(gemm), rates(conv)
    if torch_backbone:
        add_torch_backbone(rc, conv, torch_backbone)
    # gemm_bench registers ours_avx512 only where the CPU has AVX-512.
    isa = "avx512" if any("/ours_avx512/" in n for n in rg) else "avx2"
    ctx = gemm["context"]
    try:
        commit = subprocess.check_output(["git", "rev-parse", "--short", "HEAD"], text=True).strip()
    except Exception:
        commit = "?"
    cpu = "?"
    try:
        for line in open("/proc/cpuinfo"):
            if line.startswith("model name"):
                cpu = line.split(":", 1)[1].strip()
                break
    except OSError:
        pass
    md = [
        "# Kernel benchmarks (generated by bench/run_kernels.sh — do not edit)",
        "",
        f"- commit `{commit}`, {ctx.get('date', '')}, host `{platform.node()}`, CPU `{cpu}`, "
        f"{ctx.get('num_cpus')} CPUs @ {ctx.get('mhz_per_cpu')} MHz (nominal), load average at start "
        f"{ctx.get('load_avg')}",
        f"- measured single-core FMA peak (best of gemm_bench / conv_bench, each best of 5 in thread CPU time): "
        + (f"AVX-512 {PEAK['avx512']:.1f} GFLOP/s, AVX2 {PEAK['avx2']:.1f} GFLOP/s "
           f"(this run: gemm_bench {float(gemm['context'].get('fma_peak_avx512_gflops_1core', 0)):.0f}, "
           f"conv_bench {float(conv['context'].get('fma_peak_avx512_gflops_1core', 0)):.0f} for AVX-512); "
           if isa == "avx512" else
           f"AVX2 {PEAK['avx2']:.1f} GFLOP/s (this CPU has no AVX-512: `ours` is the AVX2 path, and every "
           f"peer runs its AVX2 code); ")
        + 
        f"Eigen SIMD: {ctx.get('eigen_simd', '?')}; OpenBLAS kernels: {ctx.get('openblas_core', '?')} "
        "(its own choice for this CPU: `bench/openblas_env.sh` drops an inherited OPENBLAS_CORETYPE)",
        "- GF/s = best repetition; 1 thread from thread CPU time, 2 threads from wall time. "
        + ("Repetitions ran in random interleaved order (`--benchmark_enable_random_interleaving`), so the "
           "implementations in a row were sampled across the same stretch of time. "
           if interleaved else "") +
        "% peak = ours / (threads × single-core peak of the ISA used).",
        "- The machine is shared with other engineers' builds and tests: compare numbers within a row "
        + ("(sampled over the same stretch of time), not across runs." if interleaved else "(measured back to back), not across runs."),
        "",
        "## GEMM y = x·Wᵀ (m×n×k)",
        "",
    ]
    t, grows = table(rg, "gemm", ["onednn", "openblas", "eigen"], isa)
    md += [t, ""]
    md += ["## Convolutions at 480×640 (LeakyReLU fused; `count` = occurrences per DarkNet / fusion branch)", "",
           "`ours` is the direct implicit-GEMM convolution, `winograd` the F(2×2, 3×3) one the runtime uses for "
           "3×3 stride-1 convs by default (and its stride-2 variant, for the stride-2 convs from 64 input "
           "channels: `conv_winograd_pays`), `winograd4` the F(4×4, 3×3) one (stride 1), which the runtime "
           "uses instead on feature maps of at least 64 4×4 tiles (30×40 and up: `conv_winograd_tile`); their "
           "GF/s and % peak are effective (the direct convolution's FLOPs over their time: F(2×2, 3×3) "
           "multiplies 4/9 as often, 25/36 at stride 2, F(4×4, 3×3) 1/4, so they can pass 100%).", ""]
    t, crows = table(rc, "conv", ["opencv"], isa, wino=True)
    md += [t, ""]
    t, prows = probe_table(rc, isa)
    if t:
        md += ["## Cache probes: the high-resolution layers on a map that stays in cache", "",
               "The direct kernel on four of the layers above at a 16× smaller map (0.2–2.5 MB in and out "
               "instead of 3.7–39 MB), against the full-size row of the same run: same channels, so the same "
               "work per pixel. `probe/full` above 1 is what memory traffic costs the full-size layer (it "
               "runs at 1/ratio of the in-cache rate); where it grows from 1 to 2 threads, memory takes part "
               "of the second core's gain.", ""]
        md += [t, ""]
    bpeers = ["opencv"] + (["pytorch"] if torch_backbone else [])
    md += ["## Darknet-53 backbone (52 convs, 480×640), ours vs OpenCV DNN readNetFromDarknet"
           + (" and PyTorch" if torch_backbone else ""), "",
           "`winograd`: every Winograd conv as F(2×2, 3×3); `winograd4`: as the runtime runs them by "
           "default, F(4×4, 3×3) on the stride-1 maps from 30×40 up."
           + (f" `pytorch`: PyTorch {torch_backbone.get('torch', '?')} CPU on the same 52 convs of the "
              "models/ reference (bench/model_peer.py --part backbone, paper checkpoint), the fastest run of "
              "its fastest variant (eager, channels-last, jit-frozen channels-last) per thread count, as a "
              "rate over the same FLOPs." if torch_backbone else ""), ""]
    t, brows = table(rc, "backbone", bpeers, isa, wino=True)
    md += [t, ""]
    with open(out_md, "w") as f:
        f.write("\n".join(md) + "\n")
    with open(out_json, "w") as f:
        json.dump({"commit": commit, "context": ctx,
                   "gemm": {f"{k[0]}/t{k[1]}": v for k, v in grows.items()},
                   "conv": {f"{k[0]}/t{k[1]}": v for k, v in crows.items()},
                   "backbone": {f"{k[0]}/t{k[1]}": v for k, v in brows.items()},
                   "probe": {f"{k[0]}@{k[1]}/t{k[2]}": v for k, v in prows.items()},
                   "torch_backbone": torch_backbone}, f, indent=1)


if __name__ == "__main__":
    main()
