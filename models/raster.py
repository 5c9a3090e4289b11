"""§10 post-processing: normalised vertices -> closed polygon -> even-odd mask at pixel centres, float64.

Pixel (r, c) is foreground iff the crossing-number test at (x, y) = (c + 0.5, r + 0.5) counts an odd number
of edges a->b with (y_a > y) != (y_b > y) and x < x_a + (y - y_a) * (x_b - x_a) / (y_b - y_a).

The crossing abscissa is evaluated exactly in that operation order, ((y - y_a) * (x_b - x_a)) / (y_b - y_a)
then x_a + ..., in IEEE float64, so a C++ implementation that writes the same expression gets a
bit-identical mask.
"""
from __future__ import annotations

import numpy as np


def to_pixels(vertices_uv, width: int, height: int) -> np.ndarray:
    """§10.1: (u, v) in (0,1) -> continuous pixel (x, y) = (u*W, v*H), computed in float64."""
    uv = np.asarray(vertices_uv)
    if uv.ndim != 2 or uv.shape[1] != 2:
        raise ValueError(f"raster: vertices must be [n, 2], got {list(uv.shape)}")
    xy = uv.astype(np.float64)
    return np.stack([xy[:, 0] * float(width), xy[:, 1] * float(height)], axis=1)


def rasterize(polygon_xy, height: int, width: int) -> np.ndarray:
    """Even-odd mask [height, width] (bool) of the closed chain p0 -> p1 -> ... -> p_{n-1} -> p0."""
    p = np.asarray(polygon_xy, dtype=np.float64)
    if p.ndim != 2 or p.shape[1] != 2:
        raise ValueError(f"raster: polygon must be [n, 2], got {list(p.shape)}")
    mask = np.zeros((height, width), dtype=bool)
    if p.shape[0] < 3:
        return mask  # fewer than 3 vertices enclose nothing
    xa, ya = p[:, 0], p[:, 1]
    xb, yb = np.roll(xa, -1), np.roll(ya, -1)
    ys = np.arange(height, dtype=np.float64) + 0.5           # [H]
    xs = np.arange(width, dtype=np.float64) + 0.5            # [W]
    y = ys[:, None]                                          # [H, 1] against edges [E]
    crosses = (ya[None, :] > y) != (yb[None, :] > y)         # [H, E], half-open in y
    with np.errstate(divide="ignore", invalid="ignore"):
        # Where `crosses` holds, y_b != y_a, so the division is finite; other entries are masked out.
        x_int = xa[None, :] + (y - ya[None, :]) * (xb - xa)[None, :] / (yb - ya)[None, :]
    count = np.zeros((height, width), dtype=np.int64)
    for e in range(p.shape[0]):  # loop over the few edges, vectorised over the image
        hit = crosses[:, e][:, None] & (xs[None, :] < x_int[:, e][:, None])
        count += hit
    mask[:] = (count & 1).astype(bool)
    return mask


def vertices_to_mask(vertices_uv, height: int, width: int) -> np.ndarray:
    """§10 end to end for scale 1: Ŷ [n,2] in (u, v) -> bool mask [height, width]."""
    return rasterize(to_pixels(vertices_uv, width, height), height, width)
