"""OSMI-3D model config (spec §15): a dataclass parsed from JSON with strict validation.

Unknown fields are an error. The architecture fields of the §9 table (REQUIRED below) must be present;
the optional ones (pixel_scale, bn_eps, ln_eps, gn_groups, pml_reg, use_*) take the §15 paper-config
defaults when missing — the same rule as the C++ converter (models/graph/config.cpp). The
derived-width rules of §15 are checked so a bad config fails here with one line instead of deep inside
a shape mismatch.
"""
from __future__ import annotations

import dataclasses
import json
import os
from dataclasses import dataclass, field
from typing import List

from json_strict import unique_keys

CONFIG_DIR = os.path.join(os.path.dirname(os.path.abspath(__file__)), "configs")


REQUIRED = ("H", "W", "w0", "blocks", "neck_blocks", "d_sbae", "h_sbae", "ff_sbae", "n_crs", "d_llp",
            "d_vci", "d_os", "d_ova", "N_near", "d", "h", "ff", "n_enc", "n_dec", "N_q")


class ConfigError(ValueError):
    """A config that violates §15; the message is one line naming the field."""


@dataclass(frozen=True)
class Config:
    H: int = 480
    W: int = 640
    w0: int = 32
    blocks: List[int] = field(default_factory=lambda: [1, 2, 8, 8, 4])
    neck_blocks: int = 2
    d_sbae: int = 2048
    h_sbae: int = 8
    ff_sbae: int = 1024
    n_crs: int = 2
    d_llp: int = 1536
    d_vci: int = 1536
    d_os: int = 768
    d_ova: int = 1536
    N_near: int = 10
    d: int = 256
    h: int = 8
    ff: int = 1024
    n_enc: int = 3
    n_dec: int = 3
    N_q: int = 10
    pixel_scale: float = 1.0 / 255.0
    bn_eps: float = 1e-5
    ln_eps: float = 1e-5
    gn_groups: int = 32
    pml_reg: float = 0.01
    use_vci: bool = True
    use_ova: bool = True
    use_seg: bool = True

    # ---- derived widths (§15) ----
    @property
    def C1(self) -> int:
        return 8 * self.w0

    @property
    def C2(self) -> int:
        return 16 * self.w0

    @property
    def C3(self) -> int:
        return 32 * self.w0

    @property
    def branches(self) -> int:
        return 2 if self.use_seg else 1

    @property
    def d_hmix(self) -> int:
        """Input width of sbae.lang_proj: the enabled language-side providers."""
        return self.d_llp + (self.d_vci if self.use_vci else 0) + (self.d_ova if self.use_ova else 0)

    @property
    def grid(self):
        """Token grid (h', w') at stride 32."""
        return self.H // 32, self.W // 32

    def to_dict(self) -> dict:
        return dataclasses.asdict(self)

    def to_json(self) -> str:
        """Compact JSON with every field; this is what goes into safetensors __metadata__["config"]."""
        return json.dumps(self.to_dict(), separators=(", ", ": "))

    @staticmethod
    def from_dict(raw: dict) -> "Config":
        if not isinstance(raw, dict):
            raise ConfigError("config: top level must be a JSON object")
        known = {f.name: f for f in dataclasses.fields(Config)}
        for name in raw:
            if name not in known:
                raise ConfigError(f"config: unknown field '{name}'")
        for name in REQUIRED:
            if name not in raw:
                raise ConfigError(f"config: missing required field '{name}'")
        values = {}
        for name, f in known.items():
            if name not in raw:
                continue
            values[name] = _check_type(name, raw[name], f.type)
        cfg = Config(**values)
        cfg.validate()
        return cfg

    def validate(self) -> None:
        positive = ["H", "W", "w0", "neck_blocks", "d_sbae", "h_sbae", "ff_sbae", "n_crs", "d_llp", "d_os",
                    "N_near", "d", "h", "ff", "n_enc", "n_dec", "N_q", "gn_groups"]
        if self.use_vci:
            positive.append("d_vci")
        if self.use_ova:
            positive.append("d_ova")
        for name in positive:
            if getattr(self, name) <= 0:
                raise ConfigError(f"config: '{name}' must be > 0, got {getattr(self, name)}")
        if len(self.blocks) != 5 or any(b <= 0 for b in self.blocks):
            raise ConfigError(f"config: 'blocks' must be 5 positive integers, got {self.blocks}")
        for name in ("pixel_scale", "bn_eps", "ln_eps", "pml_reg"):
            if not getattr(self, name) > 0:
                raise ConfigError(f"config: '{name}' must be > 0, got {getattr(self, name)}")
        if self.H % 32 or self.W % 32:
            raise ConfigError(f"config: H and W must be multiples of 32, got H={self.H} W={self.W}")
        if self.d_sbae != self.C3 * self.branches:
            raise ConfigError(f"config: 'd_sbae' must equal C3 x branches = {self.C3} x {self.branches} = "
                              f"{self.C3 * self.branches}, got {self.d_sbae}")
        if self.d_sbae % self.h_sbae:
            raise ConfigError(f"config: 'd_sbae' ({self.d_sbae}) must be divisible by 'h_sbae' ({self.h_sbae})")
        if self.d % self.h:
            raise ConfigError(f"config: 'd' ({self.d}) must be divisible by 'h' ({self.h})")
        if self.d % self.gn_groups:
            raise ConfigError(f"config: 'd' ({self.d}) must be divisible by 'gn_groups' ({self.gn_groups})")


def _check_type(name, value, type_name):
    """JSON values must have the field's type exactly (bool is not an int, an int is a valid float)."""
    t = type_name if isinstance(type_name, str) else getattr(type_name, "__name__", str(type_name))
    if t == "int":
        if isinstance(value, bool) or not isinstance(value, int):
            raise ConfigError(f"config: '{name}' must be an integer, got {value!r}")
        return value
    if t == "float":
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            raise ConfigError(f"config: '{name}' must be a number, got {value!r}")
        return float(value)
    if t == "bool":
        if not isinstance(value, bool):
            raise ConfigError(f"config: '{name}' must be true or false, got {value!r}")
        return value
    if t.startswith("List"):
        if not isinstance(value, list) or any(isinstance(v, bool) or not isinstance(v, int) for v in value):
            raise ConfigError(f"config: '{name}' must be a list of integers, got {value!r}")
        return list(value)
    raise AssertionError(f"unhandled config field type {t}")


_unique_keys = unique_keys(lambda k: ConfigError(f"config: JSON has the key '{k}' twice in one object"))


def load_config(spec: str) -> Config:
    """`spec` is a built-in name (paper, demo, tiny) or a path to a JSON file."""
    path = os.path.join(CONFIG_DIR, spec + ".json") if spec in ("paper", "demo", "tiny") else spec
    try:
        with open(path, "r", encoding="utf-8") as fh:
            raw = json.load(fh, object_pairs_hook=_unique_keys)
    except OSError as exc:
        raise ConfigError(f"config: cannot read '{path}': {exc.strerror}") from None
    except json.JSONDecodeError as exc:
        raise ConfigError(f"config: '{path}' is not valid JSON: {exc.msg} at line {exc.lineno}") from None
    return Config.from_dict(raw)


def config_from_json(text: str) -> Config:
    try:
        raw = json.loads(text, object_pairs_hook=_unique_keys)
    except json.JSONDecodeError as exc:
        raise ConfigError(f"config: metadata is not valid JSON: {exc.msg}") from None
    return Config.from_dict(raw)
