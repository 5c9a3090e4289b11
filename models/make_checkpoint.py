"""Write a random-weight OSMI-3D checkpoint (safetensors, spec §6.3) for conversion and parity tests.

    /usr/bin/python3 models/make_checkpoint.py --config {paper,demo,tiny,PATH} --seed S \
        [--dtype f32|f16|bf16] [--calib-batch N] [--text-encoder NAME] -o OUT.safetensors

Why the weights look the way they do:
* Convs are He-scaled (std sqrt(2/fan_in), LeakyReLU), Linears std 1/sqrt(fan_in), so the transformer
  parts keep O(1) activations; norms get gamma ~ U(0.75, 1.25), beta ~ N(0, 0.1); biases ~ N(0, 0.05).
* BatchNorm running statistics are non-trivial so that BN folding is really exercised, but they are
  calibrated: one forward pass on four random inputs (synthetic.py, seeds seed+1 .. seed+4; --calib-batch N
  takes N) measures each
  BN's input channel means mu_c and the layer's mean channel variance s2, and the file stores
  running_mean = mu_c + 0.1*s*N(0,1) and running_var = s2*U(0.5, 1.5) per channel. Pure random stats (mean ~ N(0,0.1), var ~ U(0.5,1.5)) would let the
  activations grow or vanish geometrically over the 58 convs and the residual stacks; with calibration
  every BN output stays O(1) at any depth.
* OTVP attention q/k weights get a gain of 2 and the vertex head is recentred and rescaled on the same
  calibration input (see _calibrate_vertex_head), so the 10 vertices are spread over (0,1)^2, the mask
  is not empty, and the output depends on the input.
* num_batches_tracked is stored as I64 0; the config JSON goes into __metadata__["config"], and
  --text-encoder NAME (e.g. osmi-hash-v1, text_embed.py) into __metadata__["text_encoder"], which the
  converter records in the model so that `osmi run --instruction TEXT` can embed texts (it checks NAME).
"""
from __future__ import annotations

import argparse
import sys

import torch
import torch.nn as nn

from config import Config, ConfigError, load_config
from osmi3d import OSMI3D
from safetensors_io import SafetensorsError, write_streaming
from synthetic import model_kwargs, random_inputs

QK_GAIN = 2.0  # higher gains make the float32 output ill-conditioned (f32 vs f64 Ŷ differs by ~1e-4 at 6)
VERTEX_LOGIT_SPREAD = 0.8  # sigmoid(±2 x 0.8) keeps nearly all vertices inside (0.15, 0.85)
CALIB_BATCH = 4  # statistics over four different inputs, so the scales hold for inputs not seen here
DTYPE_NAMES = {"f32": "F32", "f16": "F16", "bf16": "BF16"}


def _init_tensor(name: str, shape, gen: torch.Generator) -> torch.Tensor:
    """Random value for one state_dict entry; the rule is chosen from the canonical name."""
    def normal(std):
        return torch.randn(shape, generator=gen) * std

    def uniform(lo, hi):
        return lo + (hi - lo) * torch.rand(shape, generator=gen)

    if name.endswith("num_batches_tracked"):
        return torch.zeros(shape, dtype=torch.int64)
    if name.endswith("running_mean"):
        return torch.zeros(shape)          # replaced by calibration
    if name.endswith("running_var"):
        return torch.ones(shape)           # replaced by calibration
    owner = name.split(".")[:-1]           # module path of the parameter
    if any(s in ("bn", "gn") or s.startswith("norm") for s in owner):  # BN, GN, LayerNorm affine
        return uniform(0.75, 1.25) if name.endswith("weight") else normal(0.1)
    if name == "otvp.query_embed.weight":
        return normal(1.0)
    if name.endswith("bias"):
        return normal(0.05)
    if len(shape) == 4:                    # conv [Co, Ci, k, k]
        fan_in = shape[1] * shape[2] * shape[3]
        gain = 1.0 if name.startswith("otvp.input_proj") else 2.0  # input_proj has no activation
        return normal((gain / fan_in) ** 0.5)
    if name.startswith("otvp.") and name.endswith("in_proj_weight"):
        # Rows 0..2E-1 are W_q, W_k: a gain of QK_GAIN sharpens OTVP attention so that the 10 queries
        # attend to different memory tokens and the vertices depend visibly on the input.
        w = normal(shape[1] ** -0.5)
        w[: 2 * shape[1]] *= QK_GAIN
        return w
    if len(shape) == 2:                    # Linear / packed in_proj [out, in]
        return normal(shape[1] ** -0.5)
    raise AssertionError(f"no init rule for '{name}' {list(shape)}")


def calibration_batch(cfg: Config, seed: int, n: int = CALIB_BATCH) -> dict:
    """n random inputs (seeds seed+1, seed+2, ...) stacked along the batch axis."""
    parts = [model_kwargs(random_inputs(cfg, seed + 1 + i)) for i in range(n)]
    return {k: torch.cat([p[k] for p in parts]) for k in parts[0]}


