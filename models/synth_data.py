"""Synthetic OSMI-3D data (issue 6): indoor-like 128x128 scenes, REVERIE-style instructions, point clouds.

Every provider of spec §2 is stood in for by this generator, deterministically by (split, seed, index):

* `image`: a room (wall above a horizon, floor below, vertical gradients, low-frequency texture and pixel
  noise) with 1-3 non-overlapping objects. Category = shape (cup: circle, book: rectangle, plant: triangle,
  pillow: rounded square, bottle: upright capsule), six colours, random size, position and rotation.
* `seg`: the §2 SAM label image: black background, one flat colour per mask index, masks (wall, floor and
  every object) painted in descending area order, so small masks end on top.
* `instruction`: "Go to the kitchen. Bring me the red cup left of the plant." The target is named by
  category and colour and/or a relation (left of, right of, above, closest to, the second from the left).
  Every instruction is resolved back against the scene (`resolve`) and kept only if it picks exactly the
  target with a clear geometric margin.
* `description` (VCI stand-in): the visible objects, left to right: "A kitchen with a red cup, a green plant."
* point cloud: surface points of every object (in frame or not) and of the room, xyz plus d_os = 32 features
  = a fixed random projection of the point's (category, colour) one-hot code plus noise; the room has its
  own code. World frame: X right, Y up, Z depth (metres); image pixel (px, py) maps to X = (px-64)/64,
  Y = (64-py)/64.
* `camera`: the robot stands 0.12 m in front of the target (REVERIE episodes end next to the goal object),
  so the N_near = 10 points nearest to it (spec §2 row 5) lie on the target and their features carry the
  target's (category, colour) code. The generator checks this for every sample.
* out-of-frame references (about 18% of 2-3 object scenes): the instruction names a reference object that
  lies outside the camera frame, present only in the point cloud ("Bring me the cup closest to the white
  bottle."), and omits the target's colour while another visible object shares its category. The image and
  the text alone cannot tell which cup; the point cloud (through the OVA) can.
* GT: the target's pixel mask (its exact outline rasterised by the §10 even-odd rule at pixel centres), and
  the GT polygon: 10 vertices resampled uniformly by arc length along that outline, oriented with a positive
  shoelace sum in image coordinates and starting at the east crossing of the horizontal through the mask's
  area centroid (spec §12).

Splits: "train" is generated on the fly (never stored); "val" and "test" are written to disk. "Unseen
layouts": each split draws from its own seed family (np.random.default_rng([split_id, seed, index])), and
the test split's rooms use wall/floor palettes that train and val never use (ROOM_PALETTES[6:]).

CLI: /usr/bin/python3 models/synth_data.py --split test --count N --seed S -o DIR  (format "osmi-synth-v1")
"""
from __future__ import annotations

import argparse
import json
import os
import sys
from typing import Dict, List, Optional, Sequence

import numpy as np
from PIL import Image

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
from raster import rasterize  # noqa: E402
import text_embed  # noqa: E402

FORMAT = "osmi-synth-v1"
H = W = 128
D_OS = 32
N_NEAR = 10
N_VERTS = 10
TEXT_DIM = 64
SPLIT_IDS = {"train": 0, "val": 1, "test": 2}

CATEGORIES = ["cup", "book", "plant", "pillow", "bottle"]
COLOURS = {"red": (210, 40, 35), "green": (40, 165, 60), "blue": (40, 75, 215), "yellow": (235, 205, 40),
           "white": (242, 242, 238), "black": (28, 28, 30)}
COLOUR_NAMES = list(COLOURS)
ROOMS = ["kitchen", "bedroom", "living room", "office", "bathroom", "hallway"]
# (wall RGB, floor RGB); train/val use the first six, test the last two (unseen rooms).
ROOM_PALETTES = [((196, 186, 166), (120, 90, 60)), ((170, 180, 195), (95, 95, 100)),
                 ((185, 200, 175), (140, 110, 80)), ((205, 195, 200), (80, 70, 60)),
                 ((160, 150, 140), (150, 135, 115)), ((200, 170, 140), (105, 80, 70)),
                 ((150, 175, 180), (130, 120, 105)), ((210, 200, 160), (90, 100, 85))]
