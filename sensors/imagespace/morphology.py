"""Erosion and dilation of depth boundaries with a per-pixel radius (sub-VGA edges, the
`degradation` protocol).

Vocabulary, in depth values: a positive radius applies a grey *erosion* (min filter), so the
nearer surface grows over the farther one; a negative radius applies a grey *dilation* (max
filter), so the farther surface grows. Only pixels within |radius| of a depth discontinuity
change, so smooth and slanted surfaces are left exactly as they were. Invalid pixels (0) never
feed the filters and stay invalid.
"""

from __future__ import annotations

import dataclasses

import cv2
import numpy as np

from sensors.imagespace._common import depth_edges, distance_to_mask_px, image_diagonal_px
from sensors.imagespace.perlin import perlin_noise
from sensors.imagespace.steps import Step


def disk_kernel(radius_px: int) -> np.ndarray:
    """uint8 disk structuring element of the given radius (pixels, >= 1)."""
    r = int(radius_px)
    yy, xx = np.mgrid[-r : r + 1, -r : r + 1]
    return ((xx * xx + yy * yy) <= r * r + r).astype(np.uint8)  # +r: the usual rasterised disk


def morph_boundaries(z: np.ndarray, radius_px: np.ndarray, edges: np.ndarray | None = None) -> np.ndarray:
    """Per-pixel erosion/dilation of the depth boundaries of ``z`` (HxW float32, 0 = invalid).

    ``radius_px`` is an HxW integer field (pixels): > 0 erodes (near grows), < 0 dilates (far
    grows), 0 keeps. ``edges`` (HxW bool) defaults to :func:`depth_edges` of ``z``. Returns a new map.
    """
    if radius_px.shape != z.shape:
        raise ValueError(f"radius field shape {radius_px.shape} != depth shape {z.shape}")
    out = z.copy()
    valid = z > 0
    if edges is None:
        edges = depth_edges(z)
    if not edges.any():
        return out
    r_abs = np.abs(radius_px).astype(np.int32)
    active = valid & (r_abs > 0) & (distance_to_mask_px(edges) <= r_abs)
    if not active.any():
        return out
    for_min = None
    for r in np.unique(r_abs[active]):
        kernel = disk_kernel(int(r))
        sel = active & (r_abs == r)
        ero = sel & (radius_px > 0)
        dil = sel & (radius_px < 0)
        if ero.any():
            if for_min is None:
                for_min = np.where(valid, z, np.float32(np.inf))
            out[ero] = cv2.erode(for_min, kernel, borderType=cv2.BORDER_REPLICATE)[ero]
        if dil.any():
            out[dil] = cv2.dilate(z, kernel, borderType=cv2.BORDER_REPLICATE)[dil]
    return out


@dataclasses.dataclass(frozen=True)
class BoundaryDegradation(Step):
    """Precision degradation (evaluation protocol `degradation`): the depth boundaries are
    eroded or dilated by a fixed thickness, erosion and dilation alternating over the image in
    Perlin-noise regions."""

    thickness_frac_diag: float = 0.01
    """Erosion/dilation thickness as a fraction of the image diagonal (protocol: 1%)."""
    cell_frac: float = 0.25
    """Size of the erosion vs dilation regions (Perlin lattice) as a fraction of the width."""

    def radius_field(self, shape: tuple[int, int], rng: np.random.Generator) -> np.ndarray:
        """Signed integer radius field: +-round(thickness) pixels."""
        thickness = max(1, int(round(self.thickness_frac_diag * image_diagonal_px(shape))))
        sign = perlin_noise(shape, max(2.0, self.cell_frac * shape[1]), rng) >= 0
        return np.where(sign, thickness, -thickness).astype(np.int32)

    def apply(self, sparse, gt, rng):
        return morph_boundaries(sparse, self.radius_field(sparse.shape, rng), depth_edges(sparse))
