"""Issue 6 synthetic data (models/synth_data.py), its evaluation (models/evaluate.py) and the training losses
and checkpoint format (models/train.py)."""
import hashlib
import json
import os
import tempfile
import unittest

import numpy as np
import torch
from PIL import Image

import osmi_test_util  # noqa: F401
import evaluate
import synth_data as sd
import text_embed
import train
from raster import rasterize
from sinkhorn import sinkhorn_cost

TEST_SMALL = os.path.join(osmi_test_util.ROOT, "data", "synth", "test_small")


def _tree_digest(path):
    h = hashlib.sha256()
    for root, _, files in sorted(os.walk(path)):
        for name in sorted(files):
            with open(os.path.join(root, name), "rb") as f:
                h.update(os.path.relpath(os.path.join(root, name), path).encode() + f.read())
    return h.hexdigest()


def _meta():
    with open(os.path.join(TEST_SMALL, "dataset.json")) as f:
        return json.load(f)


class DeterminismTest(unittest.TestCase):
    def test_same_seed_same_bytes(self):
        with tempfile.TemporaryDirectory() as a, tempfile.TemporaryDirectory() as b, \
                tempfile.TemporaryDirectory() as c:
            sd.write_dataset(a, "val", 4, 3)
            sd.write_dataset(b, "val", 4, 3)
            sd.write_dataset(c, "val", 4, 4)
            self.assertEqual(_tree_digest(a), _tree_digest(b))
            self.assertNotEqual(_tree_digest(a), _tree_digest(c))

    def test_splits_are_different_streams(self):
        a, b = sd.generate_sample("train", 0, 5), sd.generate_sample("test", 0, 5)
        self.assertFalse(np.array_equal(a["image"], b["image"]))

    def test_committed_split_matches_generator(self):
        # data/synth/test_small is the first samples of the test split, seed 1; PNG/PLY/JSON are lossless
        meta = _meta()
        loaded = sd.load_dataset(TEST_SMALL)
        for i in (0, len(loaded) - 1):
            s = sd.generate_sample("test", meta["seed"], i)
            self.assertTrue(np.array_equal(loaded[i]["image"], s["image"]))
            self.assertTrue(np.array_equal(loaded[i]["seg"], s["seg"]))
            self.assertTrue(np.array_equal(loaded[i]["mask"], s["mask"]))
            self.assertTrue(np.array_equal(loaded[i]["xyz"], s["xyz"]))
            self.assertTrue(np.array_equal(loaded[i]["feats"], s["feats"]))
            # The polygon is float64 geometry over np.sin/np.cos, whose last bits depend on numpy's
            # SIMD dispatch (its AVX-512 loops differ from libm by an ulp or two; seen: 3e-14 px on an
            # AVX2-only AMD host against data written on an AVX-512 one). 1e-9 px still catches any
            # real change to the generator, which moves vertices by far more.
            np.testing.assert_allclose(loaded[i]["gt_polygon"], s["gt_polygon"], rtol=0, atol=1e-9)
            self.assertEqual(loaded[i]["instruction"], s["instruction"])
            self.assertEqual(loaded[i]["camera"], s["camera"])


class PolygonOrderTest(unittest.TestCase):
    def test_square_known_answer(self):
        # given counter-clockwise on screen (negative shoelace): must be re-oriented, start at (30, 20)
        square = np.array([[10, 10], [10, 30], [30, 30], [30, 10]], np.float64)
        self.assertLess(sd.shoelace(square), 0)
        got = sd.gt_polygon(square, (20.0, 20.0))
        want = [(30, 20), (30, 28), (24, 30), (16, 30), (10, 28), (10, 20), (10, 12), (16, 10), (24, 10), (30, 12)]
        np.testing.assert_allclose(got, np.array(want, np.float64), atol=1e-12)

    def test_generated_polygons_follow_spec_12(self):
        for i in range(60):
            s = sd.generate_sample("train", 11, i, p_single=0.3)
            p, mask = s["gt_polygon"], s["mask"]
            self.assertEqual(p.shape, (10, 2))
            self.assertGreater(sd.shoelace(p), 0)
            cx, cy = sd.mask_centroid(mask)
            self.assertEqual(p[0, 1], cy)                      # on the horizontal through the centroid
            row = int(np.floor(cy))
            inside = np.nonzero(mask[row])[0]
            # the east crossing: the mask's last pixel on that row ends within a pixel of it
            self.assertLess(abs((inside.max() + 1) - p[0, 0]), 1.0, i)
            self.assertGreater(p[0, 0], cx)
            # index 1 follows clockwise on screen: from the east point the contour goes down (y grows)
            self.assertGreater(p[1, 1], p[0, 1] - 1e-9, i)