TRAIN_PALETTES, TEST_PALETTES = list(range(6)), [6, 7]
SEG_PALETTE = [(230, 25, 75), (60, 180, 75), (255, 225, 25), (0, 130, 200), (245, 130, 48), (145, 30, 180),
               (70, 240, 240), (240, 50, 230), (210, 245, 60), (250, 190, 212), (0, 128, 128), (170, 110, 40)]
TEMPLATES = ["Go to the {room}. Bring me the {desc}.", "Go to the {room} and pick up the {desc}.",
             "In the {room}, find the {desc}.", "Walk into the {room}. Fetch the {desc}."]
MARGIN_PX = 6.0          # relations must hold (or fail) by at least this much, else the instruction is rejected
MARGIN_3D = 0.1          # metres, for "closest to" an out-of-frame reference
CAMERA_STANDOFF = 0.12   # metres in front of the target's surface
P_OUT_OF_FRAME = 0.18
P_DUPLICATE = 0.3
FEATURE_NOISE = 0.1

# The fixed (category, colour) -> feature projection; index len(CATEGORIES) / len(COLOURS) is the room.
_PROJ = np.random.default_rng(20261214).normal(0.0, 1.0 / np.sqrt(2.0),
                                               size=(len(CATEGORIES) + 1 + len(COLOURS) + 1, D_OS))


# --------------------------------------------------------------------------------------------------------
# Geometry: outlines, GT polygon order (spec §12), rasterisation
# --------------------------------------------------------------------------------------------------------
def shoelace(poly) -> float:
    p = np.asarray(poly, dtype=np.float64)
    q = np.roll(p, -1, axis=0)
    return float(np.sum(p[:, 0] * q[:, 1] - q[:, 0] * p[:, 1]))


def _outline_local(category: str, r: float, rng: np.random.Generator) -> np.ndarray:
    """Unrotated outline [n, 2] around (0, 0), in pixels; r is the circumscribed radius."""
    if category == "cup":
        t = np.linspace(0, 2 * np.pi, 48, endpoint=False)
        a = r * rng.uniform(0.85, 1.0)
        return np.stack([r * np.cos(t), a * np.sin(t)], 1)
    if category == "book":
        aspect = rng.uniform(1.4, 1.9)
        hw = r / np.sqrt(1 + 1 / aspect ** 2)
        hh = hw / aspect
        return np.array([[-hw, -hh], [hw, -hh], [hw, hh], [-hw, hh]])
    if category == "plant":
        t = np.array([-np.pi / 2, np.pi / 6, 5 * np.pi / 6])
        return np.stack([r * np.cos(t), r * np.sin(t)], 1)
    if category == "pillow":
        s, c = r / np.sqrt(2), 0.35 * r / np.sqrt(2)
        pts = []
        for cx, cy, a0 in [(s - c, s - c, 0), (-(s - c), s - c, 90), (-(s - c), -(s - c), 180), (s - c, -(s - c), 270)]:
            for a in np.deg2rad(np.linspace(a0, a0 + 90, 7)):
                pts.append([cx + c * np.cos(a), cy + c * np.sin(a)])
        return np.array(pts)
    if category == "bottle":
        hw = r * rng.uniform(0.32, 0.42)
        hl = r - hw
        pts = [[hw * np.cos(a), hl + hw * np.sin(a)] for a in np.linspace(0, np.pi, 10)]
        pts += [[hw * np.cos(a), -hl + hw * np.sin(a)] for a in np.linspace(np.pi, 2 * np.pi, 10)]
        return np.array(pts)
    raise ValueError(f"unknown category '{category}'")


def object_outline(category: str, cx: float, cy: float, r: float, rng: np.random.Generator) -> np.ndarray:
    local = _outline_local(category, r, rng)
    # bottles stay roughly upright; the other shapes take any rotation
    ang = rng.uniform(-0.3, 0.3) if category == "bottle" else rng.uniform(0, 2 * np.pi)
    rot = np.array([[np.cos(ang), -np.sin(ang)], [np.sin(ang), np.cos(ang)]])
    out = local @ rot.T + np.array([cx, cy])
    return out if shoelace(out) > 0 else out[::-1].copy()


