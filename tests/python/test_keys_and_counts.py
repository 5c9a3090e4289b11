"""State-dict names and shapes vs spec §6.2, counts vs the §8 table (built on the meta device)."""
import dataclasses
import unittest

import osmi_test_util  # noqa: F401
from config import load_config
from count import count
from osmi3d import OSMI3D

PAPER_ROWS = [
    ("sbae.vis_enc_img", 56_322_784, 48_237_772_800), ("sbae.vis_enc_seg", 56_322_784, 48_237_772_800),
    ("sbae.fusion_img", 36_642_304, 11_521_228_800), ("sbae.fusion_seg", 36_642_304, 11_521_228_800),
    ("ova", 1_181_184, 11_796_480), ("sbae.lang_proj", 9_439_232, 9_437_184),
    ("sbae.cross_attn", 75_560_960, 18_372_591_616), ("otvp.input_proj", 525_056, 157_286_400),
    ("otvp.encoder", 2_369_280, 846_028_800), ("otvp.decoder", 3_160_832, 150_251_520),
    ("otvp.query_embed", 2_560, 0), ("otvp.vertex_head", 514, 5_120)]
DEMO_ROWS = [
    ("sbae.vis_enc_img", 373_292, 16_842_752), ("sbae.vis_enc_seg", 373_292, 16_842_752),
    ("sbae.fusion_img", 573_376, 9_601_024), ("sbae.fusion_seg", 573_376, 9_601_024),
    ("ova", 2_112, 20_480), ("sbae.lang_proj", 49_408, 49_152),
    ("sbae.cross_attn", 1_187_584, 15_220_736), ("otvp.input_proj", 16_576, 262_144),
    ("otvp.encoder", 100_416, 1_671_168), ("otvp.decoder", 150_848, 1_721_856),
    ("otvp.query_embed", 640, 0), ("otvp.vertex_head", 130, 1_280)]


def shapes(cfg):
    return {k: list(v.shape) for k, v in OSMI3D(cfg, device="meta").state_dict().items()}


class PaperKeysTest(unittest.TestCase):
    @classmethod
    def setUpClass(cls):
        cls.sd = OSMI3D(load_config("paper"), device="meta").state_dict()

    def test_entry_counts(self):
        sd = self.sd
        self.assertEqual(len(sd), 883)
        nbt = [k for k in sd if k.endswith("num_batches_tracked")]
        stats = [k for k in sd if k.endswith("running_mean") or k.endswith("running_var")]
        self.assertEqual(len(nbt), 124)
        self.assertEqual(len(stats), 248)
        self.assertEqual(len(sd) - len(nbt) - len(stats), 511)
        self.assertEqual(sum(sd[k].numel() for k in stats), 105_216)
        self.assertTrue(all(sd[k].shape == () for k in nbt))

    def test_spot_names_and_shapes(self):
        expect = {
            "sbae.vis_enc_img.darknet.0.conv.weight": [32, 3, 3, 3],
            "sbae.vis_enc_seg.darknet.1.bn.running_var": [64],
            "sbae.vis_enc_img.darknet.2.module_list.0.0.conv.weight": [32, 64, 1, 1],
            "sbae.vis_enc_img.darknet.6.module_list.7.1.conv.weight": [256, 128, 3, 3],
            "sbae.vis_enc_seg.darknet.8.module_list.7.0.bn.weight": [256],
            "sbae.vis_enc_img.darknet.10.module_list.3.1.conv.weight": [1024, 512, 3, 3],
            "sbae.vis_enc_img.darknet.11.module_list.1.0.conv.weight": [512, 1024, 1, 1],
            "sbae.vis_enc_img.darknet.12.conv.weight": [512, 1024, 1, 1],
            "sbae.vis_enc_img.darknet.13.bn.bias": [1024],
            "sbae.fusion_img.down_bot2mid.1.conv.weight": [256, 256, 3, 3],
            "sbae.fusion_seg.down_mid2top.1.conv.weight": [768, 768, 3, 3],
            "sbae.fusion_img.top_project.0.conv.weight": [1792, 1792, 3, 3],
            "sbae.fusion_seg.top_project.1.conv.weight": [1024, 1792, 1, 1],
            "ova.upsample.weight": [1536, 768],
            "sbae.lang_proj.weight": [2048, 4608],
            "sbae.cross_attn.layers.1.self_attn.in_proj_weight": [6144, 2048],
            "sbae.cross_attn.layers.0.multihead_attn.out_proj.bias": [2048],
            "sbae.cross_attn.layers.1.linear1.weight": [1024, 2048],
            "sbae.cross_attn.layers.0.norm3.weight": [2048],
            "otvp.input_proj.conv.weight": [256, 2048, 1, 1],
            "otvp.input_proj.conv.bias": [256],
            "otvp.input_proj.gn.weight": [256],
            "otvp.encoder.layers.2.self_attn.in_proj_bias": [768],
            "otvp.encoder.layers.0.linear2.weight": [256, 1024],
            "otvp.decoder.layers.2.multihead_attn.in_proj_weight": [768, 256],
            "otvp.decoder.layers.1.norm3.bias": [256],
            "otvp.decoder.norm.weight": [256],
            "otvp.query_embed.weight": [10, 256],
            "otvp.vertex_head.weight": [2, 256],
            "otvp.vertex_head.bias": [2],
        }
        for k, shape in expect.items():
            self.assertIn(k, self.sd)
            self.assertEqual(list(self.sd[k].shape), shape, k)

    def test_no_names_outside_spec(self):
        for k in self.sd:
            self.assertTrue(k.split(".")[0] in ("sbae", "ova", "otvp"), k)
        self.assertNotIn("sbae.cross_attn.norm.weight", self.sd)    # stock decoder built with norm=None
        self.assertNotIn("otvp.encoder.norm.weight", self.sd)       # SeqTR encoder has no final norm
        self.assertNotIn("sbae.vis_enc_img.darknet.6.module_list.8.0.conv.weight", self.sd)
        self.assertNotIn("sbae.vis_enc_img.darknet.11.module_list.2.0.conv.weight", self.sd)