class InstructionTest(unittest.TestCase):
    @staticmethod
    def obj(cat, col, cx, cy, in_frame=True, world=None):
        return {"category": cat, "colour": col, "cx": cx, "cy": cy, "in_frame": in_frame,
                "world": np.array(world if world is not None else [cx / 64, cy / 64, 2.0])}

    def test_resolver_rejects_ambiguity(self):
        o = self.obj
        scene = [o("cup", "red", 20, 60), o("cup", "red", 100, 60), o("plant", "green", 60, 60)]
        self.assertIsNone(sd.resolve({"category": "cup", "colour": "red", "relation": None}, scene))
        self.assertEqual(sd.resolve({"category": "cup", "colour": "red", "relation": "left of", "ref": 2}, scene), 0)
        self.assertEqual(sd.resolve({"category": "cup", "colour": "red", "relation": "right of", "ref": 2}, scene), 1)
        self.assertEqual(sd.resolve({"category": "cup", "colour": None, "relation": "second from the left"},
                                    scene), 1)
        # a relation that holds only by less than the margin is ambiguous
        close = [o("cup", "red", 57, 30), o("cup", "red", 100, 60), o("plant", "green", 60, 60)]
        self.assertIsNone(sd.resolve({"category": "cup", "colour": "red", "relation": "left of", "ref": 2}, close))
        # the reference must itself be unique by its words
        two_plants = scene + [o("plant", "green", 60, 110)]
        self.assertIsNone(sd.resolve({"category": "cup", "colour": "red", "relation": "left of", "ref": 2},
                                     two_plants))
        # out-of-frame reference: 3D distance decides "closest to"; image relations are refused
        oof = [o("cup", "red", 20, 60, world=[-0.7, 0, 2]), o("cup", "blue", 100, 60, world=[0.6, 0, 2]),
               o("bottle", "white", 150, 60, in_frame=False, world=[1.5, 0, 2])]
        self.assertEqual(sd.resolve({"category": "cup", "colour": None, "relation": "closest to", "ref": 2}, oof), 1)
        self.assertIsNone(sd.resolve({"category": "cup", "colour": None, "relation": "left of", "ref": 2}, oof))

    def test_generated_instructions_pick_the_target(self):
        n_oof, n_rel = 0, 0
        for i in range(150):
            s = sd.generate_sample("val", 5, i)
            expr, objs = s["expression"], s["scene_objects"]
            self.assertEqual(sd.resolve(expr, objs), s["scene_target"])
            self.assertIn(sd.expression_text(expr, objs) + ".", s["instruction"])
            tgt = objs[s["scene_target"]]
            self.assertTrue(tgt["in_frame"])
            if expr.get("relation") is None:  # attribute-only: independently, the (category, colour) is unique
                same = [x for x in objs if x["in_frame"] and (x["category"], x["colour"]) ==
                        (tgt["category"], tgt["colour"])]
                self.assertEqual(len(same), 1)
            else:
                n_rel += 1
            if not s["reference_in_frame"]:
                n_oof += 1
                self.assertFalse(objs[expr["ref"]]["in_frame"])
                self.assertNotIn(tgt["colour"] + " " + tgt["category"], s["instruction"])
        self.assertGreater(n_oof, 10)     # about 18% of 2-3 object scenes
        self.assertGreater(n_rel, 60)


