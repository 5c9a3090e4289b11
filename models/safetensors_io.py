"""Read and write the safetensors exchange format of spec §6.3 with only the stdlib, numpy and torch.

Layout: u64 LE header length N, N bytes of UTF-8 JSON (space-padded so the data section starts on an 8-byte
boundary), then the raw little-endian row-major tensor bytes. Dtypes: F32, F16, BF16, F64, I64, U8.

Tensors are laid out in decreasing element size (stable in the caller's order), as upstream safetensors
does, so every tensor is naturally aligned inside the 8-aligned data section. The writer streams: only the
names, dtypes and shapes are needed up front, so a 1.1 GB checkpoint is written one tensor at a time.
"""
from __future__ import annotations

import json
import os
import struct
from typing import Callable, Dict, Iterable, List, Optional, Sequence, Tuple

import numpy as np
import torch

from json_strict import unique_keys

# dtype name -> (bytes per element, torch dtype)
DTYPES = {
    "F64": (8, torch.float64),
    "I64": (8, torch.int64),
    "F32": (4, torch.float32),
    "F16": (2, torch.float16),
    "BF16": (2, torch.bfloat16),
    "U8": (1, torch.uint8),
}
TORCH_TO_NAME = {t: n for n, (_, t) in DTYPES.items()}
MAX_HEADER_BYTES = 100 * 1024 * 1024  # upstream's limit; a bigger length field is corruption


class SafetensorsError(ValueError):
    """Malformed or inconsistent file; the message is one line."""


def _numel(shape: Sequence[int]) -> int:
    n = 1
    for s in shape:
        n *= s
    return n


def _to_bytes(t: torch.Tensor, dtype: str) -> bytes:
    """Cast to `dtype` and return little-endian row-major bytes (this machine is little-endian)."""
    t = t.detach().to("cpu", DTYPES[dtype][1]).contiguous()
    if dtype == "BF16":
        t = t.view(torch.int16)  # numpy has no bfloat16; the bit pattern is what we store
    return t.numpy().tobytes()


def write_streaming(path: str, specs: Iterable[Tuple[str, str, Sequence[int]]],
                    produce: Callable[[str], torch.Tensor], metadata: Optional[Dict[str, str]] = None) -> None:
    """Write `specs` = [(name, dtype, shape)], calling produce(name) for each tensor in file order."""
    specs = [(n, d, [int(s) for s in shape]) for n, d, shape in specs]
    names = [n for n, _, _ in specs]
    if len(set(names)) != len(names):
        raise SafetensorsError("safetensors: duplicate tensor name")
    for n, d, _ in specs:
        if d not in DTYPES:
            raise SafetensorsError(f"safetensors: tensor '{n}': unsupported dtype {d}")
        if n == "__metadata__":
            raise SafetensorsError("safetensors: '__metadata__' is reserved")
    order = sorted(specs, key=lambda s: -DTYPES[s[1]][0])  # stable: keeps caller order within a size
    header: Dict[str, object] = {}
    if metadata:
        if not all(isinstance(k, str) and isinstance(v, str) for k, v in metadata.items()):
            raise SafetensorsError("safetensors: metadata keys and values must be strings")
        header["__metadata__"] = dict(metadata)
    offset = 0
    for n, d, shape in order:
        size = _numel(shape) * DTYPES[d][0]
        header[n] = {"dtype": d, "shape": shape, "data_offsets": [offset, offset + size]}
        offset += size
    blob = json.dumps(header, separators=(",", ":")).encode("utf-8")
    blob += b" " * ((-(8 + len(blob))) % 8)
    tmp = path + ".partial"
    with open(tmp, "wb") as fh:
        fh.write(struct.pack("<Q", len(blob)))
        fh.write(blob)
        for n, d, shape in order:
            t = produce(n)
            if list(t.shape) != shape:
                raise SafetensorsError(f"safetensors: tensor '{n}' has shape {list(t.shape)}, declared {shape}")
            fh.write(_to_bytes(t, d))
    os.replace(tmp, path)  # never leave a half-written file under the final name


def save_file(tensors: Dict[str, torch.Tensor], path: str, metadata: Optional[Dict[str, str]] = None,
              dtypes: Optional[Dict[str, str]] = None) -> None:
    """Write a dict of tensors; each is stored in its own dtype unless `dtypes[name]` overrides it."""
    as_torch = {n: torch.from_numpy(t) if isinstance(t, np.ndarray) else t for n, t in tensors.items()}
    specs = []
    for n, t in as_torch.items():
        d = (dtypes or {}).get(n) or TORCH_TO_NAME.get(t.dtype)
        if d is None:
            raise SafetensorsError(f"safetensors: tensor '{n}': unsupported torch dtype {t.dtype}")
        specs.append((n, d, list(t.shape)))
    write_streaming(path, specs, lambda n: as_torch[n], metadata)


