#!/usr/bin/python3
"""PyTorch 1.13 CPU peer for bench/attention_bench.cpp: the same MHA / core / layer shapes.

Configured at its best, as issue 4 prescribes for this build: with Debian's torch, nn.Linear runs
through OpenBLAS, whose threads ignore torch.set_num_threads, so OPENBLAS_NUM_THREADS (and
OMP_NUM_THREADS, MKL_NUM_THREADS) are set to the thread count *before* torch is imported (one
subprocess per count), OMP_WAIT_POLICY=PASSIVE keeps OpenMP and OpenBLAS workers from spinning
against each other on 2 cores, and every call runs under torch.inference_mode() on modules in
eval() (dropout off). Each case is warmed up, then timed until 1.5 s or 400 runs: the median is
reported, in ms. Usage: transformer_bench.py [--threads N] [--json out.json]
"""
import argparse
import json
import os
import subprocess
import sys
import time


def run_child(threads):
    import torch
    import torch.nn as nn

    torch.set_num_threads(threads)
    torch.manual_seed(0)

    def timeit(fn):
        for _ in range(5):
            fn()
        samples = []
        start = time.perf_counter()
        while len(samples) < 400 and time.perf_counter() - start < 1.5:
            t = time.perf_counter()
            fn()
            samples.append(time.perf_counter() - t)
        samples.sort()
        return 1e3 * samples[len(samples) // 2]

    results = []

    def add(kind, name, ms):
        results.append({"kind": kind, "name": name, "threads": threads, "ms": ms})

    with torch.inference_mode():
        # nn.MultiheadAttention at attention_bench's shapes; positions added as SeqTR does.
        for name, lq, lk, e, pos in [
            ("sbae_self_300x300_e2048", 300, 300, 2048, False),
            ("sbae_cross_300x1_e2048", 300, 1, 2048, False),
            ("otvp_enc_self_300x300_e256", 300, 300, 256, True),
            ("otvp_dec_self_10x10_e256", 10, 10, 256, True),
            ("otvp_dec_cross_10x300_e256", 10, 300, 256, True),
        ]:
            m = nn.MultiheadAttention(e, 8, batch_first=True).eval()
            x = torch.randn(1, lq, e)
            kv = x if lq == lk else torch.randn(1, lk, e)
            qp = torch.randn(1, lq, e)
            kp = qp if lq == lk else torch.randn(1, lk, e)
            if pos:
                f = lambda: m(x + qp, kv + kp, kv, need_weights=False)
            else:
                f = lambda: m(x, kv, kv, need_weights=False)
            add("mha", name, timeit(f))

        # Attention core: softmax(q k^T / sqrt(dh)) v over 8 heads (no projections).
        for name, dh in [("300x300_h8_dh256", 256), ("300x300_h8_dh32", 32)]:
            q, k, v = (torch.randn(8, 300, dh) for _ in range(3))
            scale = dh ** -0.5
            add("core", name, timeit(lambda: torch.softmax((q @ k.transpose(1, 2)) * scale, -1) @ v))

        # OTVP encoder layer (SeqTR TransformerEncoderLayerWithPositionEmbedding).
        enc = nn.TransformerEncoderLayer(256, 8, 1024, batch_first=True).eval()
        z, p = torch.randn(1, 300, 256), torch.randn(1, 300, 256)

        def encoder():
            q = z + p
            y = enc.norm1(z + enc.self_attn(q, q, z, need_weights=False)[0])
            return enc.norm2(y + enc.linear2(torch.relu(enc.linear1(y))))

        add("layer", "otvp_encoder", timeit(encoder))

        # OTVP decoder layer (DETR-style, positions on q/k).
        dec = nn.TransformerDecoderLayer(256, 8, 1024, batch_first=True).eval()
        t, qpos = torch.randn(1, 10, 256), torch.randn(1, 10, 256)
        mem, mpos = torch.randn(1, 300, 256), torch.randn(1, 300, 256)

        def decoder():
            q = t + qpos
            y = dec.norm1(t + dec.self_attn(q, q, t, need_weights=False)[0])
            y = dec.norm2(y + dec.multihead_attn(y + qpos, mem + mpos, mem, need_weights=False)[0])
            return dec.norm3(y + dec.linear2(torch.relu(dec.linear1(y))))

        add("layer", "otvp_decoder", timeit(decoder))

        # SBAE layer: the stock nn.TransformerDecoderLayer (spec §4.6), 300 queries, 1 memory token.
        sb = nn.TransformerDecoderLayer(2048, 8, 1024, batch_first=True).eval()
        x, m1 = torch.randn(1, 300, 2048), torch.randn(1, 1, 2048)
        add("layer", "sbae_decoder", timeit(lambda: sb(x, m1)))
    return results


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--threads", type=int)
    ap.add_argument("--json")
    args = ap.parse_args()
    if args.threads:
        print(json.dumps(run_child(args.threads)))
        return
    results = []
    for n in (1, 2):
        env = dict(os.environ, OMP_NUM_THREADS=str(n), OPENBLAS_NUM_THREADS=str(n),
                   MKL_NUM_THREADS=str(n), OMP_WAIT_POLICY="PASSIVE")
        out = subprocess.run([sys.executable, __file__, "--threads", str(n)], env=env, check=True,
                             capture_output=True, text=True).stdout
        results += json.loads(out.strip().splitlines()[-1])
    import torch
    meta = {"torch": torch.__version__, "results": results}
    if args.json:
        with open(args.json, "w") as f:
            json.dump(meta, f, indent=1)
    for r in results:
        print(f"{r['kind']:6s} {r['name']:30s} t{r['threads']}  {r['ms']:9.3f} ms")


if __name__ == "__main__":
    main()
