#!/usr/bin/python3
"""Per-module PyTorch / POT goldens for the C++ reference kernels (spec §13).

Each case is one safetensors file (spec §6.3) under --out (default tests/data/modules/):
  in.*   inputs (F32; F64 for Sinkhorn)
  w.*    the stock module's parameters under their state_dict names, raw: BatchNorm is NOT folded
         here, the C++ test folds it, because folding is part of what is checked
  out    the module's output (Sinkhorn: the POT cost <C, P~>, shape [1])
  __metadata__  {"kind": <case kind>, <shape parameter>: "<int or float>", ...}

Run with /usr/bin/python3 (Debian's python3-torch and python3-pot). Deterministic: every case is
seeded from --seed and its index, so --seed N always writes the same files.
"""
from __future__ import annotations

import argparse
import json
import math
import os
import struct
import sys
import warnings

import numpy as np
import torch
import torch.nn as nn

REPO = os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__))))
DEFAULT_OUT = os.path.join(REPO, "tests", "data", "modules")


# ---------------------------------------------------------------------------------------------------
# safetensors writer (stdlib + struct): u64 LE header length, JSON header padded with spaces to a
# multiple of 8, raw little-endian row-major data.
# ---------------------------------------------------------------------------------------------------
def write_safetensors(path: str, tensors: dict, metadata: dict) -> None:
    header = {"__metadata__": {k: str(v) for k, v in metadata.items()}}
    blobs, offset = [], 0
    for name, arr in tensors.items():
        arr = np.ascontiguousarray(arr)
        dtype = {np.dtype("float32"): "F32", np.dtype("float64"): "F64"}[arr.dtype]
        data = arr.astype(arr.dtype.newbyteorder("<"), copy=False).tobytes()
        header[name] = {"dtype": dtype, "shape": list(arr.shape),
                        "data_offsets": [offset, offset + len(data)]}
        blobs.append(data)
        offset += len(data)
    text = json.dumps(header, separators=(",", ":")).encode("utf-8")
    text += b" " * ((8 - len(text) % 8) % 8)
    with open(path, "wb") as f:
        f.write(struct.pack("<Q", len(text)))
        f.write(text)
        for b in blobs:
            f.write(b)


def f32(t) -> np.ndarray:
    return t.detach().to(torch.float32).contiguous().numpy()


def params(module: nn.Module) -> dict:
    """state_dict minus integer buffers (num_batches_tracked), as w.<key>."""
    return {"w." + k: f32(v) for k, v in module.state_dict().items() if v.is_floating_point()}


def randomise(module: nn.Module, scale: float = 0.5) -> None:
    """Non-trivial values for every float parameter/buffer, including norm affines and BN stats."""
    with torch.no_grad():
        for name, p in list(module.named_parameters()) + list(module.named_buffers()):
            if not p.is_floating_point():
                continue
            if name.endswith("running_var"):
                p.copy_(torch.rand_like(p) * 1.5 + 0.25)      # positive, away from 0
            elif name.endswith("running_mean"):
                p.copy_(torch.randn_like(p) * 0.5)
            elif name.split(".")[-1] == "weight" and p.dim() == 1:  # norm gammas
                p.copy_(1.0 + torch.randn_like(p) * 0.3)
            else:
                p.copy_(torch.randn_like(p) * scale / math.sqrt(max(1, p.shape[-1])) * 2)


# ---------------------------------------------------------------------------------------------------
# The position-embedded layers (spec §4.7, §5). Prefer the PyTorch reference of the spec
# (models/osmi3d.py); fall back to the same forward written over the stock layer's submodules.
# ---------------------------------------------------------------------------------------------------
def _own_encoder_forward(layer, src, pos):
    q = k = src + pos
    src = layer.norm1(src + layer.self_attn(q, k, src, need_weights=False)[0])
    return layer.norm2(src + layer.linear2(torch.relu(layer.linear1(src))))