class NearestTest(unittest.TestCase):
    def test_ties_go_to_the_lower_index(self):
        xyz = np.array([[2, 0, 0], [0, 1, 0], [1, 0, 0], [0, 0, -1], [0.5, 0, 0]], np.float32)
        self.assertEqual(list(sd.select_nearest(xyz, [0.0, 0.0, 0.0], 3)), [4, 1, 2])

    def test_distances_in_float64(self):
        # these two squared distances are equal in float32 (ulp 8 at 1e8) but not in float64
        x1 = np.float32(1.0)
        x2 = np.nextafter(np.float32(1.0), np.float32(2.0))
        xyz = np.array([[x1, 0, 0], [x2, 0, 0]], np.float32)
        cam = [1.0e4, 0.0, 0.0]
        d32 = (np.float32(cam[0]) - xyz[:, 0]) ** 2
        self.assertEqual(d32[0], d32[1])
        self.assertEqual(list(sd.select_nearest(xyz, cam, 1)), [1])

    def test_nearest_points_lie_on_the_target(self):
        for i in range(20):
            s = sd.generate_sample("test", 2, i)
            feats = sd.ova_features(s["xyz"], s["feats"], s["camera"])
            t = s["objects"][s["target_index"]]
            code = sd._code(sd.CATEGORIES.index(t["category"]), sd.COLOUR_NAMES.index(t["colour"]))
            self.assertLess(float(np.abs(feats.mean(0) - code).max()), 0.15)


class DatasetFormatTest(unittest.TestCase):
    def test_test_small_schema(self):
        meta = _meta()
        for k, v in {"format": "osmi-synth-v1", "split": "test", "width": 128, "height": 128,
                     "text_encoder": text_embed.NAME, "d_os": 32}.items():
            self.assertEqual(meta[k], v)
        self.assertGreaterEqual(len(meta["samples"]), 16)
        for s in meta["samples"]:
            for k in ("id", "image", "seg", "instruction", "description", "points", "camera", "gt_polygon",
                      "gt_mask", "num_objects", "reference_in_frame", "objects"):
                self.assertIn(k, s)
            for k, mode in (("image", "RGB"), ("seg", "RGB"), ("gt_mask", "L")):
                with Image.open(os.path.join(TEST_SMALL, s[k])) as im:
                    self.assertEqual((im.mode, im.size), (mode, (128, 128)), s[k])
                    if k == "gt_mask":
                        m = np.asarray(im)
            self.assertTrue(set(np.unique(m)) <= {0, 255})
            self.assertEqual(len(s["camera"]), 3)
            self.assertEqual(np.asarray(s["gt_polygon"]).shape, (10, 2))
            self.assertIn(s["num_objects"], (2, 3))
            self.assertEqual(len(s["objects"]), s["num_objects"])
            xyz, feats = sd.read_ply(os.path.join(TEST_SMALL, s["points"]))
            self.assertEqual(feats.shape[1], 32)
            self.assertGreaterEqual(len(xyz), 10)
            with open(os.path.join(TEST_SMALL, s["points"]), "rb") as f:
                self.assertIn(b"format binary_little_endian 1.0\nelement vertex", f.read(200))


class EvaluateTest(unittest.TestCase):
    def test_gt_polygons_score_near_one(self):
        samples = sd.load_dataset(TEST_SMALL)
        gt = np.stack([s["gt_polygon"] / 128.0 for s in samples])
        res = evaluate.score(gt, samples, 128, 128, 0.01)
        self.assertGreater(res["miou"], 88.0)
        self.assertGreater(min(res["ious"]), 0.8)
        self.assertEqual(res["p50"], 100.0)
        self.assertLess(res["pml"], 0.01)
        # shifting every polygon by 40 px must destroy the overlap
        bad = evaluate.score(np.clip(gt + 40.0 / 128, 0, 1), samples, 128, 128, 0.01)
        self.assertLess(bad["miou"], 10.0)
        self.assertGreater(bad["pml"], 0.2)
        self.assertEqual(res["ious"], evaluate.gt_polygon_iou(samples))

    def test_baselines(self):
        samples = sd.load_dataset(TEST_SMALL)
        pred = evaluate.baseline_predictions("largest", samples, 128, 128)
        for p, s in zip(pred, samples):
            big = max(s["objects"], key=lambda o: o["area"])
            self.assertEqual(big["area"], max(o["area"] for o in s["objects"]))
            if s["objects"][s["target_index"]] is big:
                self.assertGreater(evaluate.iou(rasterize(p * 128, 128, 128), s["mask"]), 0.8)


