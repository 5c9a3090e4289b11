"""Darknet `.weights` / `.cfg` I/O for the DarkNet-53 encoders of the PyTorch reference (spec §7).

    import darknet_io
    n = darknet_io.load_weights(model, "darknet53.conv.74", "sbae.vis_enc_img")   # §7 loader
    darknet_io.write_weights(path, state_dict, cfg, "sbae.vis_enc_img", n_convs=52, version=(0, 2, 0))
    taps = darknet_io.write_cfg(path, cfg)     # Darknet .cfg of modules 0..10 (the 52 backbone convs)

The layout is the one `osmi-convert --darknet-img/--darknet-seg` reads (converter/darknet_weights.cpp)
and the one darknet and OpenCV's `readNetFromDarknet` read:
* header: int32 major, minor, revision; then `seen` as int64 if (major*10 + minor) >= 2 and
  major < 1000 and minor < 1000, else int32 (darknet's rule, applied to every version triple);
* body: little-endian float32 to EOF; per conv, in the §7 walk order (darknet.0 .. darknet.13,
  module_list.{b}.0 then .{b}.1): bn.bias, bn.weight, bn.running_mean, bn.running_var (Cout each),
  then conv.weight [Cout][Cin][kh][kw];
* a file that ends early covers the convs it holds in full; the conv it ends inside and all later
  ones keep their values (§7: "the remaining convs keep their init"); trailing floats are ignored.
"""
from __future__ import annotations

import struct
from typing import Dict, List, NamedTuple, Optional, Sequence, Tuple

import numpy as np
import torch

from config import Config

BACKBONE_MODULES = 11  # darknet.0 .. darknet.10 hold Darknet-53's 52 convs (§4.1)


class DarknetError(ValueError):
    """A malformed or unsupported .weights file (message is one line, prefixed with the file name)."""


class ConvSpec(NamedTuple):
    path: str      # e.g. "sbae.vis_enc_img.darknet.6.module_list.0.1"
    module: int    # darknet.<module>
    cin: int
    cout: int
    k: int
    stride: int
    residual_end: bool  # the second conv of a residual DarknetBlock pair (a shortcut follows it)