def _own_decoder_forward(layer, tgt, memory, query_pos, memory_pos):
    q = k = tgt + query_pos
    tgt = layer.norm1(tgt + layer.self_attn(q, k, tgt, need_weights=False)[0])
    ca = layer.multihead_attn(tgt + query_pos, memory + memory_pos, memory, need_weights=False)[0]
    tgt = layer.norm2(tgt + ca)
    return layer.norm3(tgt + layer.linear2(torch.relu(layer.linear1(tgt))))


def position_layers():
    """(encoder_cls or None, decoder_cls or None, source description)."""
    sys.path.insert(0, os.path.join(REPO, "models"))
    try:
        import osmi3d  # noqa: E402  (the PyTorch reference of the spec)
        return (osmi3d.TransformerEncoderLayerWithPositionEmbedding,
                osmi3d.TransformerDecoderLayerWithPositionEmbedding, "models/osmi3d.py")
    except Exception as e:  # the reference is optional here; say which forward was used
        print(f"gen_module_goldens: models/osmi3d.py unavailable ({type(e).__name__}: {e}); "
              "using the generator's own position-embedded forward", file=sys.stderr)
        return None, None, "gen_module_goldens.py"
    finally:
        sys.path.pop(0)


# ---------------------------------------------------------------------------------------------------
# Cases
# ---------------------------------------------------------------------------------------------------
def conv_case(cin, cout, k, stride, h, w):
    conv = nn.Conv2d(cin, cout, k, stride=stride, padding=k // 2, bias=False)
    bn = nn.BatchNorm2d(cout, eps=1e-5)
    act = nn.LeakyReLU(0.1)
    m = nn.Sequential()
    m.add_module("conv", conv)
    m.add_module("bn", bn)
    m.add_module("act", act)
    randomise(m)
    m.eval()
    x = torch.randn(1, cin, h, w)
    out = m(x)
    meta = dict(kind="conv_bn_leaky", cin=cin, cout=cout, k=k, stride=stride, h=h, w=w,
                bn_eps=bn.eps, slope=0.1)
    return {"in.x": f32(x[0]), **params(m), "out": f32(out[0])}, meta


def avgpool_case(c, h, w):
    x = torch.randn(1, c, h, w)
    out = nn.AvgPool2d(2, 2)(x)
    return {"in.x": f32(x[0]), "out": f32(out[0])}, dict(kind="avgpool", c=c, h=h, w=w)


def groupnorm_case(c, groups, h, w):
    gn = nn.GroupNorm(groups, c, eps=1e-5)
    randomise(gn)
    x = torch.randn(1, c, h, w) * 2 + 0.5
    out = gn(x)
    meta = dict(kind="groupnorm", c=c, groups=groups, h=h, w=w, eps=gn.eps)
    return {"in.x": f32(x[0]), **params(gn), "out": f32(out[0])}, meta


def layernorm_case(m, n):
    ln = nn.LayerNorm(n, eps=1e-5)
    randomise(ln)
    x = torch.randn(m, n) * 3 - 1
    return {"in.x": f32(x), **params(ln), "out": f32(ln(x))}, dict(kind="layernorm", m=m, n=n,
                                                                   eps=ln.eps)


def linear_case(m, k, n):
    lin = nn.Linear(k, n)
    randomise(lin)
    x = torch.randn(m, k)
    return {"in.x": f32(x), **params(lin), "out": f32(lin(x))}, dict(kind="linear", m=m, k=k, n=n)


def mha_case(e, heads, lq, lk, with_pos):
    mha = nn.MultiheadAttention(e, heads, batch_first=True)
    randomise(mha, scale=1.0)
    mha.eval()
    q = torch.randn(1, lq, e)
    kv = torch.randn(1, lk, e)
    t = {"in.q": f32(q[0]), "in.kv": f32(kv[0])}
    if with_pos:
        qpos, kpos = torch.randn(1, lq, e), torch.randn(1, lk, e)
        out = mha(q + qpos, kv + kpos, kv, need_weights=False)[0]
        t.update({"in.q_pos": f32(qpos[0]), "in.k_pos": f32(kpos[0])})
    else:
        out = mha(q, kv, kv, need_weights=False)[0]
    t.update(params(mha))
    t["out"] = f32(out[0])
    return t, dict(kind="mha", e=e, heads=heads, lq=lq, lk=lk, pos=int(with_pos))


def encoder_case(e, heads, ff, l, with_pos, enc_cls):
    cls = enc_cls if (with_pos and enc_cls is not None) else nn.TransformerEncoderLayer
    layer = cls(e, heads, ff, dropout=0.1, activation="relu", layer_norm_eps=1e-5,
                batch_first=True, norm_first=False)
    randomise(layer)
    layer.eval()
    x = torch.randn(1, l, e)
    t = {"in.x": f32(x[0])}
    if with_pos:
        pos = torch.randn(1, l, e)
        out = layer(x, pos) if enc_cls is not None else _own_encoder_forward(layer, x, pos)
        t["in.pos"] = f32(pos[0])
    else:
        out = layer(x)  # stock nn.TransformerEncoderLayer (fast path in eval/no_grad)
    t.update(params(layer))
    t["out"] = f32(out[0])
    return t, dict(kind="encoder_layer", e=e, heads=heads, ff=ff, l=l, pos=int(with_pos),
                   eps=1e-5)


def decoder_case(e, heads, ff, lq, lk, with_pos, dec_cls):
    cls = dec_cls if (with_pos and dec_cls is not None) else nn.TransformerDecoderLayer
    layer = cls(e, heads, ff, dropout=0.1, activation="relu", layer_norm_eps=1e-5,
                batch_first=True, norm_first=False)
    randomise(layer)
    layer.eval()
    tgt, mem = torch.randn(1, lq, e), torch.randn(1, lk, e)
    t = {"in.tgt": f32(tgt[0]), "in.mem": f32(mem[0])}
    if with_pos:
        qpos, mpos = torch.randn(1, lq, e), torch.randn(1, lk, e)
        if dec_cls is not None:
            out = layer(tgt, mem, qpos, mpos)
        else:
            out = _own_decoder_forward(layer, tgt, mem, qpos, mpos)
        t.update({"in.query_pos": f32(qpos[0]), "in.memory_pos": f32(mpos[0])})
    else:
        out = layer(tgt, mem)  # stock nn.TransformerDecoderLayer
    t.update(params(layer))
    t["out"] = f32(out[0])
    return t, dict(kind="decoder_layer", e=e, heads=heads, ff=ff, lq=lq, lk=lk,
                   pos=int(with_pos), eps=1e-5)


def posenc_case(h, w, num_feats):
    """mmdet/SeqTR SinePositionalEncoding(num_feats, normalize=True), all-valid mask, as tokens."""
    temperature, scale, eps = 10000, 2 * math.pi, 1e-6
    not_mask = torch.ones(1, h, w, dtype=torch.int)
    y_embed = not_mask.cumsum(1, dtype=torch.float32)
    x_embed = not_mask.cumsum(2, dtype=torch.float32)
    y_embed = (y_embed + 0.0) / (y_embed[:, -1:, :] + eps) * scale
    x_embed = (x_embed + 0.0) / (x_embed[:, :, -1:] + eps) * scale
    dim_t = torch.arange(num_feats, dtype=torch.float32)
    dim_t = temperature ** (2 * (dim_t // 2) / num_feats)
    pos_x = x_embed[:, :, :, None] / dim_t
    pos_y = y_embed[:, :, :, None] / dim_t
    pos_x = torch.stack((pos_x[:, :, :, 0::2].sin(), pos_x[:, :, :, 1::2].cos()),
                        dim=4).view(1, h, w, -1)
    pos_y = torch.stack((pos_y[:, :, :, 0::2].sin(), pos_y[:, :, :, 1::2].cos()),
                        dim=4).view(1, h, w, -1)
    pos = torch.cat((pos_y, pos_x), dim=3)  # [1, h, w, 2F]: token n = r*w + c
    return {"out": f32(pos.reshape(h * w, 2 * num_feats))}, dict(
        kind="posenc", h=h, w=w, num_feats=num_feats, temperature=temperature, scale=scale,
        eps=eps)


def sinkhorn_case(n1, n2, rng):
    import ot
    src = rng.random((n1, 2))
    dst = rng.random((n2, 2))
    # Spec §11 cost, evaluated directly (ot.dist's |x|^2+|y|^2-2xy expansion loses ~1e-8).
    cost = np.sqrt(((src[:, None, :] - dst[None, :, :]) ** 2).sum(-1))
    a = np.full(n1, 1.0 / n1)
    b = np.full(n2, 1.0 / n2)
    reg, max_iter, tol = 0.01, 1000, 1e-9
    plan, log = ot.bregman.sinkhorn_log(a, b, cost, reg, numItermax=max_iter, stopThr=tol,
                                        log=True, warn=False)
    with warnings.catch_warnings():  # "did not converge" is expected at reg 0.01 (spec §11)
        warnings.simplefilter("ignore")
        loss = ot.sinkhorn2(a, b, cost, reg, method="sinkhorn_log", numItermax=max_iter,
                            stopThr=tol)
    assert abs(float(loss) - float((cost * plan).sum())) <= 1e-15 * max(1.0, abs(float(loss)))
    t = {"in.src": src, "in.dst": dst, "out": np.array([float(loss)])}
    meta = dict(kind="sinkhorn", n1=n1, n2=n2, reg=reg, max_iter=max_iter, tol=tol,
                iterations=int(log["niter"]) + 1, marginal_error=repr(float(log["err"][-1])))
    return t, meta


def raster_case(h, w, n, snap, rng):
    """Spec §10 vertices -> mask through models/raster.py (the PyTorch side's post-processing),
    else the crossing-number definition written here. Mask stored as F32 0/1."""
    uv = rng.uniform(-0.05, 1.05, size=(n, 2))
    if snap:  # vertices on the half-pixel lattice: crossings land exactly on pixel centres
        uv[:, 0] = np.round(uv[:, 0] * w * 2) / (2 * w)
        uv[:, 1] = np.round(uv[:, 1] * h * 2) / (2 * h)
    sys.path.insert(0, os.path.join(REPO, "models"))
    try:
        import raster
        mask, source = raster.vertices_to_mask(uv, h, w), "models/raster.py"
    except ImportError:
        xy = np.stack([uv[:, 0] * float(w), uv[:, 1] * float(h)], axis=1)
        mask = np.zeros((h, w), dtype=bool)
        for r in range(h):
            for c in range(w):
                x, y, count = c + 0.5, r + 0.5, 0
                for i in range(n):
                    (xa, ya), (xb, yb) = xy[i], xy[(i + 1) % n]
                    if (ya > y) != (yb > y) and x < xa + (y - ya) * (xb - xa) / (yb - ya):
                        count += 1
                mask[r, c] = count % 2 == 1
        source = "gen_module_goldens.py"
    finally:
        sys.path.pop(0)
    return ({"in.uv": uv, "out": mask.astype(np.float32)},
            dict(kind="raster", h=h, w=w, n=n, reference=source))


def build_cases(seed: int, large: bool):
    enc_cls, dec_cls, pos_source = position_layers()
    cases = [
        ("conv_k3s1", lambda: conv_case(3, 4, 3, 1, 7, 6)),
        ("conv_k3s2_odd", lambda: conv_case(4, 5, 3, 2, 7, 9)),
        ("conv_k3s2_even", lambda: conv_case(3, 4, 3, 2, 8, 6)),
        ("conv_k1", lambda: conv_case(6, 3, 1, 1, 5, 4)),
        ("avgpool_odd", lambda: avgpool_case(3, 7, 5)),
        ("avgpool_even", lambda: avgpool_case(2, 6, 8)),
        ("groupnorm", lambda: groupnorm_case(16, 4, 3, 5)),
        ("layernorm", lambda: layernorm_case(5, 24)),
        ("linear", lambda: linear_case(5, 24, 12)),
        ("mha_lk1", lambda: mha_case(16, 4, 5, 1, False)),
        ("mha_lk7", lambda: mha_case(16, 4, 5, 7, False)),
        ("mha_lk7_pos", lambda: mha_case(16, 4, 3, 7, True)),
        ("encoder_stock", lambda: encoder_case(16, 4, 32, 6, False, enc_cls)),
        ("encoder_pos", lambda: encoder_case(16, 4, 32, 6, True, enc_cls)),
        ("decoder_stock", lambda: decoder_case(16, 4, 32, 5, 7, False, dec_cls)),
        ("decoder_stock_lk1", lambda: decoder_case(16, 4, 32, 6, 1, False, dec_cls)),
        ("decoder_pos", lambda: decoder_case(16, 4, 32, 5, 7, True, dec_cls)),
        ("posenc_demo", lambda: posenc_case(4, 4, 32)),
        ("posenc_rect", lambda: posenc_case(3, 5, 16)),
    ]
    if large:  # paper-width OTVP layers and demo-width SBAE/conv shapes; too big to commit
        cases += [
            ("large_conv_k3s2", lambda: conv_case(32, 64, 3, 2, 31, 32)),
            ("large_groupnorm", lambda: groupnorm_case(256, 32, 15, 20)),
            ("large_mha_e256", lambda: mha_case(256, 8, 10, 300, True)),
            ("large_encoder_pos_e256", lambda: encoder_case(256, 8, 1024, 300, True, enc_cls)),
            ("large_decoder_pos_e256", lambda: decoder_case(256, 8, 1024, 10, 300, True, dec_cls)),
            ("large_decoder_sbae_demo", lambda: decoder_case(256, 8, 128, 16, 1, False, dec_cls)),
            ("large_posenc_paper", lambda: posenc_case(15, 20, 128)),
            # DarkNet's 30x40 stage, where the runtime runs Winograd F(4x4, 3x3): the deepest
            # accumulation (256 channels x 9 taps) at the size that picks it (conv_winograd_tile).
            ("large_conv_k3s1_30x40", lambda: conv_case(256, 256, 3, 1, 30, 40)),
        ]
    rng = np.random.default_rng(seed)
    sizes = [(10, 10)] * 4 + [(10, 7)] * 3 + [(3, 10)] * 3
    for i, (n1, n2) in enumerate(sizes):
        cases.append((f"sinkhorn_{i:02d}_{n1}x{n2}", lambda n1=n1, n2=n2: sinkhorn_case(n1, n2, rng)))
    raster_rng = np.random.default_rng(seed + 7)
    for i, (h, w, n, snap) in enumerate([(24, 32, 10, False), (24, 32, 10, True), (17, 13, 5, False),
                                         (17, 13, 7, True), (20, 20, 3, False), (20, 20, 4, True)]):
        cases.append((f"raster_{i:02d}_{h}x{w}_n{n}",
                      lambda h=h, w=w, n=n, snap=snap: raster_case(h, w, n, snap, raster_rng)))
    return cases, pos_source


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", default=DEFAULT_OUT, help="output directory (created)")
    ap.add_argument("--seed", type=int, default=0, help="base seed (cases use seed*1000 + index)")
    ap.add_argument("--large", action="store_true",
                    help="also write model-width cases (MBs; for the live test, not for committing)")
    args = ap.parse_args()
    os.makedirs(args.out, exist_ok=True)
    torch.set_num_threads(1)
    cases, pos_source = build_cases(args.seed, args.large)
    with torch.no_grad():
        for index, (name, make) in enumerate(cases):
            torch.manual_seed(args.seed * 1000 + index)
            tensors, meta = make()
            meta = {"case": name, "seed": args.seed, **meta}
            if meta["kind"] in ("encoder_layer", "decoder_layer") and meta["pos"]:
                meta["reference"] = pos_source
            write_safetensors(os.path.join(args.out, name + ".safetensors"), tensors, meta)
    print(f"gen_module_goldens: wrote {len(cases)} cases to {args.out} "
          f"(position-embedded layers from {pos_source})")
    return 0


if __name__ == "__main__":
    sys.exit(main())
