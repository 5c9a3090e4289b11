#!/usr/bin/env python3
"""Writes the bundled demo inputs in data/sample/ (deterministic): a 256x192 indoor-like scene
(image.png), its SAM-style colour label image (seg.png, spec §2: black background, one fixed colour
per mask, larger masks painted first) and stand-in provider features for the demo config (spec §9):
h_llp.npy [64], h_vci.npy [64] (unit-norm, as ada-002 vectors are) and ova_feats.npy [10, 32].
Run with /usr/bin/python3 data/make_sample.py."""
import os

import numpy as np
from PIL import Image, ImageDraw

HERE = os.path.join(os.path.dirname(os.path.abspath(__file__)), "sample")
W, H = 256, 192
rng = np.random.default_rng(7)

img = Image.new("RGB", (W, H))
px = np.zeros((H, W, 3), np.float64)
ys = np.linspace(0, 1, H)[:, None]
px[..., 0] = 170 + 40 * ys          # warm wall fading to a floor
px[..., 1] = 160 + 20 * ys
px[..., 2] = 140 - 30 * ys
px[int(H * 0.62):] = [120, 95, 70]  # wooden floor
px += rng.normal(0, 6, px.shape)
img = Image.fromarray(np.clip(px, 0, 255).astype(np.uint8))
d = ImageDraw.Draw(img)
seg = Image.new("RGB", (W, H))
s = ImageDraw.Draw(seg)

objects = [  # (kind, bbox, colour) painted in descending area order for the label image
    ("rect", (20, 70, 110, 150), (70, 90, 160)),     # sofa
    ("ellipse", (150, 95, 200, 150), (200, 40, 40)),  # red pillow
    ("poly", [(215, 150), (235, 90), (250, 150)], (40, 140, 60)),  # potted plant
    ("ellipse", (60, 40, 90, 65), (230, 220, 90)),    # lamp shade
]
sam_colours = [(255, 0, 0), (0, 255, 0), (0, 0, 255), (255, 255, 0)]
for (kind, geom, colour), label in zip(objects, sam_colours):
    for draw, fill in ((d, colour), (s, label)):
        if kind == "rect":
            draw.rectangle(geom, fill=fill)
        elif kind == "ellipse":
            draw.ellipse(geom, fill=fill)
        else:
            draw.polygon(geom, fill=fill)

os.makedirs(HERE, exist_ok=True)
img.save(os.path.join(HERE, "image.png"))
seg.save(os.path.join(HERE, "seg.png"))


def unit(v):
    return (v / np.linalg.norm(v)).astype(np.float32)


np.save(os.path.join(HERE, "h_llp.npy"), unit(rng.normal(size=64)))
np.save(os.path.join(HERE, "h_vci.npy"), unit(rng.normal(size=64)))
np.save(os.path.join(HERE, "ova_feats.npy"), rng.normal(size=(10, 32)).astype(np.float32))
print("wrote", HERE)