def rasterize_local(outline: np.ndarray):
    """(mask [h, w] bool, (x0, y0)) of the outline on its own integer-aligned bounding box canvas."""
    x0 = int(np.floor(outline[:, 0].min())) - 1
    y0 = int(np.floor(outline[:, 1].min())) - 1
    x1 = int(np.ceil(outline[:, 0].max())) + 1
    y1 = int(np.ceil(outline[:, 1].max())) + 1
    return rasterize(outline - np.array([x0, y0], dtype=np.float64), y1 - y0, x1 - x0), (x0, y0)


def paste(local_mask: np.ndarray, origin, height: int = H, width: int = W) -> np.ndarray:
    """The local mask placed on a full frame, clipped to it."""
    full = np.zeros((height, width), dtype=bool)
    x0, y0 = origin
    h, w = local_mask.shape
    fx0, fy0, fx1, fy1 = max(x0, 0), max(y0, 0), min(x0 + w, width), min(y0 + h, height)
    if fx0 < fx1 and fy0 < fy1:
        full[fy0:fy1, fx0:fx1] = local_mask[fy0 - y0:fy1 - y0, fx0 - x0:fx1 - x0]
    return full


def mask_centroid(mask: np.ndarray):
    """Area centroid in continuous pixel coordinates (pixel (r, c) has its centre at (c+0.5, r+0.5))."""
    rows, cols = np.nonzero(mask)
    return float(cols.mean() + 0.5), float(rows.mean() + 0.5)


def east_crossing(outline: np.ndarray, y: float):
    """(x, edge index) of the crossing of the horizontal line at y with the largest x (half-open in y)."""
    p = np.asarray(outline, dtype=np.float64)
    q = np.roll(p, -1, axis=0)
    crosses = (p[:, 1] > y) != (q[:, 1] > y)
    if not crosses.any():
        raise ValueError("east_crossing: the horizontal through the centroid misses the contour")
    idx = np.nonzero(crosses)[0]
    xs = p[idx, 0] + (y - p[idx, 1]) * (q[idx, 0] - p[idx, 0]) / (q[idx, 1] - p[idx, 1])
    k = int(np.argmax(xs))
    return float(xs[k]), int(idx[k])


def gt_polygon(outline: np.ndarray, centroid, n: int = N_VERTS) -> np.ndarray:
    """Spec §12: n points uniformly by arc length, positive shoelace, starting at the east crossing."""
    p = np.asarray(outline, dtype=np.float64)
    if shoelace(p) < 0:
        p = p[::-1].copy()
    y = float(centroid[1])
    x, e = east_crossing(p, y)
    start = np.array([x, y])
    # the contour as a closed chain from the start point: start, p[e+1], ..., p[e], start
    chain = np.concatenate([start[None], np.roll(p, -(e + 1), axis=0), start[None]], axis=0)
    seg = np.linalg.norm(np.diff(chain, axis=0), axis=1)
    cum = np.concatenate([[0.0], np.cumsum(seg)])
    t = np.arange(n) * (cum[-1] / n)
    k = np.clip(np.searchsorted(cum, t, side="right") - 1, 0, len(seg) - 1)
    frac = np.where(seg[k] > 0, (t - cum[k]) / np.where(seg[k] > 0, seg[k], 1.0), 0.0)
    out = chain[k] + frac[:, None] * (chain[k + 1] - chain[k])
    out[0] = start
    return out


# --------------------------------------------------------------------------------------------------------
# Referring expressions and their resolution (uniqueness check)
# --------------------------------------------------------------------------------------------------------
def describe(obj: dict, with_colour: bool = True) -> str:
    return f"{obj['colour']} {obj['category']}" if with_colour else obj["category"]


def expression_text(expr: dict, objects: List[dict]) -> str:
    base = describe({"category": expr["category"], "colour": expr.get("colour")}, expr.get("colour") is not None)
    rel = expr.get("relation")
    if rel is None:
        return base
    if rel == "second from the left":
        return f"second {base} from the left"
    ref = objects[expr["ref"]]
    return f"{base} {rel} the {describe(ref, expr.get('ref_colour', True))}"


