"""Parameter and MAC counts per module by the rules of spec §1, checked against the §8 table.

The model is built and run on the `meta` device, so even the paper config (1.1 GB of weights, 139 GMAC)
is counted from shapes alone in about a second.

MAC rule (§1): one multiply-add per weight use in Conv2d and Linear, plus the attention matmuls QKᵀ and
AV. Norms, activations, softmax, pooling, residual adds and positional encodings count zero.

    /usr/bin/python3 models/count.py --config paper [--json]
"""
from __future__ import annotations

import argparse
import json
import sys

import torch
import torch.nn as nn

from config import Config, ConfigError, load_config
from osmi3d import OSMI3D

# The rows of the §8 table, in its order (modules absent under an ablation are skipped).
ROWS = ["sbae.vis_enc_img", "sbae.vis_enc_seg", "sbae.fusion_img", "sbae.fusion_seg", "ova", "sbae.lang_proj",
        "sbae.cross_attn", "otvp.input_proj", "otvp.encoder", "otvp.decoder", "otvp.query_embed",
        "otvp.vertex_head"]


def _row_of(name: str) -> str:
    for row in ROWS:
        if name == row or name.startswith(row + "."):
            return row
    raise AssertionError(f"module '{name}' belongs to no §8 row")


def _mha_macs(module: nn.MultiheadAttention, query, key) -> int:
    bsz, lq, e = query.shape
    lk = key.shape[1]
    # q and out projections per query token, k and v projections per key token, then QKᵀ and AV.
    return bsz * (2 * lq * e * e + 2 * lk * e * e + 2 * lq * lk * e)


def meta_inputs(cfg: Config, bsz: int = 1):
    def t(*shape):
        return torch.empty(bsz, *shape, device="meta")
    return dict(img=t(3, cfg.H, cfg.W), seg=t(3, cfg.H, cfg.W) if cfg.use_seg else None, h_llp=t(cfg.d_llp),
                h_vci=t(cfg.d_vci) if cfg.use_vci else None,
                ova_feats=t(cfg.N_near, cfg.d_os) if cfg.use_ova else None)


def count(cfg: Config):
    """Returns {"rows": [(name, params, macs)], "params", "macs", "buffers", "state_dict_entries"}."""
    model = OSMI3D(cfg, device="meta").eval()
    macs = {row: 0 for row in ROWS}
    hooks = []

    def add(name, n):
        macs[_row_of(name)] += int(n)

    for name, mod in model.named_modules():
        if isinstance(mod, nn.Conv2d):
            hooks.append(mod.register_forward_hook(
                lambda m, i, o, name=name: add(name, o.shape[0] * o.shape[2] * o.shape[3] * m.weight.numel())))
        elif isinstance(mod, nn.MultiheadAttention):
            hooks.append(mod.register_forward_hook(
                lambda m, i, o, name=name: add(name, _mha_macs(m, i[0], i[1]))))
        elif isinstance(mod, nn.Linear) and not name.endswith("out_proj"):
            # MHA calls out_proj through F.linear, never as a module, so it is counted in _mha_macs.
            hooks.append(mod.register_forward_hook(
                lambda m, i, o, name=name: add(name, o.numel() // o.shape[-1] * m.weight.numel())))
    with torch.no_grad():
        model(**meta_inputs(cfg))
    for h in hooks:
        h.remove()

    params = {row: 0 for row in ROWS}
    for name, p in model.named_parameters():
        params[_row_of(name)] += p.numel()
    present = {_row_of(n) for n, _ in model.named_parameters()}
    rows = [(r, params[r], macs[r]) for r in ROWS if r in present]
    sd = model.state_dict()
    return {"rows": rows, "params": sum(r[1] for r in rows), "macs": sum(r[2] for r in rows),
            # §8 "BN buffers": running_mean + running_var + the num_batches_tracked scalars.
            "buffers": sum(b.numel() for b in model.buffers()),
            "state_dict_entries": len(sd)}


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--config", required=True, help="paper, demo, tiny or a JSON path")
    ap.add_argument("--json", action="store_true")
    args = ap.parse_args(argv)
    try:
        cfg = load_config(args.config)
    except ConfigError as exc:
        print(f"count: {exc}", file=sys.stderr)
        return 2
    res = count(cfg)
    if args.json:
        print(json.dumps({"rows": [{"module": n, "params": p, "macs": m} for n, p, m in res["rows"]],
                          "params": res["params"], "macs": res["macs"], "buffers": res["buffers"],
                          "state_dict_entries": res["state_dict_entries"]}))
    else:
        for n, p, m in res["rows"]:
            print(f"{n:<22} {p:>14,} {m:>18,}")
        print(f"{'total':<22} {res['params']:>14,} {res['macs']:>18,}")
        print(f"BN buffers {res['buffers']:,}; state_dict entries {res['state_dict_entries']}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