class DemoAndAblationKeysTest(unittest.TestCase):
    def test_demo_has_single_blocks(self):
        sd = shapes(load_config("demo"))
        self.assertEqual(len(sd), 427)
        for mod in (2, 4, 6, 8, 10, 11):
            self.assertIn(f"sbae.vis_enc_img.darknet.{mod}.module_list.0.1.conv.weight", sd)
            self.assertNotIn(f"sbae.vis_enc_img.darknet.{mod}.module_list.1.0.conv.weight", sd)
        self.assertEqual(sd["sbae.fusion_img.top_project.0.conv.weight"], [224, 224, 3, 3])
        self.assertEqual(sd["sbae.lang_proj.weight"], [256, 192])

    def test_ablations_drop_modules_and_keep_names(self):
        paper = load_config("paper")
        full = shapes(paper)
        no_vci = shapes(dataclasses.replace(paper, use_vci=False))
        self.assertEqual(no_vci["sbae.lang_proj.weight"], [2048, 3072])
        self.assertEqual(set(no_vci), set(full))
        no_ova = shapes(dataclasses.replace(paper, use_ova=False))
        self.assertEqual(set(full) - set(no_ova), {"ova.upsample.weight", "ova.upsample.bias"})
        self.assertEqual(no_ova["sbae.lang_proj.weight"], [2048, 3072])
        no_seg = shapes(dataclasses.replace(paper, use_seg=False, d_sbae=1024))
        dropped = set(full) - set(no_seg)
        self.assertTrue(all(k.startswith(("sbae.vis_enc_seg.", "sbae.fusion_seg.")) for k in dropped))
        self.assertFalse(any(k.startswith(("sbae.vis_enc_seg.", "sbae.fusion_seg.")) for k in no_seg))
        self.assertEqual(no_seg["otvp.input_proj.conv.weight"], [256, 1024, 1, 1])
        self.assertEqual(no_seg["sbae.cross_attn.layers.0.self_attn.in_proj_weight"], [3072, 1024])


class CountTest(unittest.TestCase):
    def check(self, name, rows, params, macs, buffers):
        res = count(load_config(name))
        self.assertEqual(res["rows"], rows)
        self.assertEqual((res["params"], res["macs"]), (params, macs))
        # §8's BN buffer count includes the int64 num_batches_tracked scalars (105,216 + 124 for paper).
        self.assertEqual(res["buffers"], buffers)

    def test_paper_table(self):
        self.check("paper", PAPER_ROWS, 278_169_794, 139_065_400_320, 105_340)

    def test_demo_table(self):
        self.check("demo", DEMO_ROWS, 3_401_050, 71_834_368, 6_000)

    def test_letterboxed_paper_macs(self):
        cfg = dataclasses.replace(load_config("paper"), H=640)
        res = count(cfg)
        self.assertEqual((res["params"], res["macs"]), (278_169_794, 185_787_755_520))

    def test_sub_rows_of_section_4(self):
        # §4.1/4.6/4.7 per-layer figures, from a count of single modules.
        from count import _mha_macs  # noqa: F401  (the attention rule is exercised via these totals)
        cfg = load_config("paper")
        model = OSMI3D(cfg, device="meta")
        dn = model.sbae.vis_enc_img.darknet
        self.assertEqual(sum(p.numel() for p in dn[6].parameters()), 2_627_584)
        self.assertEqual(sum(p.numel() for p in dn[11].parameters()), 10_491_904)
        self.assertEqual(sum(p.numel() for p in model.sbae.cross_attn.layers[0].parameters()), 37_780_480)
        self.assertEqual(sum(p.numel() for p in model.otvp.encoder.layers[0].parameters()), 789_760)
        self.assertEqual(sum(p.numel() for p in model.otvp.decoder.layers[0].parameters()), 1_053_440)


class CountCliTest(unittest.TestCase):
    def test_json_output_and_bad_config(self):
        import json
        import os
        import subprocess
        cmd = [osmi_test_util.PYTHON, os.path.join(osmi_test_util.MODELS, "count.py")]
        r = subprocess.run(cmd + ["--config", "demo", "--json"], capture_output=True, text=True)
        self.assertEqual(r.returncode, 0, r.stderr)
        out = json.loads(r.stdout)
        self.assertEqual((out["params"], out["macs"], out["buffers"]), (3_401_050, 71_834_368, 6_000))
        self.assertEqual([row["module"] for row in out["rows"]], [r[0] for r in DEMO_ROWS])
        r = subprocess.run(cmd + ["--config", "/nonexistent.json"], capture_output=True, text=True)
        self.assertEqual(r.returncode, 2)
        self.assertRegex(r.stderr, "^count: config: cannot read")


if __name__ == "__main__":
    unittest.main()