def resolve(expr: dict, objects: List[dict]) -> Optional[int]:
    """Index of the one object the expression picks, or None if it picks none, several, or only by a margin
    smaller than MARGIN_PX / MARGIN_3D. Objects carry category, colour, cx, cy (pixels), world [3] and
    in_frame; only in-frame objects can be the target."""
    ref_i = expr.get("ref")
    cand = [i for i, o in enumerate(objects) if o["in_frame"] and i != ref_i and o["category"] == expr["category"]
            and (expr.get("colour") is None or o["colour"] == expr["colour"])]
    rel = expr.get("relation")
    if rel is None:
        return cand[0] if len(cand) == 1 else None
    if rel == "second from the left":
        if len(cand) < 2:
            return None
        xs = sorted((objects[i]["cx"], i) for i in cand)
        gaps = np.diff([x for x, _ in xs])
        return xs[1][1] if gaps.min() >= MARGIN_PX else None
    ref = objects[ref_i]
    # the reference itself must be unique by the words that name it
    ref_words = {"category": ref["category"], "colour": ref["colour"] if expr.get("ref_colour", True) else None}
    same = [i for i, o in enumerate(objects) if o["category"] == ref_words["category"]
            and (ref_words["colour"] is None or o["colour"] == ref_words["colour"])]
    if same != [ref_i] or not cand:
        return None
    if rel == "closest to":
        if ref["in_frame"]:
            d = [np.hypot(objects[i]["cx"] - ref["cx"], objects[i]["cy"] - ref["cy"]) for i in cand]
            margin = MARGIN_PX
        else:
            d = [float(np.linalg.norm(np.subtract(objects[i]["world"], ref["world"]))) for i in cand]
            margin = MARGIN_3D
        order = np.argsort(d)
        if len(cand) > 1 and d[order[1]] - d[order[0]] < margin:
            return None
        return cand[int(order[0])]
    if not ref["in_frame"]:
        return None  # image relations need a visible reference
    key = {"left of": lambda o: ref["cx"] - o["cx"], "right of": lambda o: o["cx"] - ref["cx"],
           "above": lambda o: ref["cy"] - o["cy"]}[rel]
    vals = [key(objects[i]) for i in cand]
    if any(abs(v) < MARGIN_PX for v in vals):
        return None
    hits = [i for i, v in zip(cand, vals) if v > 0]
    return hits[0] if len(hits) == 1 else None


def _choose_expression(rng, objects, target, out_of_frame_ref):
    if out_of_frame_ref is not None:
        exprs = [{"category": objects[target]["category"], "colour": None, "relation": "closest to",
                  "ref": out_of_frame_ref}]
    else:
        t = objects[target]
        exprs = [{"category": t["category"], "colour": t["colour"], "relation": None}]
        for col in (t["colour"], None):
            exprs.append({"category": t["category"], "colour": col, "relation": "second from the left"})
            for j, o in enumerate(objects):
                if j == target or not o["in_frame"]:
                    continue
                for rel in ("left of", "right of", "above", "closest to"):
                    for ref_colour in (True, False):
                        exprs.append({"category": t["category"], "colour": col, "relation": rel, "ref": j,
                                      "ref_colour": ref_colour})
    valid = [e for e in exprs if resolve(e, objects) == target]
    if not valid:
        return None
    # prefer expressions with a relation, as REVERIE's do; plain "the red cup" stays common enough
    with_rel = [e for e in valid if e.get("relation") is not None]
    pool = with_rel if with_rel and rng.random() < 0.7 else valid
    return pool[int(rng.integers(len(pool)))]


# --------------------------------------------------------------------------------------------------------
# Scenes
# --------------------------------------------------------------------------------------------------------
def _world(px: float, py: float, z: float) -> np.ndarray:
    return np.array([(px - 64.0) / 64.0, (64.0 - py) / 64.0, z])


