import json
import os
import tempfile
import unittest

import osmi_test_util  # noqa: F401
from config import REQUIRED, Config, ConfigError, config_from_json, load_config


def paper_dict():
    with open(os.path.join(osmi_test_util.MODELS, "configs", "paper.json")) as fh:
        return json.load(fh)


class ConfigTest(unittest.TestCase):
    def test_builtin_configs_parse(self):
        paper = load_config("paper")
        self.assertEqual((paper.H, paper.W, paper.C1, paper.C2, paper.C3), (480, 640, 256, 512, 1024))
        self.assertEqual(paper.d_hmix, 4608)
        self.assertEqual(paper.grid, (15, 20))
        demo = load_config("demo")
        self.assertEqual((demo.C3, demo.d_hmix, demo.grid), (128, 192, (4, 4)))
        self.assertEqual(load_config("tiny").d_sbae, 64)

    def test_optional_defaults_are_the_paper_config(self):
        raw = {k: v for k, v in paper_dict().items() if k in REQUIRED}
        self.assertEqual(Config.from_dict(raw), load_config("paper"))

    def test_missing_required_field_is_named(self):
        for name in REQUIRED:
            raw = paper_dict()
            del raw[name]
            with self.assertRaisesRegex(ConfigError, f"missing required field '{name}'"):
                Config.from_dict(raw)

    def test_json_round_trip(self):
        cfg = load_config("demo")
        self.assertEqual(config_from_json(cfg.to_json()), cfg)

    def test_unknown_field_is_named(self):
        raw = paper_dict()
        raw["d_modle"] = 3
        with self.assertRaisesRegex(ConfigError, "unknown field 'd_modle'"):
            Config.from_dict(raw)

    def test_missing_optional_field_takes_default(self):
        raw = paper_dict()
        del raw["pml_reg"], raw["use_seg"]
        cfg = Config.from_dict(raw)
        self.assertEqual((cfg.pml_reg, cfg.use_seg), (0.01, True))

    def check_rejects(self, pattern, **changes):
        raw = paper_dict()
        raw.update(changes)
        with self.assertRaisesRegex(ConfigError, pattern):
            Config.from_dict(raw)

    def test_derived_width_rules(self):
        self.check_rejects("d_sbae' must equal C3 x branches", d_sbae=1024)
        self.check_rejects("d_sbae' must equal C3 x branches", use_seg=False)  # then d_sbae must be 1024
        Config.from_dict({**paper_dict(), "use_seg": False, "d_sbae": 1024})
        self.check_rejects("multiples of 32", H=481)
        self.check_rejects("multiples of 32", W=600)
        self.check_rejects("divisible by 'gn_groups'", gn_groups=24)
        self.check_rejects("divisible by 'h'", h=7)
        self.check_rejects("divisible by 'h_sbae'", h_sbae=6)
        self.check_rejects("'blocks' must be 5", blocks=[1, 2, 8, 8])
        self.check_rejects("'d' must be > 0", d=0)

    def test_types_are_strict(self):
        self.check_rejects("'H' must be an integer", H=480.0)
        self.check_rejects("'use_vci' must be true or false", use_vci=1)
        self.check_rejects("'n_enc' must be an integer", n_enc=True)
        self.check_rejects("'blocks' must be a list", blocks="1,2")

    def test_duplicate_fields_are_rejected(self):
        with self.assertRaisesRegex(ConfigError, "the key 'H' twice"):
            config_from_json('{"H": 64, "H": 96}')

    def test_load_errors_are_one_line(self):
        with tempfile.TemporaryDirectory() as tmp:
            bad = os.path.join(tmp, "bad.json")
            with open(bad, "w") as fh:
                fh.write("{\"H\": 480,")
            with self.assertRaisesRegex(ConfigError, "not valid JSON") as ctx:
                load_config(bad)
            self.assertNotIn("\n", str(ctx.exception))
            with self.assertRaisesRegex(ConfigError, "cannot read"):
                load_config(os.path.join(tmp, "missing.json"))


if __name__ == "__main__":
    unittest.main()
