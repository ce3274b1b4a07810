"""Noise augmentations of paper 3.5: Gaussian noise proportional to depth, random spatial jitter,
0.2-1.0% outliers uniform between the ground truth's near and far planes."""

from __future__ import annotations

import dataclasses
import functools

import cv2
import numpy as np

from frameio.errors import ConfigError
from sensors.imagespace._common import drawn_range, image_diagonal_px, measured_indices, sample_range
from sensors.imagespace.perlin import perlin_noise
from sensors.imagespace.steps import Step


@dataclasses.dataclass(frozen=True)
class GaussianNoise(Step):
    """Multiplicative Gaussian depth noise: z' = z (1 + sigma n), n ~ N(0, 1) per measurement."""

    sigma_rel: tuple[float, float] = drawn_range((0.0, 0.02), lo=0.0, hi=1.0)
    """Range of sigma (fraction of the depth) drawn per sample."""

    def apply(self, sparse, gt, rng):
        sigma = sample_range(rng, self.sigma_rel)
        idx = measured_indices(sparse)
        if idx.size == 0 or sigma == 0:
            return sparse
        flat = sparse.reshape(-1)
        noisy = flat[idx] * (1.0 + np.float32(sigma) * rng.standard_normal(idx.size, dtype=np.float32))
        # A measurement is a positive distance; a (>= 1/sigma-sigma) draw below zero is dropped.
        flat[idx] = np.where(noisy > 0, noisy, np.float32(0.0))
        return sparse


@functools.lru_cache(maxsize=16)
def disk_offsets(radius_px: float) -> tuple[np.ndarray, np.ndarray]:
    """Integer offsets (dy, dx) with dy^2 + dx^2 <= radius^2 (radius in pixels), read-only."""
    r = int(np.floor(radius_px))
    dy, dx = np.mgrid[-r : r + 1, -r : r + 1]
    inside = dy * dy + dx * dx <= radius_px * radius_px
    dy, dx = dy[inside].astype(np.intp), dx[inside].astype(np.intp)
    dy.setflags(write=False)
    dx.setflags(write=False)
    return dy, dx


def jitter_points(
    sparse: np.ndarray, max_radius_px: float, rng: np.random.Generator, retries: int = 8
) -> np.ndarray:
    """Move every measurement of ``sparse`` by a random integer offset of length <= max_radius_px
    (uniform over the pixels of the disk), keeping its depth value.

    A measurement whose target falls outside the image, or on a pixel already taken, draws a
    new offset (up to ``retries`` times); what still collides after that keeps the nearest depth
    (z-buffer), and what still leaves the image is dropped. For sparse inputs the point count is
    therefore preserved; every moved point is within the bound.
    """
    h, w = sparse.shape
    flat = sparse.reshape(-1)
    idx = measured_indices(flat)
    if idx.size == 0 or max_radius_px < 1.0:
        return sparse.copy()
    if idx.size > 0.05 * h * w:
        retries = 0  # dense input: collisions are the rule, resolve them by z-buffer only
    dy_all, dx_all = disk_offsets(float(max_radius_px))
    rows, cols = np.divmod(idx, w)
    values = flat[idx]
    target = np.full(idx.size, -1, dtype=np.intp)
    pending = np.arange(idx.size)
    taken = np.zeros(h * w, dtype=bool)
    for attempt in range(retries + 1):
        pick = rng.integers(0, dy_all.size, size=pending.size)
        r = rows[pending] + dy_all[pick]
        c = cols[pending] + dx_all[pick]
        inside = (r >= 0) & (r < h) & (c >= 0) & (c < w)
        t = np.where(inside, r * w + c, -1)
        last = attempt == retries
        if not last:
            # accept targets that are inside, free, and not claimed twice in this round
            cand = np.flatnonzero(inside)
            tt = t[cand]
            order = np.argsort(tt, kind="stable")
            tt_sorted = tt[order]
            unique_first = np.ones(tt_sorted.size, dtype=bool)
            unique_first[1:] = tt_sorted[1:] != tt_sorted[:-1]
            winners = cand[order[unique_first]]
            winners = winners[~taken[t[winners]]]
            target[pending[winners]] = t[winners]
            taken[t[winners]] = True
            done = np.zeros(pending.size, dtype=bool)
            done[winners] = True
            pending = pending[~done]
        else:
            target[pending[inside]] = t[inside]
        if pending.size == 0:
            break
    ok = target >= 0
    out = np.full(h * w, np.inf, dtype=np.float32)
    np.minimum.at(out, target[ok], values[ok])
    out[~np.isfinite(out)] = 0.0
    return out.reshape(h, w)