def _place_objects(rng, n_in, out_of_frame, dup_of_first):
    """Object dicts with outline/mask; index 0 is the intended target (may be reassigned later)."""
    objs: List[dict] = []
    for k in range(n_in + (1 if out_of_frame else 0)):
        in_frame = k < n_in
        for _ in range(200):
            r = rng.uniform(9.0, 18.0)
            if in_frame:
                cx, cy = rng.uniform(r + 2, W - r - 2), rng.uniform(r + 2, H - r - 2)
                if all(np.hypot(cx - o["cx"], cy - o["cy"]) >= r + o["r"] + 3 for o in objs):
                    break
            else:
                side = rng.integers(2)
                cx = -r - rng.uniform(4, 30) if side == 0 else W + r + rng.uniform(4, 30)
                cy = rng.uniform(r + 2, H - r - 2)
                break
        else:
            return None
        if k == 1 and dup_of_first is not None:
            cat = objs[0]["category"]
            col = objs[0]["colour"] if dup_of_first == "same" else \
                [c for c in COLOUR_NAMES if c != objs[0]["colour"]][int(rng.integers(len(COLOURS) - 1))]
        else:
            cat = CATEGORIES[int(rng.integers(len(CATEGORIES)))]
            col = COLOUR_NAMES[int(rng.integers(len(COLOURS)))]
        outline = object_outline(cat, cx, cy, r, rng)
        local, origin = rasterize_local(outline)
        z = 2.0 + rng.uniform(-0.3, 0.3)
        objs.append({"category": cat, "colour": col, "cx": cx, "cy": cy, "r": r, "outline": outline,
                     "local_mask": local, "origin": origin, "in_frame": in_frame, "z": z,
                     "world": _world(cx, cy, z)})
    return objs


def _render(rng, objs, palette):
    hz = int(rng.integers(36, 64))
    wall, floor = np.array(palette[0], np.float64), np.array(palette[1], np.float64)
    wall = wall + rng.uniform(-12, 12, 3)
    floor = floor + rng.uniform(-12, 12, 3)
    rows = np.arange(H, dtype=np.float64)[:, None, None]
    img = np.where(rows < hz, wall + (rows - hz) * 0.25, floor + (rows - hz) * 0.35)
    img = np.broadcast_to(img, (H, W, 3)).copy()
    tex = rng.normal(0.0, 8.0, size=(16, 16)).astype(np.float32)  # low-frequency texture (compresses well)
    img += np.asarray(Image.fromarray(tex, mode="F").resize((W, H), Image.BILINEAR))[:, :, None]
    masks = []
    for o in objs:
        if not o["in_frame"]:
            continue
        m = paste(o["local_mask"], o["origin"])
        o["mask"] = m
        o["area"] = int(m.sum())
        base = np.array(COLOURS[o["colour"]], np.float64) + rng.uniform(-12, 12, 3)
        shade = (o["cy"] - rows[:, :, 0]) / max(o["r"], 1.0) * 14.0  # lit from above
        img[m] = np.clip(base[None, :] + shade[np.nonzero(m)[0], 0][:, None], 0, 255)
        masks.append(m)
    # a finer texture instead of per-pixel noise, which would triple the PNG sizes of the committed samples
    fine = rng.normal(0.0, 4.0, size=(32, 32)).astype(np.float32)
    img += np.asarray(Image.fromarray(fine, mode="F").resize((W, H), Image.BILINEAR))[:, :, None]
    image = np.clip(np.rint(img), 0, 255).astype(np.uint8)
    # SAM label image: wall, floor and the objects, descending area, one flat colour per mask index
    wall_m = np.zeros((H, W), bool)
    wall_m[:hz] = True
    objs_any = np.zeros((H, W), bool)
    for m in masks:
        objs_any |= m
    all_masks = [wall_m & ~objs_any, ~wall_m & ~objs_any] + masks
    order = sorted(range(len(all_masks)), key=lambda i: (-int(all_masks[i].sum()), i))
    seg = np.zeros((H, W, 3), np.uint8)
    for rank, i in enumerate(order):
        seg[all_masks[i]] = SEG_PALETTE[rank % len(SEG_PALETTE)]
    return image, seg, hz


def _code(cat_idx: int, col_idx: int) -> np.ndarray:
    return _PROJ[cat_idx] + _PROJ[len(CATEGORIES) + 1 + col_idx]


