"""Depth inpainting masks (paper 3.5): random squares, edge-aligned regions and Perlin-noise
irregular masks. A mask is HxW bool, True = removed; the steps zero the masked measurements."""

from __future__ import annotations

import dataclasses

import numpy as np

from frameio.errors import ConfigError
from sensors.imagespace._common import (
    depth_edges,
    distance_to_mask_px,
    drawn_range,
    image_diagonal_px,
    sample_range,
)
from sensors.imagespace.perlin import perlin_noise
from sensors.imagespace.steps import Step


def square_mask(
    shape: tuple[int, int],
    coverage: float,
    rng: np.random.Generator,
    side_frac: tuple[float, float] = (0.05, 0.25),
) -> np.ndarray:
    """Union of random axis-aligned squares covering ``coverage`` (0..1) of the image.

    Square sides are drawn in ``side_frac`` of min(H, W); the last squares are shrunk so the
    union never exceeds the target, and the result is within one pixel (or 0.1%) of it.
    """
    if not 0.0 <= coverage <= 1.0:
        raise ConfigError(f"coverage must be in [0, 1], got {coverage}")
    h, w = shape
    mask = np.zeros(shape, dtype=bool)
    target = coverage * h * w
    covered = 0
    for _ in range(100_000):
        remaining = target - covered
        if remaining < max(1.0, 1e-3 * target):
            break
        side = int(round(sample_range(rng, side_frac) * min(h, w)))
        side = max(1, min(side, h, w, int(np.sqrt(remaining))))
        r = int(rng.integers(0, h - side + 1))
        c = int(rng.integers(0, w - side + 1))
        patch = mask[r : r + side, c : c + side]
        covered += side * side - int(np.count_nonzero(patch))
        patch[...] = True
    return mask


def perlin_mask(
    shape: tuple[int, int],
    coverage: float,
    rng: np.random.Generator,
    cell_frac: float = 0.2,
    octaves: int = 3,
) -> np.ndarray:
    """Irregular blobs: fractal Perlin noise above the quantile that leaves ``coverage`` masked.

    The quantile is taken on a 2x2-strided copy (the field is smooth over many pixels), so the
    coverage is exact to about 0.2%.
    """
    if not 0.0 <= coverage <= 1.0:
        raise ConfigError(f"coverage must be in [0, 1], got {coverage}")
    if coverage == 0.0:
        return np.zeros(shape, dtype=bool)
    if coverage == 1.0:
        return np.ones(shape, dtype=bool)
    field = perlin_noise(shape, max(2.0, cell_frac * max(shape)), rng, octaves=octaves)
    sub = field[::2, ::2] if field.size > 100_000 else field
    flat = sub.ravel()
    k = min(flat.size - 1, max(0, int(round((1.0 - coverage) * flat.size))))
    threshold = np.partition(flat, k)[k]
    return field >= threshold


def edge_mask(
    edges: np.ndarray, max_width_px: float, rng: np.random.Generator, cell_frac: float = 0.1
) -> np.ndarray:
    """Regions along depth edges: pixels within a Perlin-varying width (0..max_width_px) of an
    edge, so stretches of the boundaries lose depth and others keep it (low returns at grazing
    silhouettes, mixed pixels)."""
    if not edges.any() or max_width_px <= 0:
        return np.zeros(edges.shape, dtype=bool)
    dist = distance_to_mask_px(edges)
    gate = perlin_noise(edges.shape, max(2.0, cell_frac * max(edges.shape)), rng, octaves=2)
    width = np.float32(2.0 * max_width_px) * np.maximum(gate, np.float32(0.0))
    return dist <= np.minimum(width, np.float32(max_width_px))


def _remove(sparse: np.ndarray, mask: np.ndarray) -> np.ndarray:
    sparse[mask] = 0.0
    return sparse


@dataclasses.dataclass(frozen=True)
class SquareHoles(Step):
    """Remove random squares covering a drawn fraction of the image."""

    coverage: tuple[float, float] = drawn_range((0.05, 0.25), lo=0.0, hi=1.0)
    """Range of the masked fraction of the image, 0..1."""
    side_frac: tuple[float, float] = drawn_range((0.05, 0.25), lo=1e-6, hi=1.0)
    """Range of square sides as a fraction of min(H, W)."""

    def mask(self, shape, rng):
        return square_mask(shape, sample_range(rng, self.coverage), rng, self.side_frac)

    def apply(self, sparse, gt, rng):
        return _remove(sparse, self.mask(sparse.shape, rng))


@dataclasses.dataclass(frozen=True)
class PerlinHoles(Step):
    """Remove irregular Perlin-noise blobs covering a drawn fraction of the image."""

    coverage: tuple[float, float] = drawn_range((0.05, 0.3), lo=0.0, hi=1.0)
    """Range of the masked fraction of the image, 0..1."""
    cell_frac: tuple[float, float] = drawn_range((0.1, 0.3), lo=1e-4)
    """Range of the blob scale (Perlin lattice spacing) as a fraction of max(H, W)."""

    def mask(self, shape, rng):
        return perlin_mask(shape, sample_range(rng, self.coverage), rng, sample_range(rng, self.cell_frac))

    def apply(self, sparse, gt, rng):
        return _remove(sparse, self.mask(sparse.shape, rng))


@dataclasses.dataclass(frozen=True)
class EdgeHoles(Step):
    """Remove regions aligned with the ground truth's depth edges."""

    max_width_frac_diag: tuple[float, float] = drawn_range((0.005, 0.02), lo=0.0, hi=1.0)
    """Range of the largest band width as a fraction of the image diagonal."""

    def apply(self, sparse, gt, rng):
        width = sample_range(rng, self.max_width_frac_diag) * image_diagonal_px(sparse.shape)
        # at a sensor's lower resolution the map is dense: use its own discontinuities
        edges = gt.edges if sparse.shape == gt.shape else depth_edges(sparse)
        return _remove(sparse, edge_mask(edges, width, rng))
