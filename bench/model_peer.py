#!/usr/bin/python3
"""PyTorch 1.13 CPU peer for the whole model (issue 4): the models/ reference OSMI3D on the same
checkpoint and the same inputs as `osmi bench`, B = 1, at its best on this build.

"At its best", per issue 4: every variant runs in a child process whose OPENBLAS_NUM_THREADS,
OMP_NUM_THREADS and MKL_NUM_THREADS equal the thread count *before* torch is imported (this
build's nn.Linear goes through OpenBLAS, whose threads ignore torch.set_num_threads), with
OMP_WAIT_POLICY=PASSIVE (OpenMP and OpenBLAS workers otherwise spin against each other on 2
cores), torch.inference_mode() and eval() (dropout off). Three variants are timed and the report
takes the fastest: `eager` (contiguous NCHW), `channels_last` (model and image inputs in
channels-last memory format, oneDNN's preferred convolution layout) and `frozen`
(torch.jit.trace + torch.jit.freeze + optimize_for_inference on the channels-last model, which
folds BN into the convs and pre-packs oneDNN weights). Each variant is warmed up (2 runs), then
timed for `--runs` runs; the median is reported in ms.

`--part backbone` times the image DarkNet's modules 0-10 alone (the 52 Darknet-53 convs that
bench/conv_bench.cpp's backbone rows chain, residual adds included) on `img`, the peer of the
issue's "backbone >= 1.4x PyTorch" target; the checkpoint's weights are used the same way.

Usage: model_peer.py --checkpoint paper.safetensors [--part model|backbone] [--threads 1,2] [--runs 5]
                     [--json out.json]
"""
import argparse
import json
import os
import subprocess
import sys
import time

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))


def inputs_for(cfg, torch):
    """Deterministic preprocessed inputs of the shapes spec §2-§3 give (values do not change the work)."""
    g = torch.Generator().manual_seed(0)
    x = {"img": torch.rand(1, 3, cfg.H, cfg.W, generator=g),
         "seg": torch.rand(1, 3, cfg.H, cfg.W, generator=g),
         "h_llp": torch.randn(1, cfg.d_llp, generator=g),
         "h_vci": torch.randn(1, cfg.d_vci, generator=g),
         "ova_feats": torch.randn(1, cfg.N_near, cfg.d_os, generator=g)}
    return x


def module_for(model, part, torch):
    """The module to time and its input names: the whole model, or the image DarkNet-53 body."""
    if part == "model":
        return model, model.input_names()

    class Backbone(torch.nn.Module):  # modules 0-10: Darknet-53 without the YOLOv3 head convs
        def __init__(self, convs):
            super().__init__()
            self.convs = torch.nn.Sequential(*convs)

        def forward(self, img):
            return self.convs(img)

    return Backbone(model.sbae.vis_enc_img.darknet[:11]).eval(), ["img"]


def run_child(checkpoint, threads, runs, variants, part="model"):
    import warnings

    import torch
    warnings.filterwarnings("ignore", category=torch.jit.TracerWarning)  # the shape checks become constants
    sys.path.insert(0, os.path.join(ROOT, "models"))
    from osmi3d import load_checkpoint

    torch.set_num_threads(threads)
    cfg, model = load_checkpoint(checkpoint)
    model.eval()
    model, names = module_for(model, part, torch)
    base = inputs_for(cfg, torch)
    out = []
    for variant in variants:
        x = {n: base[n] for n in names}
        m = model
        note = ""
        with torch.no_grad():  # not inference_mode: jit.freeze cannot take inference tensors as weights
            if variant in ("channels_last", "frozen"):
                m = model.to(memory_format=torch.channels_last)
                x = {n: (v.contiguous(memory_format=torch.channels_last) if v.dim() == 4 else v)
                     for n, v in x.items()}
            if variant == "frozen":
                args = tuple(x[n] for n in names)

                class Positional(torch.nn.Module):  # trace wants positional inputs
                    def __init__(self, inner):
                        super().__init__()
                        self.inner = inner

                    def forward(self, *a):
                        return self.inner(**dict(zip(names, a)))

                traced = torch.jit.trace(Positional(m).eval(), args, check_trace=False)
                frozen = torch.jit.freeze(traced)
                try:
                    m_run = torch.jit.optimize_for_inference(frozen)
                except RuntimeError as exc:  # keep the frozen module; say why
                    m_run, note = frozen, f"optimize_for_inference failed: {str(exc).splitlines()[0][:120]}"
        if variant == "frozen":
            call = lambda: m_run(*args)  # noqa: E731
        else:
            call = lambda: m(**x)  # noqa: E731
        times = []
        with torch.no_grad() if variant == "frozen" else torch.inference_mode():
            for i in range(2 + runs):
                t = time.perf_counter()
                y = call()
                dt = time.perf_counter() - t
                if i >= 2:
                    times.append(dt)
        times.sort()
        out.append({"variant": variant, "part": part, "threads": threads, "runs": runs, "median_ms": 1e3 * times[len(times) // 2],
                    "min_ms": 1e3 * times[0], "out_shape": list(y.shape), "note": note})
        print(f"pytorch {variant:<13} threads {threads}: median {out[-1]['median_ms']:.1f} ms "
              f"(min {out[-1]['min_ms']:.1f}, {runs} runs)", file=sys.stderr, flush=True)
    return out


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--checkpoint", required=True)
    ap.add_argument("--threads", default="1,2")
    ap.add_argument("--runs", type=int, default=5)
    ap.add_argument("--variants", default="eager,channels_last,frozen")
    ap.add_argument("--part", choices=("model", "backbone"), default="model")
    ap.add_argument("--json")
    ap.add_argument("--child", type=int, help=argparse.SUPPRESS)
    args = ap.parse_args()
    variants = args.variants.split(",")
    if args.child:
        print(json.dumps(run_child(args.checkpoint, args.child, args.runs, variants, args.part)))
        return 0
    rows = []
    for t in (int(v) for v in args.threads.split(",")):
        env = dict(os.environ, OPENBLAS_NUM_THREADS=str(t), OMP_NUM_THREADS=str(t), MKL_NUM_THREADS=str(t),
                   OMP_WAIT_POLICY="PASSIVE")
        res = subprocess.run([sys.executable, os.path.abspath(__file__), "--checkpoint", args.checkpoint,
                              "--child", str(t), "--runs", str(args.runs), "--variants", args.variants,
                              "--part", args.part],
                             env=env, stdout=subprocess.PIPE, check=True, text=True)
        rows += json.loads(res.stdout.strip().splitlines()[-1])
    import torch
    doc = {"torch": torch.__version__, "part": args.part, "rows": rows}
    text = json.dumps(doc, indent=1)
    if args.json:
        with open(args.json, "w") as f:
            f.write(text + "\n")
    else:
        print(text)
    return 0


if __name__ == "__main__":
    sys.exit(main())