def _point_cloud(rng, objs, hz):
    xyz, feats = [], []
    bg_code = _code(len(CATEGORIES), len(COLOURS))
    n_bg = 30
    px, py = rng.uniform(-40, W + 40, n_bg), rng.uniform(0, H, n_bg)
    z = np.where(py < hz, 3.2, 2.4 + (py - hz) / H) + rng.normal(0, 0.02, n_bg)
    xyz.append(np.stack([(px - 64) / 64, (64 - py) / 64, z], 1))
    feats.append(bg_code[None] + rng.normal(0, FEATURE_NOISE, (n_bg, D_OS)))
    for o in objs:
        rr, cc = np.nonzero(o["local_mask"])
        pick = rng.choice(len(rr), size=min(12, len(rr)), replace=False)
        ppx = cc[pick] + o["origin"][0] + 0.5 + rng.uniform(-0.5, 0.5, len(pick))
        ppy = rr[pick] + o["origin"][1] + 0.5 + rng.uniform(-0.5, 0.5, len(pick))
        pz = o["z"] + rng.uniform(0.0, 0.05, len(pick))
        xyz.append(np.stack([(ppx - 64) / 64, (64 - ppy) / 64, pz], 1))
        code = _code(CATEGORIES.index(o["category"]), COLOUR_NAMES.index(o["colour"]))
        feats.append(code[None] + rng.normal(0, FEATURE_NOISE, (len(pick), D_OS)))
    owner = np.concatenate([np.full(n_bg, -1)] + [np.full(len(f), k) for k, f in enumerate(feats[1:])])
    # shuffle so that point order carries no information
    perm = rng.permutation(len(owner))
    return (np.concatenate(xyz)[perm].astype(np.float32), np.concatenate(feats)[perm].astype(np.float32),
            owner[perm])


def select_nearest(xyz: np.ndarray, camera, k: int = N_NEAR) -> np.ndarray:
    """Spec §2 row 5: indices of the k points nearest to the camera, distances in float64 from the float32
    coordinates, ties to the lower index; ascending (distance, index)."""
    d2 = np.sum((np.asarray(xyz, np.float32).astype(np.float64) - np.asarray(camera, np.float64)[None]) ** 2, 1)
    order = np.lexsort((np.arange(len(d2)), d2))
    if len(order) < k:
        raise ValueError(f"point cloud has {len(order)} points, need at least {k}")
    return order[:k]


def generate_sample(split: str, seed: int, index: int, p_single: float = 0.0, max_objects: int = 3) -> Dict:
    """One scene; p_single is the probability of a 1-object scene (the curriculum's easy mode); max_objects
    (2 or 3) caps the in-frame objects of the other scenes (the curriculum's middle stage). The defaults
    (val, test, the on-disk datasets) draw 2 or 3 objects with equal probability."""
    if max_objects not in (2, 3):
        raise ValueError(f"max_objects must be 2 or 3, got {max_objects}")
    if split not in SPLIT_IDS:
        raise ValueError(f"unknown split '{split}' (train, val or test)")
    rng = np.random.default_rng([SPLIT_IDS[split], seed, index])
    palettes = TEST_PALETTES if split == "test" else TRAIN_PALETTES
    for _ in range(100):
        single = rng.random() < p_single
        n_in = 1 if single else min(int(rng.integers(2, 4)), max_objects)
        oof = (not single) and rng.random() < P_OUT_OF_FRAME
        dup = None
        if oof:
            dup = "other"
        elif not single and rng.random() < P_DUPLICATE:
            dup = "same" if rng.random() < 0.5 else "other"
        objs = _place_objects(rng, n_in, oof, dup)
        if objs is None or any(o["in_frame"] and o["local_mask"].sum() < 30 for o in objs):
            continue
        target, oof_ref = 0, None
        if oof:
            oof_ref = len(objs) - 1
            same_cat = [i for i in range(n_in) if objs[i]["category"] == objs[0]["category"]]
            d = [np.linalg.norm(objs[i]["world"] - objs[oof_ref]["world"]) for i in same_cat]
            target = same_cat[int(np.argmin(d))]
        expr = _choose_expression(rng, objs, target, oof_ref)
        if expr is None:
            continue
        palette = ROOM_PALETTES[palettes[int(rng.integers(len(palettes)))]]
        image, seg, hz = _render(rng, objs, palette)
        xyz, feats, owner = _point_cloud(rng, objs, hz)
        t = objs[target]
        camera = t["world"] - np.array([0.0, 0.0, CAMERA_STANDOFF])
        near = select_nearest(xyz, camera)
        if not np.all(owner[near] == target):
            continue  # the design promise: X_near lies on the target
        room = ROOMS[int(rng.integers(len(ROOMS)))]
        instruction = TEMPLATES[int(rng.integers(len(TEMPLATES)))].format(room=room, desc=expression_text(expr, objs))
        visible = sorted((o for o in objs if o["in_frame"]), key=lambda o: o["cx"])
        a_an = lambda w: "an" if w[0] in "aeiou" else "a"  # noqa: E731
        room_a = a_an(room)
        description = f"{room_a.capitalize()} {room} with " + ", ".join(
            f"{a_an(o['colour'])} {o['colour']} {o['category']}" for o in visible) + "."
        centroid = mask_centroid(t["mask"])
        in_frame = [o for o in objs if o["in_frame"]]
        return {
            "image": image, "seg": seg, "mask": t["mask"], "instruction": instruction, "description": description,
            "xyz": xyz, "feats": feats, "camera": [float(c) for c in camera],
            "gt_polygon": gt_polygon(t["outline"], centroid),
            "objects": [{"category": o["category"], "colour": o["colour"], "area": o["area"],
                         "polygon": gt_polygon(o["outline"], mask_centroid(o["mask"]))} for o in in_frame],
            "target_index": in_frame.index(t), "num_objects": n_in, "reference_in_frame": not oof,
            "expression": {k: v for k, v in expr.items()},
            # the resolver's view of the scene (every object, in frame or not), for checks; not written to disk
            "scene_objects": [{k: o[k] for k in ("category", "colour", "cx", "cy", "world", "in_frame")}
                              for o in objs],
            "scene_target": target,
        }
    raise RuntimeError(f"synth_data: no valid scene after 100 tries (split {split}, seed {seed}, index {index})")


