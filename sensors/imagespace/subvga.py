"""Sub-VGA flash dToF: a low-resolution dense map with soft, eroded/dilated edges (paper 3.5).

Order, as in the paper: nearest-neighbour downsampling (no averaging across edges, so thin
structures survive as whole pixels), then erosion/dilation of the depth boundaries with a radius
that varies smoothly per pixel, taken from Perlin noise at the resolution of the map being
degraded (the low-resolution sensor image). Called alone or as a pipeline the result is
returned nearest-upsampled to HxW; inside a pipeline the following augmentations act on the
sensor-resolution map.
"""

from __future__ import annotations

import dataclasses

import numpy as np

from sensors.imagespace._common import depth_edges, drawn_range, resample_nearest, sample_range
from sensors.imagespace.morphology import morph_boundaries
from sensors.imagespace.perlin import perlin_noise
from sensors.imagespace.steps import Step


def downsample_nearest(z: np.ndarray, shape: tuple[int, int]) -> np.ndarray:
    """Nearest-neighbour downsampling of an HxW map to ``shape`` (h, w) (keeps thin structures)."""
    return resample_nearest(z, shape)


def upsample_nearest(low: np.ndarray, shape: tuple[int, int]) -> np.ndarray:
    """Nearest-neighbour upsampling of an h x w map to ``shape`` (H, W): each low-res pixel
    becomes the block of full-res pixels whose centres fall in it."""
    return resample_nearest(low, shape)


@dataclasses.dataclass(frozen=True)
class SubVGA(Step):
    """Sub-VGA flash sensor (ARKit-like 256x192, 320x240, 160x120 ... SPAD arrays)."""

    width_px: tuple[int, int] = drawn_range((80, 320), lo=1)
    """Range of the sensor's width in pixels (height follows the input aspect ratio); the width
    is never more than the input's."""
    max_radius_px: tuple[int, int] = drawn_range((1, 3), lo=0)
    """Range of the largest erosion/dilation radius, in sensor (low-res) pixels."""
    cell_frac: tuple[float, float] = drawn_range((0.15, 0.5), lo=1e-3)
    """Range of the Perlin lattice spacing as a fraction of the sensor width (feature size of
    the radius field)."""
    octaves: int = 2
    """Perlin octaves of the radius field."""

    def sensor_shape(self, shape: tuple[int, int], rng: np.random.Generator) -> tuple[int, int]:
        """Sample the low-res (h, w) for an input of ``shape``."""
        h, w = shape
        w_lo = int(rng.integers(self.width_px[0], self.width_px[1] + 1))
        w_lo = max(1, min(w_lo, w))
        h_lo = max(1, min(h, int(round(h * w_lo / w))))
        return h_lo, w_lo

    def radius_field(self, shape: tuple[int, int], rng: np.random.Generator) -> np.ndarray:
        """Continuous signed radius field (pixels of ``shape``), |r| <= max radius; Perlin-smooth."""
        r_max = int(rng.integers(self.max_radius_px[0], self.max_radius_px[1] + 1))
        cell = max(2.0, sample_range(rng, self.cell_frac) * shape[1])
        # |noise| <= 1, so rint() of the field never exceeds r_max
        return perlin_noise(shape, cell, rng, octaves=self.octaves) * np.float32(r_max + 0.499)

    def degrade(self, low: np.ndarray, rng: np.random.Generator) -> np.ndarray:
        """Erode/dilate the boundaries of a low-res map with a fresh Perlin radius field."""
        radius = np.rint(self.radius_field(low.shape, rng)).astype(np.int32)
        return morph_boundaries(low, radius, depth_edges(low))

    def apply(self, sparse, gt, rng):
        # Returns the sensor-resolution map: the steps after it in a pipeline then act per sensor
        # pixel (one noise draw, outlier or hole decision per SPAD pixel, as on the device), and
        # the pipeline (or ``__call__``) returns it nearest-upsampled to HxW.
        low_shape = self.sensor_shape(sparse.shape, rng)
        return self.degrade(downsample_nearest(sparse, low_shape), rng)
