"""models/train.py is reproducible from one command with a fixed seed (issue 6): two short runs of the
default two-process data-parallel training, PML phase and L1-only ablation branch included, write
byte-identical checkpoints and the same learning curve."""
import hashlib
import json
import os
import tempfile
import unittest

import osmi_test_util  # noqa: F401  (puts models/ on sys.path)
import train


def run(out_dir, seed):
    # 8 steps: L1 to the switch at 7, one PML step, then the ablation's one L1 step; validation at 4 and 8
    args = ["--config", "demo", "--steps", "8", "--seed", str(seed), "--out", out_dir, "--eval-every", "4",
            "--log-every", "4", "--val-count", "4", "--no-test", "--procs", "2"]
    assert train.main(args) == 0
    with open(os.path.join(out_dir, "curve.json")) as f:
        curve = json.load(f)
    files = {}
    for name in ("demo.safetensors", "demo_l1only.safetensors"):
        with open(os.path.join(out_dir, name), "rb") as f:
            files[name] = hashlib.sha256(f.read()).hexdigest()
    return files, curve


class TrainReproTest(unittest.TestCase):
    def test_same_seed_same_bytes(self):
        with tempfile.TemporaryDirectory() as a, tempfile.TemporaryDirectory() as b:
            fa, ca = run(a, 5)
            fb, cb = run(b, 5)
        for name in fa:
            self.assertEqual(fa[name], fb[name], name)
        self.assertEqual([r["loss"] for r in ca["train"]], [r["loss"] for r in cb["train"]])
        self.assertEqual([r["miou"] for r in ca["val"]], [r["miou"] for r in cb["val"]])
        self.assertEqual([r["branch"] for r in ca["train"]], ["shared", "shared", "main", "l1only"])
        self.assertEqual([r["branch"] for r in ca["val"]], ["shared", "main", "l1only"])


if __name__ == "__main__":
    unittest.main()