# --------------------------------------------------------------------------------------------------------
# Model inputs (identical for training and for the on-disk dataset)
# --------------------------------------------------------------------------------------------------------
def ova_features(xyz, feats, camera) -> np.ndarray:
    return np.asarray(feats, np.float32)[select_nearest(xyz, camera)]


def model_inputs(sample: Dict, pixel_scale: float = 1.0 / 255.0) -> Dict[str, np.ndarray]:
    """float32 arrays for one sample: img, seg [3,H,W] (spec §3), h_llp, h_vci [64], ova_feats [10,32]."""
    scale = np.float32(pixel_scale)
    return {"img": sample["image"].transpose(2, 0, 1).astype(np.float32) * scale,
            "seg": sample["seg"].transpose(2, 0, 1).astype(np.float32) * scale,
            "h_llp": text_embed.embed(sample["instruction"], TEXT_DIM),
            "h_vci": text_embed.embed(sample["description"], TEXT_DIM),
            "ova_feats": ova_features(sample["xyz"], sample["feats"], sample["camera"])}


# --------------------------------------------------------------------------------------------------------
# PLY and the on-disk format
# --------------------------------------------------------------------------------------------------------
def write_ply(path: str, xyz: np.ndarray, feats: np.ndarray) -> None:
    n, d = feats.shape
    props = "".join(f"property float {c}\n" for c in ["x", "y", "z"] + [f"f{j}" for j in range(d)])
    header = f"ply\nformat binary_little_endian 1.0\nelement vertex {n}\n{props}end_header\n"
    body = np.concatenate([xyz, feats], 1).astype("<f4").tobytes()
    with open(path, "wb") as f:
        f.write(header.encode("ascii") + body)


def read_ply(path: str, d: int = D_OS):
    """Reads exactly what write_ply writes: binary LE, one vertex element of float x y z f0..f{d-1}."""
    with open(path, "rb") as f:
        data = f.read()
    end = data.find(b"end_header\n")
    if not data.startswith(b"ply\n") or end < 0:
        raise ValueError(f"{path}: not a PLY file")
    lines = data[:end].decode("ascii").split("\n")
    if "format binary_little_endian 1.0" not in lines:
        raise ValueError(f"{path}: expected binary_little_endian 1.0")
    n = int(next(ln.split()[2] for ln in lines if ln.startswith("element vertex")))
    names = [ln.split()[2] for ln in lines if ln.startswith("property")]
    want = ["x", "y", "z"] + [f"f{j}" for j in range(d)]
    if names != want or any(ln.split()[1] != "float" for ln in lines if ln.startswith("property")):
        raise ValueError(f"{path}: expected float properties x y z f0..f{d - 1}")
    arr = np.frombuffer(data, dtype="<f4", count=n * len(want), offset=end + len(b"end_header\n"))
    arr = arr.reshape(n, len(want))
    return arr[:, :3].astype(np.float32), arr[:, 3:].astype(np.float32)


