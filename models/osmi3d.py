"""PyTorch reference of the OSMI-3D inference model (spec §4, §5, §15).

The module tree is built so that `state_dict()` keys are exactly the canonical names of spec §6; the
C++ converter loads weights by these names. Every module takes `device` so the paper model (1.1 GB) can be
built on the `meta` device for counting without allocating.
"""
from __future__ import annotations

import math
from typing import Dict, Optional

import numpy as np
import torch
import torch.nn as nn
import torch.nn.functional as F

from config import Config

LEAKY_SLOPE = 0.1  # darknet's leaky activation (spec §4.1)


# ----------------------------------------------------------------------------------------------------
# Convolutional parts (§4.1, §4.2)
# ----------------------------------------------------------------------------------------------------
class ConvModule(nn.Module):
    """mmcv-style ConvModule: Conv2d(bias=False) -> BatchNorm2d -> LeakyReLU(0.1); names `conv`, `bn`."""

    def __init__(self, cin: int, cout: int, k: int, stride: int = 1, bn_eps: float = 1e-5, device=None):
        super().__init__()
        self.conv = nn.Conv2d(cin, cout, k, stride=stride, padding=k // 2, bias=False, device=device)
        self.bn = nn.BatchNorm2d(cout, eps=bn_eps, momentum=0.1, device=device)

    def forward(self, x):
        return F.leaky_relu(self.bn(self.conv(x)), LEAKY_SLOPE)


class DarknetBlock(nn.Module):
    """n repeats of 1x1 ch->ch/2 then 3x3 ch/2->ch, residual if `shortcut` (keys module_list.{b}.{0,1})."""

    def __init__(self, ch: int, n: int, shortcut: bool, bn_eps: float, device=None):
        super().__init__()
        self.shortcut = shortcut
        self.module_list = nn.ModuleList(
            nn.Sequential(ConvModule(ch, ch // 2, 1, bn_eps=bn_eps, device=device),
                          ConvModule(ch // 2, ch, 3, bn_eps=bn_eps, device=device))
            for _ in range(n))

    def forward(self, x):
        for pair in self.module_list:
            y = pair(x)
            x = x + y if self.shortcut else y
        return x


DARKNET_TAPS = (6, 8, 13)  # SeqTR out_layer: V1 (stride 8), V2 (stride 16), V3 (stride 32)


class DarkNet53(nn.Module):
    """Darknet-53 plus the first six YOLOv3 head convs, as `darknet.0 .. darknet.13` (§4.1)."""

    def __init__(self, cfg: Config, device=None):
        super().__init__()
        w, e = cfg.w0, cfg.bn_eps
        b = cfg.blocks

        def conv(ci, co, k, s=1):
            return ConvModule(ci, co, k, s, bn_eps=e, device=device)

        def block(ch, n, shortcut=True):
            return DarknetBlock(ch, n, shortcut, e, device=device)

        self.darknet = nn.ModuleList([
            conv(3, w, 3),                 # 0
            conv(w, 2 * w, 3, 2),          # 1
            block(2 * w, b[0]),            # 2
            conv(2 * w, 4 * w, 3, 2),      # 3
            block(4 * w, b[1]),            # 4
            conv(4 * w, 8 * w, 3, 2),      # 5
            block(8 * w, b[2]),            # 6  -> V1
            conv(8 * w, 16 * w, 3, 2),     # 7
            block(16 * w, b[3]),           # 8  -> V2
            conv(16 * w, 32 * w, 3, 2),    # 9
            block(32 * w, b[4]),           # 10
            block(32 * w, cfg.neck_blocks, shortcut=False),  # 11
            conv(32 * w, 16 * w, 1),       # 12
            conv(16 * w, 32 * w, 3),       # 13 -> V3
        ])

    def forward(self, x):
        taps = []
        for i, m in enumerate(self.darknet):
            x = m(x)
            if i in DARKNET_TAPS:
                taps.append(x)
        return taps


class SimpleFusion(nn.Module):
    """SeqTR SimpleFusion(bottom_up) without its language gate (§4.2): V1,V2,V3 -> F with C3 channels."""

    def __init__(self, cfg: Config, device=None):
        super().__init__()
        c1, c2, c3, e = cfg.C1, cfg.C2, cfg.C3, cfg.bn_eps
        m = c1 + c2
        t = m + c3
        self.down_bot2mid = nn.Sequential(nn.AvgPool2d(2, 2), ConvModule(c1, c1, 3, bn_eps=e, device=device))
        self.down_mid2top = nn.Sequential(nn.AvgPool2d(2, 2), ConvModule(m, m, 3, bn_eps=e, device=device))
        self.top_project = nn.Sequential(ConvModule(t, t, 3, bn_eps=e, device=device),
                                         ConvModule(t, c3, 1, bn_eps=e, device=device))

    def forward(self, v1, v2, v3):
        a = self.down_bot2mid(v1)
        mid = torch.cat([a, v2], dim=1)
        b = self.down_mid2top(mid)
        top = torch.cat([b, v3], dim=1)
        return self.top_project(top)


# ----------------------------------------------------------------------------------------------------
# Language side (§4.4, §4.5)
# ----------------------------------------------------------------------------------------------------
class OVA(nn.Module):
    """Per-point Linear(d_os -> d_ova), then global max over the point axis (§4.4)."""

    def __init__(self, cfg: Config, device=None):
        super().__init__()
        self.upsample = nn.Linear(cfg.d_os, cfg.d_ova, device=device)

    def forward(self, feats):  # [B, N_near, d_os] -> [B, d_ova]
        return self.upsample(feats).amax(dim=1)


class SBAE(nn.Module):
    def __init__(self, cfg: Config, device=None):
        super().__init__()
        self.vis_enc_img = DarkNet53(cfg, device)
        if cfg.use_seg:
            self.vis_enc_seg = DarkNet53(cfg, device)
        self.fusion_img = SimpleFusion(cfg, device)
        if cfg.use_seg:
            self.fusion_seg = SimpleFusion(cfg, device)
        self.lang_proj = nn.Linear(cfg.d_hmix, cfg.d_sbae, device=device)
        layer = nn.TransformerDecoderLayer(cfg.d_sbae, cfg.h_sbae, cfg.ff_sbae, dropout=0.1, activation="relu",
                                           layer_norm_eps=cfg.ln_eps, batch_first=True, norm_first=False,
                                           device=device)
        self.cross_attn = nn.TransformerDecoder(layer, cfg.n_crs, norm=None)


# ----------------------------------------------------------------------------------------------------
# OTVP (§4.7)
# ----------------------------------------------------------------------------------------------------
class TransformerEncoderLayerWithPositionEmbedding(nn.TransformerEncoderLayer):
    """Stock post-norm encoder layer whose self-attention gets q = k = src + pos, v = src (SeqTR)."""

    def forward(self, src, pos):
        q = k = src + pos
        src = self.norm1(src + self.dropout1(self.self_attn(q, k, src, need_weights=False)[0]))
        ff = self.linear2(self.dropout(self.activation(self.linear1(src))))
        return self.norm2(src + self.dropout2(ff))


class TransformerDecoderLayerWithPositionEmbedding(nn.TransformerDecoderLayer):
    """DETR decoder layer: q gets +query_pos, cross-attention k gets +memory_pos, values never do."""

    def forward(self, tgt, memory, query_pos, memory_pos):
        q = k = tgt + query_pos
        tgt = self.norm1(tgt + self.dropout1(self.self_attn(q, k, tgt, need_weights=False)[0]))
        ca = self.multihead_attn(tgt + query_pos, memory + memory_pos, memory, need_weights=False)[0]
        tgt = self.norm2(tgt + self.dropout2(ca))
        ff = self.linear2(self.dropout(self.activation(self.linear1(tgt))))
        return self.norm3(tgt + self.dropout3(ff))


class InputProj(nn.Module):
    """SeqTR input_proj: Conv2d 1x1 with bias, then GroupNorm, no activation (keys `conv`, `gn`)."""

    def __init__(self, cfg: Config, device=None):
        super().__init__()
        self.conv = nn.Conv2d(cfg.d_sbae, cfg.d, 1, bias=True, device=device)
        self.gn = nn.GroupNorm(cfg.gn_groups, cfg.d, eps=1e-5, affine=True, device=device)

    def forward(self, x):
        return self.gn(self.conv(x))


class PosEncoder(nn.Module):
    def __init__(self, cfg: Config, device=None):
        super().__init__()
        self.layers = nn.ModuleList(
            TransformerEncoderLayerWithPositionEmbedding(cfg.d, cfg.h, cfg.ff, dropout=0.1, activation="relu",
                                                         layer_norm_eps=cfg.ln_eps, batch_first=True,
                                                         norm_first=False, device=device)
            for _ in range(cfg.n_enc))

    def forward(self, src, pos):
        for layer in self.layers:
            src = layer(src, pos)
        return src


class PosDecoder(nn.Module):
    def __init__(self, cfg: Config, device=None):
        super().__init__()
        self.layers = nn.ModuleList(
            TransformerDecoderLayerWithPositionEmbedding(cfg.d, cfg.h, cfg.ff, dropout=0.1, activation="relu",
                                                         layer_norm_eps=cfg.ln_eps, batch_first=True,
                                                         norm_first=False, device=device)
            for _ in range(cfg.n_dec))
        self.norm = nn.LayerNorm(cfg.d, eps=cfg.ln_eps, device=device)

    def forward(self, tgt, memory, query_pos, memory_pos):
        for layer in self.layers:
            tgt = layer(tgt, memory, query_pos, memory_pos)
        return self.norm(tgt)


def sine_pos_embed_2d(h: int, w: int, d: int, device=None) -> torch.Tensor:
    """§4.7(b): SeqTR SinePositionalEncoding2D(num_feature=d/2, normalize=True), all-valid mask, float32.

    Returns P [h*w, d]; channels 0..d/2-1 are the y half, d/2..d-1 the x half, token n = r*w + c.
    """
    half = d // 2
    scale = 2 * math.pi
    eps = 1e-6
    y_embed = torch.arange(1, h + 1, dtype=torch.float32, device=device)
    x_embed = torch.arange(1, w + 1, dtype=torch.float32, device=device)
    y_embed = y_embed / (y_embed[-1:] + eps) * scale
    x_embed = x_embed / (x_embed[-1:] + eps) * scale
    dim_t = torch.arange(half, dtype=torch.float32, device=device)
    dim_t = 10000.0 ** (2 * torch.div(dim_t, 2, rounding_mode="floor") / half)
    pos_y = y_embed[:, None] / dim_t            # [h, half]
    pos_x = x_embed[:, None] / dim_t            # [w, half]
    pos_y = torch.stack((pos_y[:, 0::2].sin(), pos_y[:, 1::2].cos()), dim=2).reshape(h, half)
    pos_x = torch.stack((pos_x[:, 0::2].sin(), pos_x[:, 1::2].cos()), dim=2).reshape(w, half)
    grid_y = pos_y[:, None, :].expand(h, w, half)
    grid_x = pos_x[None, :, :].expand(h, w, half)
    return torch.cat((grid_y, grid_x), dim=2).reshape(h * w, d)


class OTVP(nn.Module):
    def __init__(self, cfg: Config, device=None):
        super().__init__()
        self.input_proj = InputProj(cfg, device)
        self.encoder = PosEncoder(cfg, device)
        self.decoder = PosDecoder(cfg, device)
        self.query_embed = nn.Embedding(cfg.N_q, cfg.d, device=device)
        self.vertex_head = nn.Linear(cfg.d, 2, device=device)


# ----------------------------------------------------------------------------------------------------
# Whole model
# ----------------------------------------------------------------------------------------------------
class OSMI3D(nn.Module):
    def __init__(self, cfg: Config, device=None):
        super().__init__()
        cfg.validate()
        self.cfg = cfg
        self.sbae = SBAE(cfg, device)
        if cfg.use_ova:
            self.ova = OVA(cfg, device)
        self.otvp = OTVP(cfg, device)

    def input_names(self):
        """Runtime inputs this config consumes (§2, §15 ablations), in spec order."""
        cfg = self.cfg
        return (["img"] + (["seg"] if cfg.use_seg else []) + ["h_llp"] + (["h_vci"] if cfg.use_vci else [])
                + (["ova_feats"] if cfg.use_ova else []))

    def forward(self, img, seg=None, h_llp=None, h_vci=None, ova_feats=None, return_intermediates=False):
        """Inputs are already preprocessed float32 (§3). Returns Ŷ [B, N_q, 2] in (0,1), or (Ŷ, dict)."""
        cfg = self.cfg
        self._check_inputs(img, seg, h_llp, h_vci, ova_feats)
        dbg: Dict[str, torch.Tensor] = {}

        # §4.1-4.3 visual path
        v_img = self.sbae.vis_enc_img(img)
        f_img = self.sbae.fusion_img(*v_img)
        dbg.update({"img.V1": v_img[0], "img.V2": v_img[1], "img.V3": v_img[2], "F_img": f_img})
        feats = [f_img]
        if cfg.use_seg:
            v_seg = self.sbae.vis_enc_seg(seg)
            f_seg = self.sbae.fusion_seg(*v_seg)
            dbg.update({"seg.V1": v_seg[0], "seg.V2": v_seg[1], "seg.V3": v_seg[2], "F_seg": f_seg})
            feats.append(f_seg)
        v_mix = torch.cat(feats, dim=1)                       # [B, d_sbae, h', w']
        bsz, _, gh, gw = v_mix.shape
        x0 = v_mix.flatten(2).transpose(1, 2)                 # [B, h'w', d_sbae], token n = r*w' + c
        dbg["X0"] = x0

        # §4.4-4.5 language side: h_mix = concat(h_llp, h_vci, h_ova) -> one memory token
        lang = [h_llp]
        if cfg.use_vci:
            lang.append(h_vci)
        if cfg.use_ova:
            h_ova = self.ova(ova_feats)
            dbg["h_ova"] = h_ova
            lang.append(h_ova)
        mem_tok = self.sbae.lang_proj(torch.cat(lang, dim=1)).unsqueeze(1)   # [B, 1, d_sbae]
        dbg["M"] = mem_tok

        # §4.6 SBAE cross-attention encoder (stock layers, no positions)
        s_a = self.sbae.cross_attn(x0, mem_tok)
        dbg["S_a"] = s_a

        # §4.7 OTVP
        s_map = s_a.transpose(1, 2).reshape(bsz, cfg.d_sbae, gh, gw)
        z = self.otvp.input_proj(s_map).flatten(2).transpose(1, 2)           # [B, h'w', d]
        pos = sine_pos_embed_2d(gh, gw, cfg.d, device=z.device).unsqueeze(0)
        dbg["Z"] = z
        dbg["P"] = pos[0]
        mem = self.otvp.encoder(z, pos)
        dbg["Mem"] = mem
        query_pos = self.otvp.query_embed.weight.unsqueeze(0).expand(bsz, -1, -1)
        tgt = torch.zeros_like(query_pos)
        t = self.otvp.decoder(tgt, mem, query_pos, pos)
        dbg["T"] = t
        y = torch.sigmoid(self.otvp.vertex_head(t))                          # [B, N_q, 2] = (u, v)
        return (y, dbg) if return_intermediates else y

    def _check_inputs(self, img, seg, h_llp, h_vci, ova_feats):
        cfg = self.cfg
        expect = {"img": (img, (3, cfg.H, cfg.W)), "h_llp": (h_llp, (cfg.d_llp,))}
        if cfg.use_seg:
            expect["seg"] = (seg, (3, cfg.H, cfg.W))
        if cfg.use_vci:
            expect["h_vci"] = (h_vci, (cfg.d_vci,))
        if cfg.use_ova:
            expect["ova_feats"] = (ova_feats, (cfg.N_near, cfg.d_os))
        bsz = img.shape[0] if img is not None else None
        for name, (t, shape) in expect.items():
            if t is None:
                raise ValueError(f"input '{name}' is required by this config")
            if tuple(t.shape) != (bsz,) + shape:
                raise ValueError(f"input '{name}' has shape {list(t.shape)}, expected {[bsz, *shape]}")


def preprocess(rgb_u8: np.ndarray, pixel_scale: float) -> torch.Tensor:
    """§3: uint8 H x W x 3 RGB -> float32 [3, H, W] = value * pixel_scale (no resize, no mean/std)."""
    if rgb_u8.dtype != np.uint8 or rgb_u8.ndim != 3 or rgb_u8.shape[2] != 3:
        raise ValueError(f"preprocess: expected uint8 HxWx3 RGB, got {rgb_u8.dtype} {list(rgb_u8.shape)}")
    x = torch.from_numpy(np.ascontiguousarray(rgb_u8.transpose(2, 0, 1))).to(torch.float32)
    return x * np.float32(pixel_scale)


def load_checkpoint(path: str, cfg: Optional[Config] = None):
    """Load a §6.3 safetensors checkpoint into a float32 eval-mode model; returns (cfg, model).

    The config comes from __metadata__["config"] unless given. Every expected key must be present with its
    shape; unknown keys are rejected; `*.num_batches_tracked` is optional (§6.3).
    """
    from config import config_from_json
    from safetensors_io import load_file

    tensors, metadata = load_file(path)
    if cfg is None:
        if "config" not in metadata:
            raise ValueError(f"checkpoint {path}: no config in __metadata__ and none given")
        cfg = config_from_json(metadata["config"])
    model = OSMI3D(cfg, device="meta").to_empty(device="cpu").eval()
    expected = model.state_dict()
    # §6.3: unknown keys are rejected, except `*.num_batches_tracked` (optional, ignored).
    unknown = sorted(k for k in set(tensors) - set(expected) if not k.endswith(".num_batches_tracked"))
    if unknown:
        raise ValueError(f"checkpoint {path}: unexpected tensor '{unknown[0]}' ({len(unknown)} unexpected)")
    missing = sorted(k for k in expected if k not in tensors and not k.endswith("num_batches_tracked"))
    if missing:
        raise ValueError(f"checkpoint {path}: missing tensor '{missing[0]}' ({len(missing)} missing)")
    with torch.no_grad():
        for name, dst in expected.items():
            src = tensors.get(name)
            if src is None:
                dst.zero_()
                continue
            if tuple(src.shape) != tuple(dst.shape):
                raise ValueError(f"checkpoint {path}: tensor '{name}' has shape {list(src.shape)}, "
                                 f"expected {list(dst.shape)}")
            dst.copy_(src.to(dst.dtype))
    return cfg, model