class TrainPieceTest(unittest.TestCase):
    def test_batched_pml_equals_reference(self):
        g = torch.Generator().manual_seed(0)
        pred, gt = torch.rand(4, 10, 2, generator=g), torch.rand(4, 10, 2, generator=g)
        want = np.mean([float(sinkhorn_cost(p, y, 0.01, num_iter_max=100, stop_thr=0.0, grad_eps=1e-12)[0])
                        for p, y in zip(pred, gt)])
        self.assertLess(abs(float(train.pml_batch(pred, gt, 0.01)) - want), 1e-9)

    def test_checkpoint_metadata(self):
        from config import load_config
        from osmi3d import OSMI3D, load_checkpoint
        from safetensors_io import load_file
        cfg = load_config("demo")
        model = OSMI3D(cfg)
        with tempfile.TemporaryDirectory() as d:
            path = os.path.join(d, "ck.safetensors")
            train.save_checkpoint(cfg, model.state_dict(), path)
            _, meta = load_file(path)
            self.assertEqual(meta["text_encoder"], "osmi-hash-v1")
            self.assertEqual(json.loads(meta["config"]), json.loads(cfg.to_json()))
            _, back = load_checkpoint(path)
            w = model.state_dict()["otvp.vertex_head.weight"]
            self.assertTrue(torch.equal(back.state_dict()["otvp.vertex_head.weight"], w.half().float()))

    def test_schedules(self):
        self.assertEqual(train.p_single(0, 1000), 1.0)
        self.assertAlmostEqual(train.p_single(999, 1000), 0.1)
        self.assertAlmostEqual(train.lr_factor(train.WARMUP - 1, 1000), 1.0)
        self.assertAlmostEqual(train.lr_factor(1000, 1000), 0.1)
        # staged curriculum: 1 object, then at most 2, then the test distribution's 2-3
        self.assertEqual([train.max_objects(s, 1000) for s in (0, 349, 350, 999)], [2, 2, 3, 3])
        self.assertAlmostEqual(train.p_single(300, 1000), 0.25)
        # constant lr for the first half (session 2's cosine reached its floor while val still rose)
        self.assertEqual(train.lr_factor(499, 1000), 1.0)
        self.assertLess(train.lr_factor(750, 1000), 1.0)
        self.assertGreater(train.lr_factor(750, 1000), 0.1)

    def test_max_objects_caps_scenes(self):
        counts = {sd.generate_sample("train", 3, i, 0.0, max_objects=2)["num_objects"] for i in range(12)}
        self.assertEqual(counts, {2})
        with self.assertRaises(ValueError):
            sd.generate_sample("train", 3, 0, 0.0, max_objects=4)

    def test_rank_shares_make_the_global_batch(self):
        """Data-parallel training sees the same 32 samples per step as one process, split in rank order."""
        from config import load_config
        from osmi3d import OSMI3D
        names = OSMI3D(load_config("demo")).input_names()
        one_x, one_y = train.train_batch(5, 400, 1000, names, 0, 1)
        parts = [train.train_batch(5, 400, 1000, names, r, 2) for r in range(2)]
        self.assertTrue(torch.equal(one_y, torch.cat([p[1] for p in parts])))
        for n in names:
            self.assertTrue(torch.equal(one_x[n], torch.cat([p[0][n] for p in parts])), n)


if __name__ == "__main__":
    unittest.main()
