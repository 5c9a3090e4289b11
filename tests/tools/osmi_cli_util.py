"""Shared pieces of the CLI contract tests (tests/tools/test_*_cli.py): checkpoint metadata
rewriting without torch, running the binaries, and a check list that reports every failure."""
import json
import struct
import subprocess
import sys

import numpy as np


def read_header(path):
    with open(path, "rb") as f:
        n = struct.unpack("<Q", f.read(8))[0]
        return json.loads(f.read(n)), f.read()


def checkpoint_config(path):
    header, _ = read_header(path)
    return json.loads(header["__metadata__"]["config"])


def with_metadata(src, dst, **extra):
    """A copy of checkpoint `src` whose __metadata__ gains `extra` (tensor data unchanged)."""
    header, body = read_header(src)
    header["__metadata__"] = dict(header.get("__metadata__", {}), **extra)
    raw = json.dumps(header).encode()
    raw += b" " * (-len(raw) % 8)
    with open(dst, "wb") as f:
        f.write(struct.pack("<Q", len(raw)) + raw + body)
    return dst


def run(*argv, timeout=600):
    return subprocess.run([str(a) for a in argv], capture_output=True, text=True, timeout=timeout)


def ok_run(*argv, timeout=600):
    p = run(*argv, timeout=timeout)
    if p.returncode != 0:
        sys.exit(f"FAIL: {' '.join(map(str, argv))} -> rc {p.returncode}: {p.stderr.strip()}")
    return p.stdout


def sinkhorn_cost(src, dst, reg, num_iter_max=1000, stop_thr=1e-9):
    """Spec §11 in numpy float64 (POT's sinkhorn_log schedule), independent of the C++ kernel."""
    src, dst = np.asarray(src, np.float64), np.asarray(dst, np.float64)
    c = np.sqrt(((src[:, None, :] - dst[None, :, :]) ** 2).sum(-1))
    n1, n2 = c.shape
    log_a, log_b = np.full(n1, -np.log(n1)), np.full(n2, -np.log(n2))
    m = -c / reg
    f, g = np.zeros(n1), np.zeros(n2)

    def lse(z, axis):
        zmax = z.max(axis=axis, keepdims=True)
        return (zmax + np.log(np.exp(z - zmax).sum(axis=axis, keepdims=True))).squeeze(axis)

    for it in range(num_iter_max):
        g = log_b - lse(m + f[:, None], 0)
        f = log_a - lse(m + g[None, :], 1)
        if it % 10 == 0:
            col = np.exp(m + f[:, None] + g[None, :]).sum(0)
            if np.linalg.norm(col - np.exp(log_b)) < stop_thr:
                break
    return float((c * np.exp(m + f[:, None] + g[None, :])).sum())


class Checks:
    def __init__(self):
        self.failures = []

    def check(self, ok, what):
        print(("ok   " if ok else "FAIL ") + what)
        if not ok:
            self.failures.append(what)

    def fails_with(self, argv, message, what):
        """Non-zero exit (not a signal) and exactly `message` as the one stderr line."""
        p = run(*argv)
        lines = p.stderr.strip().splitlines()
        self.check(p.returncode > 0 and lines == [message], f"{what}: rc {p.returncode}, stderr {p.stderr.strip()!r}"
                   + ("" if lines == [message] else f" (want {message!r})"))

    def exit(self):
        print(f"{len(self.failures)} failed" if self.failures else "all checks passed")
        sys.exit(1 if self.failures else 0)
