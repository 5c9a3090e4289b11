"""Random runtime inputs of every §2 shape, used for goldens and for BN calibration of random checkpoints.

Images are piecewise-constant coloured rectangles plus noise rather than pure noise, so the DarkNet sees
edges and flat regions as in a real frame. `seg` imitates the §2 SAM label image: black background, each
mask a flat colour. h_llp and h_vci are unit-norm, like ada-002 vectors.
"""
from __future__ import annotations

from typing import Dict

import numpy as np
import torch

from config import Config
from osmi3d import preprocess


def _rect_image(rng: np.random.Generator, h: int, w: int, background, n_rects: int, noise: float) -> np.ndarray:
    img = np.empty((h, w, 3), dtype=np.float64)
    img[:] = background
    for _ in range(n_rects):
        y0, y1 = np.sort(rng.integers(0, h + 1, size=2))
        x0, x1 = np.sort(rng.integers(0, w + 1, size=2))
        img[y0:y1, x0:x1] = rng.integers(0, 256, size=3)
    if noise:
        img += rng.normal(0.0, noise, size=img.shape)
    return np.clip(np.rint(img), 0, 255).astype(np.uint8)


def random_images(cfg: Config, rng: np.random.Generator) -> Dict[str, np.ndarray]:
    """uint8 H x W x 3 RGB frames: 'img' (camera-like) and 'seg' (label image)."""
    out = {"img_u8": _rect_image(rng, cfg.H, cfg.W, rng.integers(0, 256, size=3), 6, 12.0)}
    if cfg.use_seg:
        # SAM's automatic masks cover most of a frame: many flat masks, the background black.
        out["seg_u8"] = _rect_image(rng, cfg.H, cfg.W, (0, 0, 0), 12, 0.0)
    return out


def _unit(rng: np.random.Generator, n: int) -> np.ndarray:
    v = rng.normal(size=n)
    return (v / np.linalg.norm(v)).astype(np.float32)


def random_inputs(cfg: Config, seed: int) -> Dict[str, np.ndarray]:
    """All inputs the config uses, B = 1, keyed by runtime input name; plus the raw uint8 frames."""
    rng = np.random.default_rng(seed)
    frames = random_images(cfg, rng)
    out: Dict[str, np.ndarray] = dict(frames)
    out["img"] = preprocess(frames["img_u8"], cfg.pixel_scale).numpy()[None]
    if cfg.use_seg:
        out["seg"] = preprocess(frames["seg_u8"], cfg.pixel_scale).numpy()[None]
    out["h_llp"] = _unit(rng, cfg.d_llp)[None]
    if cfg.use_vci:
        out["h_vci"] = _unit(rng, cfg.d_vci)[None]
    if cfg.use_ova:
        out["ova_feats"] = rng.normal(size=(1, cfg.N_near, cfg.d_os)).astype(np.float32)
    return out


def model_kwargs(inputs: Dict[str, np.ndarray]) -> Dict[str, torch.Tensor]:
    names = ("img", "seg", "h_llp", "h_vci", "ova_feats")
    return {n: torch.from_numpy(inputs[n]) for n in names if n in inputs}
