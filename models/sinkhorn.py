"""§11 PML: entropic OT cost <C, P~> between predicted and GT vertex sets, in torch float64.

Log-domain Sinkhorn with POT's exact schedule (`ot.bregman.sinkhorn_log`): column update, then row update,
and a marginal check on every 10th iteration starting at it = 0. Nothing is detached, so autodiff through
the unrolled loop gives the exact gradient of the returned value (what POT's torch backend does).
"""
from __future__ import annotations

from typing import Tuple

import torch

NUM_ITER_MAX = 1000   # POT default
STOP_THR = 1e-9       # POT default


def sinkhorn_cost(src: torch.Tensor, dst: torch.Tensor, reg: float = 0.01, num_iter_max: int = NUM_ITER_MAX,
                  stop_thr: float = STOP_THR, grad_eps: float = 0.0) -> Tuple[torch.Tensor, int, float]:
    """src [n', 2], dst [n, 2] -> (cost, iterations run, final checked marginal error).

    Uniform weights a = 1/n', b = 1/n; Euclidean cost. `grad_eps` > 0 uses sqrt(sum d^2 + grad_eps) so the
    gradient is finite at coincident points (§11 allows 1e-12; the value moves by < 1e-6).
    """
    if src.ndim != 2 or src.shape[1] != 2 or dst.ndim != 2 or dst.shape[1] != 2:
        raise ValueError(f"sinkhorn: point sets must be [n, 2], got {list(src.shape)} and {list(dst.shape)}")
    if src.shape[0] == 0 or dst.shape[0] == 0:
        raise ValueError("sinkhorn: empty point set")
    if not reg > 0:
        raise ValueError(f"sinkhorn: reg must be > 0, got {reg}")
    src = src.to(torch.float64)
    dst = dst.to(torch.float64)
    diff = src[:, None, :] - dst[None, :, :]
    cost = torch.sqrt((diff * diff).sum(-1) + grad_eps)
    n_a, n_b = cost.shape
    log_a = torch.log(torch.full((n_a,), 1.0 / n_a, dtype=torch.float64))
    b = torch.full((n_b,), 1.0 / n_b, dtype=torch.float64)
    log_b = torch.log(b)
    m = -cost / reg
    f = torch.zeros(n_a, dtype=torch.float64)
    g = torch.zeros(n_b, dtype=torch.float64)
    err = float("inf")
    it = 0
    for it in range(num_iter_max):
        g = log_b - torch.logsumexp(m + f[:, None], dim=0)
        f = log_a - torch.logsumexp(m + g[None, :], dim=1)
        if it % 10 == 0:
            col = torch.exp(m + f[:, None] + g[None, :]).sum(0)
            err = float(torch.linalg.norm(col.detach() - b))
            if err < stop_thr:
                break
    plan = torch.exp(m + f[:, None] + g[None, :])
    return (cost * plan).sum(), it + 1, err


def pml_loss(pred: torch.Tensor, gt: torch.Tensor, reg: float = 0.01, num_iter_max: int = NUM_ITER_MAX,
             grad_eps: float = 1e-12) -> torch.Tensor:
    """Batch PML: mean over samples of sinkhorn_cost(pred_i, valid GT_i); GT rows padded with -1 are dropped."""
    if pred.ndim != 3 or gt.ndim != 3 or pred.shape[0] != gt.shape[0]:
        raise ValueError(f"pml_loss: expected [B, n', 2] and [B, n, 2], got {list(pred.shape)} and {list(gt.shape)}")
    losses = []
    for p, y in zip(pred, gt):
        valid = (y >= 0).all(dim=1)
        losses.append(sinkhorn_cost(p, y[valid], reg, num_iter_max, grad_eps=grad_eps)[0])
    return torch.stack(losses).mean()
