"""Shared helpers of the image-space simulator: validation, validity masks, camera rays, edges,
z-buffered scattering. Everything is numpy/OpenCV; no renderer, no torch."""

from __future__ import annotations

import dataclasses
import functools

import cv2
import numpy as np

from frameio.errors import ConfigError, FrameError

#: Relative depth jump between 4-neighbours above which a pixel pair is a depth discontinuity.
EDGE_THRESHOLD_REL = 0.05


def check_inputs(z_depth: np.ndarray, K: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Validate ``z_depth`` (HxW) and ``K`` (3x3); return float32 depth with invalid = 0 and K."""
    z = np.asarray(z_depth)
    if z.ndim != 2 or z.shape[0] < 1 or z.shape[1] < 1:
        raise FrameError(f"z_depth must be an HxW array, got shape {z.shape}")
    if not (np.issubdtype(z.dtype, np.floating) or np.issubdtype(z.dtype, np.integer)):
        raise FrameError(f"z_depth must be numeric, got dtype {z.dtype}")
    K = np.asarray(K, dtype=np.float64)
    if K.shape != (3, 3) or not np.all(np.isfinite(K)):
        raise FrameError(f"K must be a finite 3x3 matrix, got {K.tolist() if K.size <= 9 else K.shape}")
    if K[0, 0] <= 0 or K[1, 1] <= 0:
        raise FrameError(f"K must have positive focal lengths, got fx={K[0, 0]}, fy={K[1, 1]}")
    return clean_depth(z), K


def clean_depth(z_depth: np.ndarray) -> np.ndarray:
    """float32 copy of ``z_depth`` with NaN, inf and non-positive values set to 0 (= invalid)."""
    z = np.asarray(z_depth, dtype=np.float32)
    valid = np.isfinite(z) & (z > 0)
    return np.where(valid, z, np.float32(0.0)).astype(np.float32, copy=False)


def nearest_indices(n_out: int, n_in: int) -> np.ndarray:
    """Source index of each output sample for nearest resampling of n_in -> n_out (pixel centres)."""
    return np.minimum(((np.arange(n_out) + 0.5) * (n_in / n_out)).astype(np.intp), n_in - 1)


def resample_nearest(z: np.ndarray, shape: tuple[int, int]) -> np.ndarray:
    """Nearest-neighbour resampling of an HxW map to ``shape`` (h, w), pixel-centre aligned: on
    downsampling each output pixel takes the input pixel under its centre (no averaging across
    edges); on upsampling each input pixel becomes the block of output pixels centred in it."""
    if tuple(z.shape) == tuple(shape):
        return z
    rows = nearest_indices(shape[0], z.shape[0])
    cols = nearest_indices(shape[1], z.shape[1])
    return z[rows][:, cols]


def measured_indices(sparse: np.ndarray) -> np.ndarray:
    """Flat indices of the measurements (non-zero pixels) of a map.

    ``np.flatnonzero`` on a float array is ~6x slower than on the boolean ``!= 0`` mask.
    """
    return np.flatnonzero(sparse.ravel() != 0)


def image_diagonal_px(shape: tuple[int, int]) -> float:
    """Image diagonal in pixels."""
    return float(np.hypot(shape[0], shape[1]))


@dataclasses.dataclass(frozen=True)
class GroundTruth:
    """The reference depth a pipeline samples from (ground truth or a simulated sensor map)."""

    z_depth: np.ndarray
    """HxW float32 planar depth in metres, 0 = invalid (NaN/inf/<=0 already cleaned)."""
    K: np.ndarray
    """3x3 float64 intrinsics in pixels (OpenCV convention)."""

    @classmethod
    def from_depth(cls, z_depth: np.ndarray, K: np.ndarray) -> GroundTruth:
        z, K = check_inputs(z_depth, K)
        return cls(z, K)

    @functools.cached_property
    def valid(self) -> np.ndarray:
        """HxW bool, True where the depth is a measurement."""
        return self.z_depth > 0

    @functools.cached_property
    def near_far_m(self) -> tuple[float, float]:
        """(near, far) planes: min and max valid depth in metres; (0, 0) when nothing is valid."""
        if not self.valid.any():
            return 0.0, 0.0
        v = self.z_depth[self.valid]
        return float(v.min()), float(v.max())

    @functools.cached_property
    def edges(self) -> np.ndarray:
        """HxW bool depth discontinuities (both pixels of each jumping 4-neighbour pair)."""
        return depth_edges(self.z_depth)

    @property
    def shape(self) -> tuple[int, int]:
        return self.z_depth.shape  # type: ignore[return-value]


def depth_edges(z: np.ndarray, threshold_rel: float = EDGE_THRESHOLD_REL) -> np.ndarray:
    """Depth discontinuities of a cleaned depth map (0 = invalid).

    A 4-neighbour pair is a discontinuity when both are valid and their depths differ by more than
    ``threshold_rel`` of the nearer one. Both pixels of the pair are marked. Valid/invalid borders
    are not marked (no depth is known on the invalid side).
    """
    edges = np.zeros(z.shape, dtype=bool)
    for axis in (0, 1):
        a = z[:-1, :] if axis == 0 else z[:, :-1]
        b = z[1:, :] if axis == 0 else z[:, 1:]
        near = np.minimum(a, b)
        jump = (np.abs(a - b) > threshold_rel * near) & (near > 0)
        if axis == 0:
            edges[:-1, :] |= jump
            edges[1:, :] |= jump
        else:
            edges[:, :-1] |= jump
            edges[:, 1:] |= jump
    return edges


def distance_to_mask_px(mask: np.ndarray) -> np.ndarray:
    """Distance in pixels from every pixel to the nearest True pixel of ``mask`` (5x5 chamfer
    metric, within 2% of Euclidean).

    Returns +inf everywhere when ``mask`` is empty.
    """
    if not mask.any():
        return np.full(mask.shape, np.inf, dtype=np.float32)
    src = np.where(mask, 0, 255).astype(np.uint8)
    # the 5x5 chamfer mask is within 2% of the Euclidean distance and 3-4x faster than exact
    return cv2.distanceTransform(src, cv2.DIST_L2, cv2.DIST_MASK_5)


@functools.lru_cache(maxsize=4)
def _normalised_rays(h: int, w: int, k_bytes: bytes) -> tuple[np.ndarray, np.ndarray]:
    K = np.frombuffer(k_bytes, dtype=np.float64).reshape(3, 3)
    xs = ((np.arange(w, dtype=np.float64) - K[0, 2]) / K[0, 0]).astype(np.float32)
    ys = ((np.arange(h, dtype=np.float64) - K[1, 2]) / K[1, 1]).astype(np.float32)
    xs.setflags(write=False)
    ys.setflags(write=False)
    return xs, ys


def normalised_rays(shape: tuple[int, int], K: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Per-column x/z and per-row y/z of pixel centres (pinhole, no skew), float32, read-only."""
    return _normalised_rays(int(shape[0]), int(shape[1]), np.ascontiguousarray(K, np.float64).tobytes())


def scatter_min(shape: tuple[int, int], flat_index: np.ndarray, values: np.ndarray) -> np.ndarray:
    """HxW float32 map: at each flat index the smallest value scattered there (z-buffer), else 0."""
    out = np.full(shape[0] * shape[1], np.inf, dtype=np.float32)
    if flat_index.size:
        np.minimum.at(out, flat_index, values.astype(np.float32, copy=False))
    out[~np.isfinite(out)] = 0.0
    return out.reshape(shape)


def sample_range(rng: np.random.Generator, bounds: tuple[float, float]) -> float:
    """Uniform sample in [lo, hi] (returns lo when lo == hi)."""
    lo, hi = float(bounds[0]), float(bounds[1])
    return lo if hi <= lo else float(rng.uniform(lo, hi))


def drawn_range(default: tuple[float, float], lo: float | None = None, hi: float | None = None):
    """A step's field holding a (min, max) range it draws a value from per call (:func:`sample_range`),
    whose ends must lie in [lo, hi] (None = unbounded); :meth:`Step.__post_init__` checks it with
    :func:`check_bounds`, naming ``<Step>.<field>``."""
    return dataclasses.field(default=default, metadata={"bounds": (lo, hi)})


def check_drawn_ranges(config) -> None:
    """Check every :func:`drawn_range` field of a dataclass instance against its bounds (a
    :class:`ConfigError` naming ``<Class>.<field>`` and the value)."""
    for field in dataclasses.fields(config):
        if "bounds" in field.metadata:
            check_bounds(
                f"{type(config).__name__}.{field.name}",
                getattr(config, field.name),
                *field.metadata["bounds"],
            )


def check_bounds(name: str, bounds: tuple[float, float], lo: float | None = None, hi: float | None = None):
    """Validate a (min, max) range field; raises naming the field and value."""
    if len(bounds) != 2 or not all(np.isfinite(b) for b in bounds) or bounds[0] > bounds[1]:
        raise ConfigError(f"{name} must be (min, max) with min <= max, got {bounds!r}")
    if lo is not None and bounds[0] < lo:
        raise ConfigError(f"{name} must be >= {lo}, got {bounds!r}")
    if hi is not None and bounds[1] > hi:
        raise ConfigError(f"{name} must be <= {hi}, got {bounds!r}")