def conv_specs(cfg: Config, encoder: str = "sbae.vis_enc_img") -> List[ConvSpec]:
    """The 58 (paper) ConvModules of one DarkNet in §7 walk order."""
    w, b = cfg.w0, cfg.blocks
    out: List[ConvSpec] = []

    def conv(m, ci, co, k, s=1):
        out.append(ConvSpec(f"{encoder}.darknet.{m}", m, ci, co, k, s, False))

    def block(m, ch, n, shortcut=True):
        for r in range(n):
            p = f"{encoder}.darknet.{m}.module_list.{r}"
            out.append(ConvSpec(p + ".0", m, ch, ch // 2, 1, 1, False))
            out.append(ConvSpec(p + ".1", m, ch // 2, ch, 3, 1, shortcut))

    conv(0, 3, w, 3)
    conv(1, w, 2 * w, 3, 2)
    block(2, 2 * w, b[0])
    conv(3, 2 * w, 4 * w, 3, 2)
    block(4, 4 * w, b[1])
    conv(5, 4 * w, 8 * w, 3, 2)
    block(6, 8 * w, b[2])
    conv(7, 8 * w, 16 * w, 3, 2)
    block(8, 16 * w, b[3])
    conv(9, 16 * w, 32 * w, 3, 2)
    block(10, 32 * w, b[4])
    block(11, 32 * w, cfg.neck_blocks, shortcut=False)
    conv(12, 32 * w, 16 * w, 1)
    conv(13, 16 * w, 32 * w, 3)
    return out


def backbone_conv_count(cfg: Config) -> int:
    return sum(1 for c in conv_specs(cfg) if c.module < BACKBONE_MODULES)


def conv_floats(c: ConvSpec) -> int:
    return 4 * c.cout + c.cout * c.cin * c.k * c.k


def header_bytes(major: int, minor: int, revision: int, seen: int = 0) -> bytes:
    if (major * 10 + minor) >= 2 and major < 1000 and minor < 1000:
        return struct.pack("<iiiq", major, minor, revision, seen)
    return struct.pack("<iiii", major, minor, revision, seen)


def parse_header(data: bytes, label: str) -> Tuple[Tuple[int, int, int], int]:
    """(version, header size in bytes)."""
    if len(data) < 12:
        raise DarknetError(f"{label}: too short for a Darknet header ({len(data)} bytes)")
    major, minor, revision = struct.unpack_from("<iii", data, 0)
    # §7: darknet's rule for every version triple (int64 `seen` only for these versions).
    size = 20 if (major * 10 + minor) >= 2 and major < 1000 and minor < 1000 else 16
    if len(data) < size:
        raise DarknetError(f"{label}: too short for a Darknet header ({len(data)} bytes)")
    return (major, minor, revision), size


def read_weights(path: str, cfg: Config, encoder: str = "sbae.vis_enc_img") -> Dict[str, np.ndarray]:
    """The §7 values a .weights file assigns, keyed by state_dict name (float32 numpy arrays)."""
    with open(path, "rb") as fh:
        data = fh.read()
    _, hsize = parse_header(data, path)
    body = np.frombuffer(data, dtype="<f4", count=(len(data) - hsize) // 4, offset=hsize)
    specs = conv_specs(cfg, encoder)
    out: Dict[str, np.ndarray] = {}
    pos = 0
    for i, c in enumerate(specs):
        need = conv_floats(c)
        if pos + need > body.size:
            break  # §7: the file ended early; this conv and the rest keep their init
        v = body[pos:pos + need]
        if not np.all(np.isfinite(v)):
            raise DarknetError(f"{path}: non-finite value in conv {i} ({c.path})")
        co = c.cout
        if np.any(v[3 * co:4 * co] < 0):
            raise DarknetError(f"{path}: negative running_var in conv {i} ({c.path}): "
                               "not a Darknet weights file for this config?")
        for j, key in enumerate(("bn.bias", "bn.weight", "bn.running_mean", "bn.running_var")):
            out[f"{c.path}.{key}"] = v[j * co:(j + 1) * co].copy()
        out[f"{c.path}.conv.weight"] = v[4 * co:].reshape(co, c.cin, c.k, c.k).copy()
        pos += need
    if not out:
        raise DarknetError(f"{path}: covers no conv of {encoder} ({len(data)} bytes): "
                           "not a Darknet weights file for this config?")
    return out


def load_weights(model: torch.nn.Module, path: str, encoder: str = "sbae.vis_enc_img") -> int:
    """Overwrite `encoder`'s ConvModules of an OSMI3D model with the file's values; returns convs loaded."""
    values = read_weights(path, model.cfg, encoder)
    state = model.state_dict()
    with torch.no_grad():
        for name, v in values.items():
            dst = state[name]
            if tuple(dst.shape) != v.shape:
                raise DarknetError(f"{path}: '{name}' has shape {list(v.shape)}, model has {list(dst.shape)}")
            dst.copy_(torch.from_numpy(v))
    return sum(1 for n in values if n.endswith(".conv.weight"))


def write_weights(path: str, state: Dict[str, torch.Tensor], cfg: Config, encoder: str = "sbae.vis_enc_img",
                  n_convs: Optional[int] = None, version: Sequence[int] = (0, 2, 0), seen: int = 0,
                  trailing: int = 0, src_encoder: Optional[str] = None) -> int:
    """Write the first `n_convs` convs (default: all) of `src_encoder`'s values in `state` as a .weights
    file laid out for `encoder` (the layout does not depend on the name); `trailing` extra zero floats.
    Returns the file size in bytes."""
    src = src_encoder or encoder
    specs = conv_specs(cfg, src)
    if n_convs is None:
        n_convs = len(specs)
    parts = [header_bytes(*version, seen=seen)]
    for c in specs[:n_convs]:
        for key in ("bn.bias", "bn.weight", "bn.running_mean", "bn.running_var", "conv.weight"):
            parts.append(state[f"{c.path}.{key}"].detach().to(torch.float32).contiguous().numpy().astype("<f4").tobytes())
    parts.append(b"\0" * (4 * trailing))
    blob = b"".join(parts)
    with open(path, "wb") as fh:
        fh.write(blob)
    return len(blob)


def write_cfg(path: str, cfg: Config, modules: int = BACKBONE_MODULES) -> Dict[int, int]:
    """Darknet .cfg of darknet.0 .. darknet.<modules-1> (conv + BN + leaky; [shortcut] from=-3 after each
    residual pair). Returns {module index: darknet layer index of that module's output}: with the
    paper widths, module 6 -> layer 36, 8 -> 61, 10 -> 74 (hence the name darknet53.conv.74)."""
    lines = ["[net]", "batch=1", "subdivisions=1", f"width={cfg.W}", f"height={cfg.H}", "channels=3", ""]
    layer = -1
    taps: Dict[int, int] = {}
    for c in conv_specs(cfg):
        if c.module >= modules:
            break
        lines += ["[convolutional]", "batch_normalize=1", f"filters={c.cout}", f"size={c.k}",
                  f"stride={c.stride}", "pad=1", "activation=leaky", ""]
        layer += 1
        if c.residual_end:
            lines += ["[shortcut]", "from=-3", "activation=linear", ""]
            layer += 1
        taps[c.module] = layer
    with open(path, "w", encoding="ascii") as fh:
        fh.write("\n".join(lines))
    return taps