def read_header(path: str) -> Tuple[Dict[str, dict], Dict[str, str], int, int]:
    """Validate the header; returns (entries, metadata, data_start, data_len)."""
    try:
        file_size = os.path.getsize(path)
        with open(path, "rb") as fh:
            head = fh.read(8)
            if len(head) < 8:
                raise SafetensorsError(f"safetensors: {path}: file too short for the header length ({file_size} bytes)")
            (n,) = struct.unpack("<Q", head)
            if n > MAX_HEADER_BYTES or n > file_size - 8:
                raise SafetensorsError(f"safetensors: {path}: header length {n} exceeds the file ({file_size} bytes)")
            blob = fh.read(n)
    except OSError as exc:
        raise SafetensorsError(f"safetensors: {path}: {exc.strerror}") from None
    try:
        header = json.loads(blob.decode("utf-8"), object_pairs_hook=unique_keys(
            lambda k: SafetensorsError(f"safetensors: {path}: header has the key '{k}' twice in one object")))
    except (UnicodeDecodeError, json.JSONDecodeError) as exc:
        raise SafetensorsError(f"safetensors: {path}: header is not valid UTF-8 JSON ({exc})") from None
    if not isinstance(header, dict):
        raise SafetensorsError(f"safetensors: {path}: header is not a JSON object")
    metadata = header.pop("__metadata__", {})
    if not isinstance(metadata, dict) or not all(isinstance(v, str) for v in metadata.values()):
        raise SafetensorsError(f"safetensors: {path}: __metadata__ must map strings to strings")
    data_start, data_len = 8 + n, file_size - 8 - n
    spans = []
    for name, e in header.items():
        if not isinstance(e, dict) or set(e) != {"dtype", "shape", "data_offsets"}:
            raise SafetensorsError(f"safetensors: {path}: tensor '{name}': entry needs exactly dtype, shape, data_offsets")
        d, shape, offs = e["dtype"], e["shape"], e["data_offsets"]
        if d not in DTYPES:
            raise SafetensorsError(f"safetensors: {path}: tensor '{name}': unsupported dtype {d!r}")
        if not isinstance(shape, list) or not all(isinstance(s, int) and not isinstance(s, bool) and s >= 0
                                                   for s in shape):
            raise SafetensorsError(f"safetensors: {path}: tensor '{name}': bad shape {shape!r}")
        if (not isinstance(offs, list) or len(offs) != 2
                or not all(isinstance(o, int) and not isinstance(o, bool) for o in offs)):
            raise SafetensorsError(f"safetensors: {path}: tensor '{name}': bad data_offsets {offs!r}")
        b, end = offs
        if not 0 <= b <= end <= data_len:
            raise SafetensorsError(f"safetensors: {path}: tensor '{name}': data_offsets [{b}, {end}] outside "
                                   f"the {data_len}-byte data section")
        if end - b != _numel(shape) * DTYPES[d][0]:
            raise SafetensorsError(f"safetensors: {path}: tensor '{name}': {end - b} bytes do not match "
                                   f"shape {shape} of {d}")
        spans.append((b, end, name))
    # The tensors must tile the data section exactly: no overlap, no gap, no trailing bytes.
    pos = 0
    for b, end, name in sorted(spans):
        if b != pos:
            raise SafetensorsError(f"safetensors: {path}: tensor '{name}' starts at {b}, expected {pos} "
                                   f"(overlap or gap)")
        pos = end
    if pos != data_len:
        raise SafetensorsError(f"safetensors: {path}: data section is {data_len} bytes, tensors cover {pos}")
    return header, metadata, data_start, data_len


def load_file(path: str) -> Tuple[Dict[str, torch.Tensor], Dict[str, str]]:
    """Returns ({name: tensor in its stored dtype}, metadata), in header order."""
    header, metadata, data_start, _ = read_header(path)
    out: Dict[str, torch.Tensor] = {}
    with open(path, "rb") as fh:
        for name, e in header.items():
            b, end = e["data_offsets"]
            fh.seek(data_start + b)
            raw = bytearray(fh.read(end - b))
            tdtype = DTYPES[e["dtype"]][1]
            if e["dtype"] == "BF16":
                t = torch.frombuffer(raw, dtype=torch.int16).view(torch.bfloat16) if raw else torch.empty(0, dtype=tdtype)
            else:
                t = torch.frombuffer(raw, dtype=tdtype) if raw else torch.empty(0, dtype=tdtype)
            out[name] = t.reshape(e["shape"])
    return out, metadata
