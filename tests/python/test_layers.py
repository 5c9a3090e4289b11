"""Stock-layer equivalence (§13), an explicit-math check of the position-embedded layers (§5), the 2-D
sine encoding (§4.7b), preprocessing (§3) and whole-model forward at the tiny config."""
import dataclasses
import math
import unittest

import numpy as np
import torch
import torch.nn as nn

import osmi_test_util  # noqa: F401
from config import load_config
from osmi3d import (OSMI3D, TransformerDecoderLayerWithPositionEmbedding,
                    TransformerEncoderLayerWithPositionEmbedding, preprocess, sine_pos_embed_2d)

D, H, FF = 32, 4, 48


def randomise(module, seed):
    g = torch.Generator().manual_seed(seed)
    with torch.no_grad():
        for p in module.parameters():
            p.copy_(torch.randn(p.shape, generator=g) * 0.3)
    return module.eval()


def np_mha(xq, xk, xv, mha):
    """§5 MultiheadAttention in float64 numpy: packed in_proj rows q,k,v; heads split by columns."""
    w = mha.in_proj_weight.detach().double().numpy()
    b = mha.in_proj_bias.detach().double().numpy()
    e = w.shape[1]
    q = xq @ w[:e].T + b[:e]
    k = xk @ w[e:2 * e].T + b[e:2 * e]
    v = xv @ w[2 * e:].T + b[2 * e:]
    dh = e // mha.num_heads
    heads = []
    for j in range(mha.num_heads):
        s = q[:, j * dh:(j + 1) * dh] @ k[:, j * dh:(j + 1) * dh].T / math.sqrt(dh)
        s = np.exp(s - s.max(axis=1, keepdims=True))
        s /= s.sum(axis=1, keepdims=True)
        heads.append(s @ v[:, j * dh:(j + 1) * dh])
    o = np.concatenate(heads, axis=1)
    return o @ mha.out_proj.weight.detach().double().numpy().T + mha.out_proj.bias.detach().double().numpy()


def np_ln(x, ln):
    mu = x.mean(-1, keepdims=True)
    var = ((x - mu) ** 2).mean(-1, keepdims=True)
    return (x - mu) / np.sqrt(var + ln.eps) * ln.weight.detach().double().numpy() + ln.bias.detach().double().numpy()


def np_ffn(x, layer):
    l1, l2 = layer.linear1, layer.linear2
    h = np.maximum(x @ l1.weight.detach().double().numpy().T + l1.bias.detach().double().numpy(), 0)
    return h @ l2.weight.detach().double().numpy().T + l2.bias.detach().double().numpy()


class StockEquivalenceTest(unittest.TestCase):
    def test_encoder_layer_with_zero_pos_is_stock(self):
        ours = randomise(TransformerEncoderLayerWithPositionEmbedding(D, H, FF, batch_first=True), 1)
        stock = nn.TransformerEncoderLayer(D, H, FF, batch_first=True).eval()
        stock.load_state_dict(ours.state_dict())
        x = torch.randn(2, 7, D)
        with torch.no_grad():
            torch.testing.assert_close(ours(x, torch.zeros(1, 7, D)), stock(x), atol=1e-5, rtol=1e-5)

    def test_decoder_layer_with_zero_pos_is_stock(self):
        ours = randomise(TransformerDecoderLayerWithPositionEmbedding(D, H, FF, batch_first=True), 2)
        stock = nn.TransformerDecoderLayer(D, H, FF, batch_first=True).eval()
        stock.load_state_dict(ours.state_dict())
        t, m = torch.randn(2, 5, D), torch.randn(2, 9, D)
        with torch.no_grad():
            torch.testing.assert_close(ours(t, m, torch.zeros(1, 5, D), torch.zeros(1, 9, D)), stock(t, m),
                                       atol=1e-5, rtol=1e-5)

    def test_state_dict_names_equal_stock(self):
        self.assertEqual(list(TransformerEncoderLayerWithPositionEmbedding(D, H, FF).state_dict()),
                         list(nn.TransformerEncoderLayer(D, H, FF).state_dict()))
        self.assertEqual(list(TransformerDecoderLayerWithPositionEmbedding(D, H, FF).state_dict()),
                         list(nn.TransformerDecoderLayer(D, H, FF).state_dict()))


