"""PyTorch evaluation of a checkpoint on an osmi-synth-v1 dataset (issue 6; spec §10 metrics, §11 PML).

Per sample: the model's 10 vertices -> §10 even-odd mask at the original 128x128 resolution (raster.py),
IoU against the GT mask PNG (> 127), empty union = 1; mIoU = mean of IoUs; P@k counts IoU > k strictly;
all in %. Mean PML = §11 Sinkhorn cost <C, P~> (float64, POT's log-domain schedule, reg = the config's
pml_reg) between the predicted normalised vertices and gt_polygon / [W, H].

Baselines, which need no model:
* `largest`: the GT polygon of the scene's largest visible object (by mask area, from the dataset's
  per-sample "objects" list), i.e. ignore the instruction;
* `mean`: the index-wise mean GT polygon (normalised) of MEAN_POLYGON_COUNT generated train samples with
  seed MEAN_POLYGON_SEED, i.e. ignore the image too.

CLI: /usr/bin/python3 models/evaluate.py --weights W.safetensors --dataset DIR [--json]
     /usr/bin/python3 models/evaluate.py --baseline largest|mean --dataset DIR [--json]
"""
from __future__ import annotations

import argparse
import json
import os
import sys
from typing import Dict, List, Optional, Sequence

import numpy as np
import torch

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
import synth_data  # noqa: E402
from metrics import iou, miou, precision_at  # noqa: E402
from raster import rasterize, vertices_to_mask  # noqa: E402
from sinkhorn import sinkhorn_cost  # noqa: E402

MEAN_POLYGON_SEED = 12345
MEAN_POLYGON_COUNT = 1024
DEFAULT_PML_REG = 0.01
BATCH = 32


def batch_inputs(samples: List[Dict], names: Sequence[str]) -> Dict[str, torch.Tensor]:
    per = [synth_data.model_inputs(s) for s in samples]
    return {n: torch.from_numpy(np.stack([p[n] for p in per])) for n in names}


def predict(model, samples: List[Dict]) -> np.ndarray:
    """Normalised vertices [N, 10, 2] (float32, the model's output) for every sample."""
    model.eval()
    out = []
    with torch.no_grad():
        for i in range(0, len(samples), BATCH):
            out.append(model(**batch_inputs(samples[i:i + BATCH], model.input_names())).numpy())
    return np.concatenate(out)


def score(pred_uv: np.ndarray, samples: List[Dict], width: int, height: int, pml_reg: float,
          with_pml: bool = True) -> Dict:
    ious, pmls = [], []
    scale = np.array([width, height], np.float64)
    for uv, s in zip(pred_uv, samples):
        ious.append(iou(vertices_to_mask(uv, height, width), s["mask"]))
        if with_pml:
            gt = torch.from_numpy(np.asarray(s["gt_polygon"], np.float64) / scale)
            gt = gt[(gt >= 0).all(dim=1)]  # §11: drop SeqTR's -1 padding rows (as pml_loss does)
            pmls.append(float(sinkhorn_cost(torch.from_numpy(np.asarray(uv, np.float64)), gt, pml_reg)[0]))
    res = {"n": len(samples), "miou": 100.0 * miou(ious), "p50": 100.0 * precision_at(ious, 0.5),
           "p70": 100.0 * precision_at(ious, 0.7), "ious": [float(v) for v in ious]}
    if with_pml:
        res["pml"] = float(np.mean(pmls))
    return res


def evaluate(model, dataset_dir_or_samples, with_pml: bool = True) -> Dict:
    """Metrics of a model (OSMI3D, eval mode is set here) on a dataset directory or loaded sample list."""
    samples = (synth_data.load_dataset(dataset_dir_or_samples) if isinstance(dataset_dir_or_samples, str)
               else dataset_dir_or_samples)
    cfg = model.cfg
    return score(predict(model, samples), samples, cfg.W, cfg.H, cfg.pml_reg, with_pml)


def mean_polygon() -> np.ndarray:
    """Index-wise mean normalised GT polygon [10, 2] of the training distribution (2-3 object scenes)."""
    polys = [synth_data.generate_sample("train", MEAN_POLYGON_SEED, i)["gt_polygon"]
             for i in range(MEAN_POLYGON_COUNT)]
    return np.mean(polys, axis=0) / np.array([synth_data.W, synth_data.H], np.float64)


def baseline_predictions(kind: str, samples: List[Dict], width: int, height: int) -> np.ndarray:
    scale = np.array([width, height], np.float64)
    if kind == "mean":
        return np.repeat(mean_polygon()[None], len(samples), axis=0)
    if kind == "largest":
        out = []
        for s in samples:
            big = max(s["objects"], key=lambda o: o["area"])
            out.append(np.asarray(big["polygon"], np.float64) / scale)
        return np.stack(out)
    raise ValueError(f"unknown baseline '{kind}' (largest or mean)")


def evaluate_baseline(kind: str, dataset_dir: str, pml_reg: float = DEFAULT_PML_REG) -> Dict:
    samples = synth_data.load_dataset(dataset_dir)
    return score(baseline_predictions(kind, samples, synth_data.W, synth_data.H), samples,
                 synth_data.W, synth_data.H, pml_reg)


def gt_polygon_iou(samples: List[Dict]) -> List[float]:
    """IoU of each GT polygon's own rasterisation against its GT mask (the discretisation ceiling)."""
    return [iou(rasterize(s["gt_polygon"], synth_data.H, synth_data.W), s["mask"]) for s in samples]


def main(argv: Optional[Sequence[str]] = None) -> int:
    ap = argparse.ArgumentParser(description="Evaluate a checkpoint (or a baseline) on an osmi-synth-v1 dataset.")
    src = ap.add_mutually_exclusive_group(required=True)
    src.add_argument("--weights", help="safetensors checkpoint with __metadata__['config']")
    src.add_argument("--baseline", choices=["largest", "mean"])
    ap.add_argument("--dataset", required=True)
    ap.add_argument("--json", action="store_true", help="print one JSON object")
    args = ap.parse_args(argv)
    torch.set_num_threads(1)
    try:
        if args.weights:
            from osmi3d import load_checkpoint
            _, model = load_checkpoint(args.weights)
            res = evaluate(model, args.dataset)
        else:
            res = evaluate_baseline(args.baseline, args.dataset)
    except (OSError, ValueError, KeyError) as exc:
        print(f"evaluate: {exc}", file=sys.stderr)
        return 1
    res.pop("ious")
    if args.json:
        print(json.dumps(res))
    else:
        print(f"n {res['n']}  mIoU {res['miou']:.2f}%  P@0.5 {res['p50']:.2f}%  P@0.7 {res['p70']:.2f}%  "
              f"mean PML {res['pml']:.5f}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
