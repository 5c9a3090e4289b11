"""Write a golden file: random inputs of every §2 shape, the model's output and debug intermediates.

    /usr/bin/python3 models/make_golden.py --checkpoint CK.safetensors --seed S -o GOLDEN.safetensors

The model runs in eval mode, float32, 1 thread. Tensor names in the output (all F32 unless noted):
  img, seg           [1,3,H,W]   preprocessed inputs (seg only if use_seg)
  img_u8, seg_u8     [H,W,3] U8  the raw RGB frames they were preprocessed from (§3)
  h_llp, h_vci       [1,d]       unit-norm (h_vci only if use_vci)
  ova_feats          [1,N_near,d_os] (only if use_ova)
  vertices           [N_q,2]     Ŷ, (u, v) in (0,1), batch dim dropped
  mask               [H,W] U8    §10 even-odd mask of `vertices` at H x W, values 0/1
  dbg.<name>         intermediates with batch dim: dbg.img.V1..V3, dbg.seg.V1..V3, dbg.F_img, dbg.F_seg,
                     dbg.X0, dbg.h_ova, dbg.M, dbg.S_a, dbg.Z, dbg.P ([h'w',d], no batch), dbg.Mem, dbg.T
__metadata__: config (JSON), seed, format = "osmi-golden-1".
"""
from __future__ import annotations

import argparse
import sys

import numpy as np
import torch

from config import ConfigError
from osmi3d import load_checkpoint
from raster import vertices_to_mask
from safetensors_io import SafetensorsError, save_file
from synthetic import model_kwargs, random_inputs

GOLDEN_FORMAT = "osmi-golden-1"


def compute_golden(cfg, model, seed: int) -> dict:
    inputs = random_inputs(cfg, seed)
    with torch.no_grad():
        y, dbg = model(**model_kwargs(inputs), return_intermediates=True)
    vertices = y[0].contiguous()
    out = {k: torch.from_numpy(v) for k, v in inputs.items()}
    out["vertices"] = vertices
    out["mask"] = torch.from_numpy(vertices_to_mask(vertices.numpy(), cfg.H, cfg.W).astype(np.uint8))
    for k, v in dbg.items():
        out["dbg." + k] = v.contiguous()
    return out


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description="Write OSMI-3D golden inputs/outputs for a checkpoint.")
    ap.add_argument("--checkpoint", required=True)
    ap.add_argument("--seed", type=int, required=True)
    ap.add_argument("-o", "--output", required=True)
    args = ap.parse_args(argv)
    torch.set_num_threads(1)
    try:
        cfg, model = load_checkpoint(args.checkpoint)
        golden = compute_golden(cfg, model, args.seed)
        save_file(golden, args.output, {"config": cfg.to_json(), "seed": str(args.seed), "format": GOLDEN_FORMAT})
    except (ConfigError, SafetensorsError, ValueError) as exc:
        print(f"make_golden: {exc}", file=sys.stderr)
        return 2
    except OSError as exc:
        print(f"make_golden: cannot write '{args.output}': {exc.strerror}", file=sys.stderr)
        return 2
    return 0


if __name__ == "__main__":
    sys.exit(main())