@dataclasses.dataclass(frozen=True)
class SpatialJitter(Step):
    """Random spatial jitter (misregistration, vibration, motion): each measurement moves by up
    to a bound drawn per sample as a fraction of the image diagonal (see :func:`jitter_points`;
    dense maps get :func:`warp_smooth`)."""

    max_radius_frac_diag: tuple[float, float] = drawn_range((0.0, 0.005), lo=0.0, hi=1.0)
    """Range of the jitter bound as a fraction of the image diagonal (0.005 = 4 px at 640x480)."""
    dense_fraction: float = 0.05
    """Maps with more measurements than this fraction of the pixels (sub-VGA, dense sensor maps)
    are warped by a smooth random displacement field instead, so they stay dense."""

    def __post_init__(self):
        super().__post_init__()
        if not 0.0 <= self.dense_fraction <= 1.0:
            raise ConfigError(f"SpatialJitter.dense_fraction must be in [0, 1], got {self.dense_fraction}")

    def apply(self, sparse, gt, rng):
        radius = sample_range(rng, self.max_radius_frac_diag) * image_diagonal_px(sparse.shape)
        if np.count_nonzero(sparse != 0) > self.dense_fraction * sparse.size:
            return warp_smooth(sparse, radius, rng)
        return jitter_points(sparse, radius, rng)


def warp_smooth(
    sparse: np.ndarray, max_radius_px: float, rng: np.random.Generator, cell_frac: float = 0.25
) -> np.ndarray:
    """Backward-warp ``sparse`` (nearest) by a Perlin displacement field of length <= max_radius_px.

    ``out(p) = sparse(p - d(p))`` with d smooth (lattice spacing ``cell_frac`` of the width), so
    regions drift coherently, as under calibration error or vibration, and dense maps stay dense.
    """
    if max_radius_px < 0.5:
        return sparse.copy()
    h, w = sparse.shape
    cell = max(2.0, cell_frac * w)
    dx = perlin_noise((h, w), cell, rng)
    dy = perlin_noise((h, w), cell, rng)
    norm = np.sqrt(dx * dx + dy * dy)
    scale = np.float32(max_radius_px) / np.maximum(norm, np.float32(1.0))  # |d| <= max_radius_px
    map_x = np.arange(w, dtype=np.float32)[None, :] - dx * scale
    map_y = np.arange(h, dtype=np.float32)[:, None] - dy * scale
    return cv2.remap(
        sparse, map_x, map_y, interpolation=cv2.INTER_NEAREST, borderMode=cv2.BORDER_CONSTANT, borderValue=0.0
    )


def inject_outliers(
    sparse: np.ndarray, fraction: float, near_m: float, far_m: float, rng: np.random.Generator
) -> np.ndarray:
    """Replace round(fraction * n) of the n measurements (chosen uniformly) by depths uniform in
    [near_m, far_m]. In place; returns ``sparse``."""
    flat = sparse.reshape(-1)
    idx = measured_indices(flat)
    n_out = int(round(fraction * idx.size))
    if n_out == 0 or not far_m > 0:
        return sparse
    chosen = idx[rng.choice(idx.size, size=n_out, replace=False)]
    flat[chosen] = rng.uniform(near_m, far_m, size=n_out).astype(np.float32)
    return sparse


@dataclasses.dataclass(frozen=True)
class Outliers(Step):
    """Outliers (multipath, specular and transparent surfaces): a fraction of the measurements
    get a depth uniform between the ground truth's near and far planes."""

    fraction: tuple[float, float] = drawn_range((0.002, 0.01), lo=0.0, hi=1.0)
    """Range of the outlier fraction of the measurements (paper: 0.2-1.0%)."""

    def apply(self, sparse, gt, rng):
        near, far = gt.near_far_m
        return inject_outliers(sparse, sample_range(rng, self.fraction), near, far, rng)
