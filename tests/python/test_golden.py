"""Checkpoint and golden files: the committed tiny pair is reproducible and self-consistent, a demo pair
generated now round-trips through the CLI scripts, low-precision checkpoints load, bad files are refused."""
import copy
import dataclasses
import json
import os
import subprocess
import tempfile
import unittest

import numpy as np
import torch

import osmi_test_util
from config import load_config
from make_checkpoint import build_random_state, write_checkpoint
from osmi3d import load_checkpoint
from raster import vertices_to_mask
from safetensors_io import load_file, save_file
from synthetic import model_kwargs, random_inputs

TINY_DIR = os.path.join(osmi_test_util.DATA, "e2e_tiny")
TINY_SEED = 20          # models/README.md: make_test_data.py --config tiny --seed 20
INPUTS = ("img", "seg", "h_llp", "h_vci", "ova_feats")
DBG = {"img.V1", "img.V2", "img.V3", "seg.V1", "seg.V2", "seg.V3", "F_img", "F_seg", "X0", "h_ova", "M", "S_a",
       "Z", "P", "Mem", "T"}


def close(test, got, want, name):
    tol = 1e-4 * (1 + float(want.abs().max()))  # §13 per-module tolerance
    test.assertLessEqual(float((got.float() - want.float()).abs().max()), tol, name)


def script(name, *args):
    return subprocess.run([osmi_test_util.PYTHON, os.path.join(osmi_test_util.MODELS, name), *args],
                          capture_output=True, text=True, env={**os.environ, "OMP_NUM_THREADS": "1"})


def check_golden(test, golden_path, ckpt_path):
    cfg, model = load_checkpoint(ckpt_path)
    gold, meta = load_file(golden_path)
    test.assertEqual(meta["format"], "osmi-golden-1")
    test.assertEqual(json.loads(meta["config"]), cfg.to_dict())
    expected = {"img", "seg", "h_llp", "h_vci", "ova_feats", "img_u8", "seg_u8", "vertices", "mask"}
    expected |= {"dbg." + k for k in DBG}
    if not cfg.use_seg:
        expected -= {"seg", "seg_u8", "dbg.seg.V1", "dbg.seg.V2", "dbg.seg.V3", "dbg.F_seg"}
    if not cfg.use_vci:
        expected -= {"h_vci"}
    if not cfg.use_ova:
        expected -= {"ova_feats", "dbg.h_ova"}
    test.assertEqual(set(gold), expected)
    # inputs are what the documented generator produces for this seed
    regen = random_inputs(cfg, int(meta["seed"]))
    for k, v in regen.items():
        test.assertTrue(torch.equal(gold[k], torch.from_numpy(v)), k)
    test.assertEqual(gold["img_u8"].dtype, torch.uint8)
    for k in ("h_llp", "h_vci"):
        if k in gold:
            test.assertAlmostEqual(float(gold[k].double().norm()), 1.0, places=6)  # ada-002-like unit norm
    torch.testing.assert_close(gold["img"][0], gold["img_u8"].permute(2, 0, 1).float() * np.float32(cfg.pixel_scale))
    with torch.no_grad():
        y, dbg = model(**{k: gold[k] for k in INPUTS if k in gold}, return_intermediates=True)
    test.assertEqual(list(gold["vertices"].shape), [cfg.N_q, 2])
    # Another CPU (other oneDNN kernels) may round differently; stay well inside §13's 1e-4.
    test.assertLessEqual(float((y[0] - gold["vertices"]).abs().max()), 3e-5)
    # Conditioning: the float64 model must agree too, or no float32 implementation could meet 1e-4.
    model64 = copy.deepcopy(model).double()
    with torch.no_grad():
        y64 = model64(**{k: gold[k].double() for k in INPUTS if k in gold})
    test.assertLessEqual(float((y64[0] - gold["vertices"].double()).abs().max()), 3e-5, "ill-conditioned")
    for k in dbg:
        close(test, dbg[k], gold["dbg." + k], k)
    # mask is the §10 rasterisation of the stored vertices, bit for bit; the output is not degenerate
    mask = vertices_to_mask(gold["vertices"].numpy(), cfg.H, cfg.W)
    test.assertTrue(np.array_equal(gold["mask"].numpy(), mask.astype(np.uint8)))
    test.assertTrue(mask.any())
    v = gold["vertices"]
    test.assertTrue(bool(((v > 0.002) & (v < 0.998)).all()), "vertices saturated")
    test.assertGreater(float(v.std(dim=0).min()), 0.01, "vertices collapsed to one point")
    return cfg, model, gold


