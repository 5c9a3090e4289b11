"""One command for a checkpoint + golden pair: DIR/checkpoint.safetensors and DIR/golden.safetensors.

    /usr/bin/python3 models/make_test_data.py --config tiny --seed 20 -o tests/data/e2e_tiny

The checkpoint uses --seed, the golden inputs use --seed + 1000 (so they differ from the checkpoint's
BN-calibration inputs, which use seed + 1 and seed + 2).
"""
from __future__ import annotations

import argparse
import os
import sys

import torch

import make_checkpoint
import make_golden

GOLDEN_SEED_OFFSET = 1000


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description="Write DIR/checkpoint.safetensors and DIR/golden.safetensors.")
    ap.add_argument("--config", required=True, help="paper, demo, tiny or a JSON path")
    ap.add_argument("--seed", type=int, required=True)
    ap.add_argument("--dtype", default="f32", choices=sorted(make_checkpoint.DTYPE_NAMES))
    ap.add_argument("-o", "--output-dir", required=True)
    args = ap.parse_args(argv)
    torch.set_num_threads(1)
    os.makedirs(args.output_dir, exist_ok=True)
    ckpt = os.path.join(args.output_dir, "checkpoint.safetensors")
    golden = os.path.join(args.output_dir, "golden.safetensors")
    rc = make_checkpoint.main(["--config", args.config, "--seed", str(args.seed), "--dtype", args.dtype, "-o", ckpt])
    if rc:
        return rc
    return make_golden.main(["--checkpoint", ckpt, "--seed", str(args.seed + GOLDEN_SEED_OFFSET), "-o", golden])


if __name__ == "__main__":
    sys.exit(main())
