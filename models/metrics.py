"""§10.4 metrics: per-sample IoU (empty union = 1), mIoU = mean of IoUs, P@k with strictly greater."""
from __future__ import annotations

from typing import Iterable, Sequence

import numpy as np


def iou(pred_mask, gt_mask) -> float:
    a = np.asarray(pred_mask, dtype=bool)
    b = np.asarray(gt_mask, dtype=bool)
    if a.shape != b.shape:
        raise ValueError(f"iou: mask shapes differ: {list(a.shape)} vs {list(b.shape)}")
    union = np.count_nonzero(a | b)
    if union == 0:
        return 1.0
    return np.count_nonzero(a & b) / union


def miou(ious: Sequence[float]) -> float:
    """Mean of per-sample IoUs (not a cumulative IoU)."""
    ious = list(ious)
    if not ious:
        raise ValueError("miou: no samples")
    return float(np.mean(ious))


def precision_at(ious: Iterable[float], k: float) -> float:
    """P@k = #{i : IoU_i > k} / N_s, strictly greater as in the paper's 'exceeded'."""
    ious = np.asarray(list(ious), dtype=np.float64)
    if ious.size == 0:
        raise ValueError("precision_at: no samples")
    return float(np.count_nonzero(ious > k)) / ious.size