class CommittedTinyTest(unittest.TestCase):
    def test_tiny_golden_matches_live_model(self):
        cfg, _, _ = check_golden(self, os.path.join(TINY_DIR, "golden.safetensors"),
                                 os.path.join(TINY_DIR, "checkpoint.safetensors"))
        self.assertEqual(cfg, load_config("tiny"))

    def test_tiny_checkpoint_content(self):
        path = os.path.join(TINY_DIR, "checkpoint.safetensors")
        self.assertLess(os.path.getsize(path), 2 * 1024 * 1024)
        t, meta = load_file(path)
        self.assertEqual(json.loads(meta["config"]), load_config("tiny").to_dict())
        nbt = [k for k in t if k.endswith("num_batches_tracked")]
        self.assertTrue(nbt)
        for k in nbt:
            self.assertEqual((t[k].dtype, t[k].shape, int(t[k])), (torch.int64, torch.Size([]), 0))
        for k, v in t.items():
            if k not in nbt:
                self.assertEqual(v.dtype, torch.float32, k)
        # BN statistics are non-trivial, so BN folding is really exercised
        var = torch.cat([v for k, v in t.items() if k.endswith("running_var")])
        mean = torch.cat([v for k, v in t.items() if k.endswith("running_mean")])
        self.assertGreater(float(var.std()), 0.01)
        self.assertGreater(float(mean.abs().mean()), 0.01)
        self.assertTrue(bool((var > 0).all()))

    def test_tiny_checkpoint_is_reproducible(self):
        committed, _ = load_file(os.path.join(TINY_DIR, "checkpoint.safetensors"))
        state = build_random_state(load_config("tiny"), TINY_SEED)
        self.assertEqual(set(committed), set(state))
        for k, v in state.items():
            # BN stats and the vertex head come from a float32 calibration pass, whose last bits vary
            # from run to run (oneDNN); a different seed or init rule would differ by O(0.1).
            torch.testing.assert_close(committed[k], v, atol=1e-4, rtol=1e-3, msg=k)


class GeneratedDemoTest(unittest.TestCase):
    def test_demo_pair_via_cli(self):
        with tempfile.TemporaryDirectory() as tmp:
            r = script("make_test_data.py", "--config", "demo", "--seed", "7", "-o", tmp)
            self.assertEqual(r.returncode, 0, r.stderr)
            cfg, _, _ = check_golden(self, os.path.join(tmp, "golden.safetensors"),
                                     os.path.join(tmp, "checkpoint.safetensors"))
            self.assertEqual(cfg, load_config("demo"))

    def test_ablation_pairs_via_cli(self):
        with tempfile.TemporaryDirectory() as tmp:
            for sets in (["use_vci=false"], ["use_ova=false"], ["use_seg=false", "d_sbae=32"]):
                out = os.path.join(tmp, sets[0])
                args = [a for kv in sets for a in ("--set", kv)]
                r = script("make_test_data.py", "--config", "tiny", "--seed", "30", *args, "-o", out)
                self.assertEqual(r.returncode, 0, r.stderr)
                cfg, _, _ = check_golden(self, os.path.join(out, "golden.safetensors"),
                                         os.path.join(out, "checkpoint.safetensors"))
                field = sets[0].split("=")[0]
                self.assertFalse(getattr(cfg, field))
                with open(os.path.join(out, "config.json")) as fh:
                    self.assertEqual(json.load(fh), cfg.to_dict())
        r = script("make_test_data.py", "--config", "tiny", "--seed", "1", "--set", "use_seg=false", "-o", tmp)
        self.assertEqual(r.returncode, 2)
        self.assertRegex(r.stderr, "^make_test_data: config: 'd_sbae' must equal C3 x branches")

    def test_half_precision_checkpoints(self):
        # A F16/BF16 file must load to exactly the f32 model whose weights were rounded to that dtype.
        cfg = load_config("tiny")
        state = build_random_state(cfg, 3)
        inputs = model_kwargs(random_inputs(cfg, 99))
        with tempfile.TemporaryDirectory() as tmp:
            for dtype, tdtype in (("F16", torch.float16), ("BF16", torch.bfloat16)):
                path = os.path.join(tmp, dtype + ".safetensors")
                write_checkpoint(cfg, state, path, dtype)
                t, _ = load_file(path)
                self.assertEqual({v.dtype for k, v in t.items() if not k.endswith("num_batches_tracked")},
                                 {tdtype})
                _, model = load_checkpoint(path)
                rounded = {k: v if v.dtype == torch.int64 else v.to(tdtype).float() for k, v in state.items()}
                ref_path = os.path.join(tmp, dtype + "_as_f32.safetensors")
                write_checkpoint(cfg, rounded, ref_path, "F32")
                _, ref = load_checkpoint(ref_path)
                with torch.no_grad():
                    self.assertTrue(torch.equal(model(**inputs), ref(**inputs)), dtype)
                self.assertFalse(all(torch.equal(rounded[k], state[k]) for k in state), dtype)  # really rounded


