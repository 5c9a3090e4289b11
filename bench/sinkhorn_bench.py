#!/usr/bin/python3
"""POT peer for bench/sinkhorn_bench.cpp: ot.bregman.sinkhorn_log on the same problems.

The problems come from the LCG of bench/sinkhorn_problems.h, reproduced exactly with Python
integers, so POT sees the same point sets (uniform weights, Euclidean cost, reg 0.01,
numItermax 1000, stopThr 1e-9). NumPy runs single-threaded (OPENBLAS_NUM_THREADS=1 is set before
numpy is imported; these 10x10 products would not use threads anyway). Reports the median time
per problem over 64 problems x 3 rounds, in microseconds, and the mean loss (a cross-check
against the C++ side). Usage: sinkhorn_bench.py [--n 10] [--json out.json]
"""
import argparse
import json
import os
import time
import warnings

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")
os.environ.setdefault("OMP_NUM_THREADS", "1")
import numpy as np  # noqa: E402
import ot  # noqa: E402

MASK = (1 << 64) - 1


def problem(n1, n2, index):
    s = (0x9E3779B97F4A7C15 * (index + 1)) & MASK
    vals = []
    for _ in range(2 * (n1 + n2)):
        s = (s * 6364136223846793005 + 1442695040888963407) & MASK
        vals.append((s >> 11) * (1.0 / 9007199254740992.0))
    src = np.array(vals[: 2 * n1]).reshape(n1, 2)
    dst = np.array(vals[2 * n1:]).reshape(n2, 2)
    cost = np.sqrt(((src[:, None, :] - dst[None, :, :]) ** 2).sum(-1))
    return np.full(n1, 1.0 / n1), np.full(n2, 1.0 / n2), cost


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--n", type=int, default=10)
    ap.add_argument("--problems", type=int, default=64)
    ap.add_argument("--json")
    args = ap.parse_args()
    probs = [problem(args.n, args.n, i) for i in range(args.problems)]
    warnings.filterwarnings("ignore")  # "did not converge": expected at 1000 iterations
    times, losses = [], []
    for rnd in range(3):
        for a, b, c in probs:
            t = time.perf_counter()
            plan = ot.bregman.sinkhorn_log(a, b, c, 0.01, numItermax=1000, stopThr=1e-9)
            times.append(time.perf_counter() - t)
            if rnd == 0:
                losses.append(float((plan * c).sum()))
    times.sort()
    out = {"pot": ot.__version__, "n": args.n, "median_us": 1e6 * times[len(times) // 2],
           "mean_loss": float(np.mean(losses))}
    if args.json:
        with open(args.json, "w") as f:
            json.dump(out, f, indent=1)
    print(json.dumps(out))


if __name__ == "__main__":
    main()