class ConvModuleTest(unittest.TestCase):
    def test_bn_folding_formula_of_section_4_1(self):
        # w' = w*g/sqrt(var+eps), b' = beta - mean*g/sqrt(var+eps): what the converter does, on the
        # calibrated BN statistics of a real random checkpoint.
        from make_checkpoint import build_random_state
        from osmi3d import ConvModule
        cfg = load_config("tiny")
        state = build_random_state(cfg, 11)
        prefix = "sbae.vis_enc_img.darknet.3."
        cm = ConvModule(2 * cfg.w0, 4 * cfg.w0, 3, 2).eval()
        cm.load_state_dict({k[len(prefix):]: v for k, v in state.items() if k.startswith(prefix)})
        bn = cm.bn
        scale = bn.weight / torch.sqrt(bn.running_var + bn.eps)
        w = cm.conv.weight * scale[:, None, None, None]
        b = bn.bias - bn.running_mean * scale
        x = torch.randn(1, 2 * cfg.w0, 33, 31)
        with torch.no_grad():
            want = torch.nn.functional.leaky_relu(torch.nn.functional.conv2d(x, w, b, stride=2, padding=1), 0.1)
            got = cm(x)
        self.assertEqual(list(got.shape), [1, 4 * cfg.w0, 17, 16])  # ceil(H/2) with padding 1
        torch.testing.assert_close(got, want, atol=1e-5, rtol=1e-5)
        self.assertGreater(float((bn.running_mean.abs()).max()), 0.0)   # stats are not the identity
        self.assertGreater(float((bn.running_var - 1).abs().max()), 0.0)


class PositionEmbeddedMathTest(unittest.TestCase):
    def test_encoder_layer_matches_explicit_math(self):
        layer = randomise(TransformerEncoderLayerWithPositionEmbedding(D, H, FF, batch_first=True), 3)
        z, p = torch.randn(1, 6, D), torch.randn(1, 6, D)
        with torch.no_grad():
            got = layer(z, p)[0].double().numpy()
        zz, pp = z[0].double().numpy(), p[0].double().numpy()
        x = np_ln(zz + np_mha(zz + pp, zz + pp, zz, layer.self_attn), layer.norm1)
        x = np_ln(x + np_ffn(x, layer), layer.norm2)
        np.testing.assert_allclose(got, x, atol=2e-5)

    def test_decoder_layer_matches_explicit_math(self):
        layer = randomise(TransformerDecoderLayerWithPositionEmbedding(D, H, FF, batch_first=True), 4)
        t, q = torch.randn(1, 5, D), torch.randn(1, 5, D)
        m, p = torch.randn(1, 7, D), torch.randn(1, 7, D)   # memory length 7 != 5 queries
        with torch.no_grad():
            got = layer(t, m, q, p)[0].double().numpy()
        tt, qq, mm, pp = (a[0].double().numpy() for a in (t, q, m, p))
        x = np_ln(tt + np_mha(tt + qq, tt + qq, tt, layer.self_attn), layer.norm1)
        x = np_ln(x + np_mha(x + qq, mm + pp, mm, layer.multihead_attn), layer.norm2)
        x = np_ln(x + np_ffn(x, layer), layer.norm3)
        np.testing.assert_allclose(got, x, atol=2e-5)