def _save_png(path: str, arr: np.ndarray) -> None:
    Image.fromarray(arr).save(path, optimize=True)


def write_dataset(out_dir: str, split: str, count: int, seed: int) -> Dict:
    os.makedirs(out_dir, exist_ok=True)
    samples = []
    for i in range(count):
        s = generate_sample(split, seed, i)
        sid = f"{split}_{i:05d}"
        os.makedirs(os.path.join(out_dir, sid), exist_ok=True)
        _save_png(os.path.join(out_dir, sid, "image.png"), s["image"])
        _save_png(os.path.join(out_dir, sid, "seg.png"), s["seg"])
        _save_png(os.path.join(out_dir, sid, "mask.png"), (s["mask"].astype(np.uint8) * 255))
        write_ply(os.path.join(out_dir, sid, "points.ply"), s["xyz"], s["feats"])
        samples.append({
            "id": sid, "image": f"{sid}/image.png", "seg": f"{sid}/seg.png", "instruction": s["instruction"],
            "description": s["description"], "points": f"{sid}/points.ply", "camera": s["camera"],
            "gt_polygon": [[float(x), float(y)] for x, y in s["gt_polygon"]], "gt_mask": f"{sid}/mask.png",
            "num_objects": s["num_objects"], "reference_in_frame": s["reference_in_frame"],
            "objects": [{"category": o["category"], "colour": o["colour"], "area": o["area"],
                         "polygon": [[float(x), float(y)] for x, y in o["polygon"]]} for o in s["objects"]],
            "target_index": s["target_index"]})
    meta = {"format": FORMAT, "split": split, "width": W, "height": H, "text_encoder": text_embed.NAME,
            "d_os": D_OS, "seed": seed, "count": count, "samples": samples}
    with open(os.path.join(out_dir, "dataset.json"), "w") as f:
        head = json.dumps({k: v for k, v in meta.items() if k != "samples"})[:-1]
        f.write(head + ', "samples": [\n' + ",\n".join(json.dumps(x) for x in samples) + "\n]}\n")
    return meta


def load_dataset(ds_dir: str) -> List[Dict]:
    """Samples of an osmi-synth-v1 directory with their arrays loaded (the same keys generate_sample gives)."""
    path = os.path.join(ds_dir, "dataset.json")
    try:
        with open(path) as f:
            meta = json.load(f)
    except (OSError, ValueError) as exc:
        raise ValueError(f"{path}: cannot read dataset ({exc})") from None
    if meta.get("format") != FORMAT:
        raise ValueError(f"{path}: format is {meta.get('format')!r}, expected {FORMAT!r}")
    def png(rel: str, mode: str) -> np.ndarray:
        with Image.open(os.path.join(ds_dir, rel)) as im:
            return np.asarray(im.convert(mode))

    out = []
    for s in meta["samples"]:
        rgb = lambda k: png(s[k], "RGB")  # noqa: E731
        xyz, feats = read_ply(os.path.join(ds_dir, s["points"]), meta["d_os"])
        mask = png(s["gt_mask"], "L") > 127
        out.append(dict(s, image=rgb("image"), seg=rgb("seg"), mask=mask, xyz=xyz, feats=feats,
                        gt_polygon=np.asarray(s["gt_polygon"], np.float64)))
    return out


def main(argv: Optional[Sequence[str]] = None) -> int:
    ap = argparse.ArgumentParser(description="Write an osmi-synth-v1 dataset split.")
    ap.add_argument("--split", required=True, choices=["val", "test"])
    ap.add_argument("--count", type=int, required=True)
    ap.add_argument("--seed", type=int, required=True)
    ap.add_argument("-o", "--output", required=True)
    args = ap.parse_args(argv)
    if args.count < 1:
        print(f"synth_data: --count must be >= 1, got {args.count}", file=sys.stderr)
        return 2
    try:
        write_dataset(args.output, args.split, args.count, args.seed)
    except OSError as exc:
        print(f"synth_data: cannot write '{args.output}': {exc.strerror}", file=sys.stderr)
        return 1
    print(f"synth_data: wrote {args.count} {args.split} samples to {args.output}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
