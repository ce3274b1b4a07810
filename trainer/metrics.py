"""Depth-completion metrics, exactly as the paper defines them (section 4.2).

All functions take metric z-depth maps (metres) and a validity mask of the ground truth. Pixels
where the ground truth is not valid (mask False, z <= 0, NaN or inf) are ignored; a prediction that
is not finite or not positive at a valid ground-truth pixel counts as an error (it is clamped to a
tiny positive value, so it fails every threshold and contributes its full relative error).

Per frame:
    Rel      = mean_i |d_pred_i - d_i| / d_i
    delta_t  = mean_i [ max(d_pred_i / d_i, d_i / d_pred_i) < t ]   for t = 1.025 (paper) and 1.25
    RMSE     = sqrt(mean_i (d_pred_i - d_i)^2)                       (metres)
    MAE      = mean_i |d_pred_i - d_i|                                (metres)
A dataset's figure is the mean of its frames' figures (each frame weighs the same, as in the
benchmarks the paper evaluates on).
"""

from __future__ import annotations

import math
from collections.abc import Iterable, Mapping

import numpy as np

METRIC_NAMES: tuple[str, ...] = ("rel", "delta_1025", "delta_125", "rmse_m", "mae_m")
"""Keys of :func:`depth_metrics`: Rel (fraction), delta < 1.025 and < 1.25 (fractions 0..1),
RMSE and MAE (metres)."""

_TINY_M = 1e-6


def valid_gt_mask(gt_z_m: np.ndarray, mask: np.ndarray | None = None) -> np.ndarray:
    """Boolean HxW: ground truth usable for scoring (finite, > 0, and inside ``mask`` if given)."""
    gt = np.asarray(gt_z_m, dtype=np.float64)
    valid = np.isfinite(gt) & (gt > 0)
    if mask is not None:
        mask = np.asarray(mask)
        if mask.shape != gt.shape:
            raise ValueError(f"mask shape {mask.shape} does not match ground truth shape {gt.shape}")
        valid &= mask.astype(bool)
    return valid


def depth_metrics(
    pred_z_m: np.ndarray, gt_z_m: np.ndarray, mask: np.ndarray | None = None
) -> dict[str, float]:
    """Metrics of one frame (see module docstring). Returns NaN for every metric when no pixel is valid.

    pred_z_m, gt_z_m: HxW metres; mask: optional HxW bool (True = score this pixel).
    """
    pred = np.asarray(pred_z_m, dtype=np.float64)
    gt = np.asarray(gt_z_m, dtype=np.float64)
    if pred.shape != gt.shape:
        raise ValueError(f"prediction shape {pred.shape} does not match ground truth shape {gt.shape}")
    valid = valid_gt_mask(gt, mask)
    n = int(valid.sum())
    if n == 0:
        return {k: math.nan for k in METRIC_NAMES} | {"n_pixels": 0}
    d = gt[valid]
    p = pred[valid]
    p = np.where(np.isfinite(p) & (p > 0), p, _TINY_M)
    abs_err = np.abs(p - d)
    ratio = np.maximum(p / d, d / p)
    return {
        "rel": float(np.mean(abs_err / d)),
        "delta_1025": float(np.mean(ratio < 1.025)),
        "delta_125": float(np.mean(ratio < 1.25)),
        "rmse_m": float(np.sqrt(np.mean(abs_err**2))),
        "mae_m": float(np.mean(abs_err)),
        "n_pixels": n,
    }


def mean_metrics(per_frame: Iterable[Mapping[str, float]]) -> dict[str, float]:
    """Mean over frames of each metric (frames with no valid pixel are skipped); adds ``n_frames``."""
    rows = [r for r in per_frame if r.get("n_pixels", 1) and not math.isnan(r.get("rel", math.nan))]
    out: dict[str, float] = {"n_frames": len(rows)}
    for key in METRIC_NAMES:
        out[key] = float(np.mean([r[key] for r in rows])) if rows else math.nan
    return out