class PosEncodingAndPreprocessTest(unittest.TestCase):
    def test_sine_encoding_formula(self):
        h, w, d = 15, 20, 256
        p = sine_pos_embed_2d(h, w, d).double().numpy()
        self.assertEqual(p.shape, (300, 256))
        for r, c, k in [(0, 0, 0), (0, 0, 1), (3, 7, 10), (14, 19, 127), (5, 2, 64), (9, 11, 33)]:
            n = r * w + c
            t = 10000 ** (2 * (k // 2) / 128)
            yy = (r + 1) / (h + 1e-6) * 2 * math.pi
            xx = (c + 1) / (w + 1e-6) * 2 * math.pi
            fy = math.sin if k % 2 == 0 else math.cos
            self.assertAlmostEqual(p[n, k], fy(yy / t), places=5)
            self.assertAlmostEqual(p[n, 128 + k], fy(xx / t), places=5)
        self.assertEqual(sine_pos_embed_2d(h, w, d).dtype, torch.float32)

    def test_preprocess(self):
        rgb = np.arange(2 * 3 * 3, dtype=np.uint8).reshape(2, 3, 3) * 14
        x = preprocess(rgb, 1 / 255)
        self.assertEqual(list(x.shape), [3, 2, 3])
        self.assertAlmostEqual(float(x[1, 1, 2]), rgb[1, 2, 1] / 255, places=6)
        with self.assertRaisesRegex(ValueError, "uint8 HxWx3"):
            preprocess(rgb.astype(np.float32), 1 / 255)


class WholeModelTest(unittest.TestCase):
    def inputs(self, cfg, b=1):
        g = torch.Generator().manual_seed(0)
        d = dict(img=torch.rand(b, 3, cfg.H, cfg.W, generator=g), seg=torch.rand(b, 3, cfg.H, cfg.W, generator=g),
                 h_llp=torch.randn(b, cfg.d_llp, generator=g), h_vci=torch.randn(b, cfg.d_vci, generator=g),
                 ova_feats=torch.randn(b, cfg.N_near, cfg.d_os, generator=g))
        return d

    def test_forward_shapes_and_range(self):
        cfg = load_config("tiny")
        model = OSMI3D(cfg).eval()
        with torch.no_grad():
            y, dbg = model(**self.inputs(cfg, 2), return_intermediates=True)
        self.assertEqual(list(y.shape), [2, 10, 2])
        self.assertTrue(bool(((y > 0) & (y < 1)).all()))
        self.assertEqual(list(dbg["X0"].shape), [2, 4, 64])
        self.assertEqual(list(dbg["img.V1"].shape), [2, 8, 8, 8])
        self.assertEqual(list(dbg["M"].shape), [2, 1, 64])
        self.assertEqual(list(dbg["Mem"].shape), [2, 4, 32])

    def test_batch_items_are_independent(self):
        cfg = load_config("tiny")
        # float64: default-init activations are tiny and GroupNorm over 4 tokens amplifies float32 noise.
        model = OSMI3D(cfg).double().eval()
        x = {k: v.double() for k, v in self.inputs(cfg, 2).items()}
        with torch.no_grad():
            both = model(**x)
            first = model(**{k: v[:1] for k, v in x.items()})
            second = model(**{k: v[1:] for k, v in x.items()})
        torch.testing.assert_close(both, torch.cat([first, second]), atol=1e-10, rtol=1e-10)
        self.assertGreater(float((first - second).abs().max()), 1e-4)  # the inputs do matter

    def test_ablations_run_and_ignore_dropped_inputs(self):
        tiny = load_config("tiny")
        for changes, unused in [({"use_vci": False}, "h_vci"), ({"use_ova": False}, "ova_feats"),
                                ({"use_seg": False, "d_sbae": 32}, "seg")]:
            cfg = dataclasses.replace(tiny, **changes)
            model = OSMI3D(cfg).eval()
            x = self.inputs(cfg)
            self.assertNotIn(unused, model.input_names())
            with torch.no_grad():
                y = model(**{**x, unused: None})
            self.assertEqual(list(y.shape), [1, 10, 2])

    def test_bad_input_shape_is_named(self):
        cfg = load_config("tiny")
        model = OSMI3D(cfg).eval()
        x = self.inputs(cfg)
        x["h_vci"] = torch.randn(1, 15)
        with self.assertRaisesRegex(ValueError, "input 'h_vci' has shape \\[1, 15\\], expected \\[1, 16\\]"):
            model(**x)
        x.pop("h_vci")
        with self.assertRaisesRegex(ValueError, "input 'h_vci' is required"):
            model(**x)

    def test_single_memory_token_makes_cross_attention_qk_irrelevant(self):
        # §4.6 consequence: with one memory token, SBAE multihead_attn q/k weights do not affect S_a.
        cfg = load_config("tiny")
        model = OSMI3D(cfg).eval()
        x = self.inputs(cfg)
        with torch.no_grad():
            _, a = model(**x, return_intermediates=True)
            w = model.sbae.cross_attn.layers[0].multihead_attn.in_proj_weight
            w[: 2 * cfg.d_sbae].mul_(-3.0)
            _, b = model(**x, return_intermediates=True)
        torch.testing.assert_close(a["S_a"], b["S_a"], atol=1e-5, rtol=1e-5)


if __name__ == "__main__":
    unittest.main()