class BadCheckpointTest(unittest.TestCase):
    @classmethod
    def setUpClass(cls):
        cls.tmp = tempfile.TemporaryDirectory()
        cls.cfg = load_config("tiny")
        cls.state = dict(build_random_state(cls.cfg, 5))

    @classmethod
    def tearDownClass(cls):
        cls.tmp.cleanup()

    def save(self, tensors, meta=None):
        path = os.path.join(self.tmp.name, "bad.safetensors")
        save_file(dict(tensors), path, {"config": self.cfg.to_json()} if meta is None else meta)
        return path

    def test_missing_unexpected_misshaped(self):
        s = dict(self.state)
        del s["otvp.vertex_head.bias"]
        with self.assertRaisesRegex(ValueError, "missing tensor 'otvp.vertex_head.bias'"):
            load_checkpoint(self.save(s))
        s = {**self.state, "otvp.extra.weight": torch.zeros(2)}
        with self.assertRaisesRegex(ValueError, "unexpected tensor 'otvp.extra.weight'"):
            load_checkpoint(self.save(s))
        s = {**self.state, "otvp.query_embed.weight": torch.zeros(9, 32)}
        with self.assertRaisesRegex(ValueError, "'otvp.query_embed.weight' has shape \\[9, 32\\], expected \\[10, 32\\]"):
            load_checkpoint(self.save(s))
        with self.assertRaisesRegex(ValueError, "no config"):
            load_checkpoint(self.save(self.state, meta={}))

    def test_num_batches_tracked_is_optional(self):
        s = {k: v for k, v in self.state.items() if not k.endswith("num_batches_tracked")}
        load_checkpoint(self.save(s))

    def test_ablation_checkpoint_needs_matching_config(self):
        cfg = dataclasses.replace(self.cfg, use_ova=False)
        with self.assertRaisesRegex(ValueError, "unexpected tensor 'ova.upsample"):
            load_checkpoint(self.save(self.state, {"config": cfg.to_json()}))

    def test_cli_errors_are_one_line(self):
        r = script("make_checkpoint.py", "--config", "nonexistent", "--seed", "1", "-o", "/dev/null")
        self.assertEqual(r.returncode, 2)
        self.assertRegex(r.stderr, "^make_checkpoint: config: cannot read '.*nonexistent'")
        self.assertEqual(r.stderr.count("\n"), 1)
        truncated = os.path.join(self.tmp.name, "trunc.safetensors")
        with open(os.path.join(TINY_DIR, "checkpoint.safetensors"), "rb") as src, open(truncated, "wb") as dst:
            dst.write(src.read(5000))
        r = script("make_golden.py", "--checkpoint", truncated, "--seed", "1", "-o", os.path.join(self.tmp.name, "g"))
        self.assertEqual(r.returncode, 2)
        self.assertRegex(r.stderr, "^make_golden: safetensors: .*header length 4[0-9]+ exceeds the file")
        self.assertEqual(r.stderr.count("\n"), 1)
        with open(os.path.join(TINY_DIR, "checkpoint.safetensors"), "rb") as src, open(truncated, "wb") as dst:
            dst.write(src.read()[:-100])
        r = script("make_golden.py", "--checkpoint", truncated, "--seed", "1", "-o", os.path.join(self.tmp.name, "g"))
        self.assertEqual(r.returncode, 2)
        self.assertRegex(r.stderr, "^make_golden: safetensors: .*(outside|tensors cover)")
        self.assertEqual(r.stderr.count("\n"), 1)


if __name__ == "__main__":
    unittest.main()