def _calibrate(model: OSMI3D, cfg: Config, seed: int, gen: torch.Generator, n: int = CALIB_BATCH) -> None:
    """BN statistics and the vertex head from ONE forward pass over the calibration batch.

    Each BN's running stats are set by a pre-hook from the statistics of its actual input, perturbed (see
    the module doc), before that BN runs; an eval-mode BN then normalises with exactly those stats, so the
    decoder output T of this same pass is the T a second forward would give, and the vertex head is
    calibrated on it (the random stream `gen` is consumed in the same order as with two passes).
    """
    def pre_hook(bn: nn.BatchNorm2d, args):
        x = args[0]
        mu = x.mean(dim=(0, 2, 3))
        # One variance for the whole layer (the mean of the channel variances), not one per channel:
        # a channel that happens to be nearly constant on the calibration images would otherwise get
        # a huge gain, and over 58 convs those gains compound on any other input.
        var = x.var(dim=(0, 2, 3), unbiased=False).mean().clamp_min(1e-6)
        c = mu.numel()
        bn.running_mean.copy_(mu + 0.1 * var.sqrt() * torch.randn(c, generator=gen))
        bn.running_var.copy_(var * (0.5 + torch.rand(c, generator=gen)))

    hooks = [m.register_forward_pre_hook(pre_hook) for m in model.modules() if isinstance(m, nn.BatchNorm2d)]
    try:
        with torch.no_grad():
            _, dbg = model(**calibration_batch(cfg, seed, n), return_intermediates=True)
    finally:
        for h in hooks:
            h.remove()
    _calibrate_vertex_head(model, cfg, dbg["T"], gen)


def _calibrate_vertex_head(model: OSMI3D, cfg: Config, t: torch.Tensor, gen: torch.Generator) -> None:
    """Rescale the random vertex head so its logits have mean ~N(0, 0.3) and spread 0.8 over the queries
    of the calibration inputs (spread measured over inputs and queries together); `t` is the decoder
    output T [n, N_q, d] on the calibration batch.

    With random weights the decoder output T is dominated by a query-independent component; projected
    as is, all 10 vertices land on one point near a corner and the §10 mask is empty. Centring on that
    component and normalising the per-query spread gives a polygon with area that moves with the input.
    """
    with torch.no_grad():
        t = t.reshape(-1, cfg.d)                                  # [n * N_q, d]
        head = model.otvp.vertex_head
        logits = t @ head.weight.T                                # [n * N_q, 2]
        spread = logits.std(dim=0, unbiased=False).clamp_min(1e-6)
        head.weight.mul_(VERTEX_LOGIT_SPREAD / spread[:, None])
        centre = (t.mean(dim=0) @ head.weight.T)
        head.bias.copy_(-centre + 0.3 * torch.randn(2, generator=gen))


def build_random_state(cfg: Config, seed: int, calib_batch: int = CALIB_BATCH) -> dict:
    """The full float32 state_dict of a random, BN-calibrated model (deterministic in seed and
    calib_batch, up to the last bits of the float32 calibration pass)."""
    gen = torch.Generator().manual_seed(seed)
    meta = OSMI3D(cfg, device="meta")
    model = meta.to_empty(device="cpu").eval()
    with torch.no_grad():
        for name, t in model.state_dict().items():  # state_dict tensors alias the module's storage
            t.copy_(_init_tensor(name, tuple(t.shape), gen))
    _calibrate(model, cfg, seed, gen, calib_batch)
    return model.state_dict()


def write_checkpoint(cfg: Config, state: dict, path: str, dtype: str = "F32", text_encoder: str = None) -> None:
    specs = [(n, "I64" if t.dtype == torch.int64 else dtype, list(t.shape)) for n, t in state.items()]
    meta = {"config": cfg.to_json()}
    if text_encoder is not None:
        meta["text_encoder"] = text_encoder
    write_streaming(path, specs, lambda n: state[n], meta)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description="Write a random-weight OSMI-3D safetensors checkpoint.")
    ap.add_argument("--config", required=True, help="paper, demo, tiny or a JSON path")
    ap.add_argument("--seed", type=int, required=True)
    ap.add_argument("--dtype", default="f32", choices=sorted(DTYPE_NAMES))
    ap.add_argument("--calib-batch", type=int, default=CALIB_BATCH, metavar="N",
                    help=f"calibration inputs (default {CALIB_BATCH}); fewer is faster at the paper size")
    ap.add_argument("--text-encoder", metavar="NAME", default=None,
                    help="record NAME (e.g. osmi-hash-v1) as __metadata__['text_encoder']; default: none")
    ap.add_argument("-o", "--output", required=True)
    args = ap.parse_args(argv)
    if args.calib_batch < 1:
        print("make_checkpoint: --calib-batch must be >= 1", file=sys.stderr)
        return 2
    torch.set_num_threads(1)
    try:
        cfg = load_config(args.config)
        state = build_random_state(cfg, args.seed, args.calib_batch)
        write_checkpoint(cfg, state, args.output, DTYPE_NAMES[args.dtype], args.text_encoder)
    except (ConfigError, SafetensorsError) as exc:
        print(f"make_checkpoint: {exc}", file=sys.stderr)
        return 2
    except OSError as exc:
        print(f"make_checkpoint: cannot write '{args.output}': {exc.strerror}", file=sys.stderr)
        return 2
    return 0


if __name__ == "__main__":
    sys.exit(main())
