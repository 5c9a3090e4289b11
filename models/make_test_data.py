"""One command for a checkpoint + golden pair: DIR/{checkpoint,golden}.safetensors and DIR/config.json.

    /usr/bin/python3 models/make_test_data.py --config tiny --seed 20 -o tests/data/e2e_tiny
    /usr/bin/python3 models/make_test_data.py --config tiny --set use_seg=false --set d_sbae=32 --seed 21 -o DIR

`--set FIELD=JSON` overrides one config field (repeatable), e.g. for the §15 ablation variants.
The checkpoint uses --seed, the golden inputs use --seed + 1000 (so they differ from the checkpoint's
BN-calibration inputs, which use seed + 1 and seed + 2).
"""
from __future__ import annotations

import argparse
import json
import os
import sys

import torch

import make_checkpoint
import make_golden
from config import Config, ConfigError, load_config

GOLDEN_SEED_OFFSET = 1000


def apply_overrides(cfg: Config, settings) -> Config:
    raw = cfg.to_dict()
    for item in settings:
        field, sep, value = item.partition("=")
        if not sep:
            raise ConfigError(f"config: --set expects FIELD=JSON, got '{item}'")
        try:
            raw[field] = json.loads(value)
        except json.JSONDecodeError:
            raise ConfigError(f"config: --set {field}: '{value}' is not a JSON value") from None
    return Config.from_dict(raw)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description="Write DIR/checkpoint.safetensors and DIR/golden.safetensors.")
    ap.add_argument("--config", required=True, help="paper, demo, tiny or a JSON path")
    ap.add_argument("--seed", type=int, required=True)
    ap.add_argument("--dtype", default="f32", choices=sorted(make_checkpoint.DTYPE_NAMES))
    ap.add_argument("--set", action="append", default=[], metavar="FIELD=JSON",
                    help="override one config field, e.g. use_vci=false")
    ap.add_argument("-o", "--output-dir", required=True)
    args = ap.parse_args(argv)
    torch.set_num_threads(1)
    try:
        cfg = apply_overrides(load_config(args.config), args.set)
    except ConfigError as exc:
        print(f"make_test_data: {exc}", file=sys.stderr)
        return 2
    os.makedirs(args.output_dir, exist_ok=True)
    ckpt = os.path.join(args.output_dir, "checkpoint.safetensors")
    golden = os.path.join(args.output_dir, "golden.safetensors")
    config_path = os.path.join(args.output_dir, "config.json")
    with open(config_path, "w", encoding="utf-8") as fh:
        fh.write(cfg.to_json() + "\n")
    rc = make_checkpoint.main(["--config", config_path, "--seed", str(args.seed), "--dtype", args.dtype, "-o", ckpt])
    if rc:
        return rc
    return make_golden.main(["--checkpoint", ckpt, "--seed", str(args.seed + GOLDEN_SEED_OFFSET), "-o", golden])


if __name__ == "__main__":
    sys.exit(main())
