"""`dtof sparsify`: reproducible sparse inputs (protocols and simulator presets) from a frame
folder or a depth file.

:func:`sparsify_file` is what the command runs: :func:`load_depth_input`, :func:`sparsify`,
:func:`save_sparse`. The arguments are parsed in ``dtof/sparsify.py``.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

from frameio import (
    FrameError,
    camera_path,
    guess_depth_format,
    load_frame,
    pinhole_K,
    read_camera,
    read_depth_file,
    save_npy,
    save_npz,
)
from frameio.camera import refuse_distorted
from frameio.errors import ConfigError

DEFAULT_HFOV_DEG = 60.0
"""Horizontal field of view assumed for a bare depth file without --K (degrees)."""


def intrinsics_from_fov(width: int, height: int, hfov_deg: float = DEFAULT_HFOV_DEG) -> np.ndarray:
    """Pinhole K (square pixels, principal point at the image centre) for a horizontal FoV."""
    return pinhole_K(width, height, hfov_deg)


def load_depth_input(
    path: str | Path, depth_scale: float | None = None, K: np.ndarray | None = None
) -> tuple[np.ndarray, np.ndarray, str]:
    """Read a depth map and its intrinsics; returns (z_depth HxW float32 metres, K, description).

    ``path`` is a frame folder (``z_depth.exr`` + ``camera.json``), an EXR (single channel,
    metres), a 16-bit PNG (``depth_scale`` metres per unit, required: a bare PNG's unit is
    ambiguous), a ``.npy`` (HxW, metres) or a sensor ``.npz`` (key ``depth``). K: ``K`` if given,
    else the frame's ``camera.json`` (also for an npz inside ``<frame>/dtof/``), else a 60-degree
    horizontal field of view. Errors name the file.
    """
    path = Path(path)
    if path.is_dir():
        if K is not None:
            raise FrameError(f"{path}: a frame folder carries its intrinsics in camera.json; drop --K")
        frame = load_frame(path, fields=("z_depth",))
        return frame.z_depth, frame.K, f"frame {path}"
    if not path.is_file():
        raise FrameError(f"{path}: no such file or frame folder")
    fmt = guess_depth_format(path)
    if not fmt:
        raise FrameError(f"{path}: unsupported depth file type {path.suffix!r} (use .exr, .png, .npy, .npz)")
    if fmt == "png16" and depth_scale is None:
        raise FrameError(f"{path}: a 16-bit PNG needs --depth-scale (metres per unit, e.g. 0.001 for mm)")
    if depth_scale is not None and not depth_scale > 0:
        raise FrameError(f"{path}: --depth-scale must be > 0, got {depth_scale}")
    z = read_depth_file(path, fmt, depth_scale, require_valid=False)
    h, w = z.shape
    if K is not None:
        return z, K, f"{path} (K from --K)"
    camera_json = camera_path(path.parent.parent)
    if fmt == "npz" and path.parent.name == "dtof" and camera_json.is_file():
        camera = read_camera(camera_json)
        refuse_distorted(camera, camera_json.parent, "dtof sparsify (pinhole K only)")
        return z, camera.K, f"{path} (K from {camera_json})"
    return z, intrinsics_from_fov(w, h), f"{path} (K from a {DEFAULT_HFOV_DEG:g} deg horizontal FoV)"


def sparsify(z_depth: np.ndarray, K: np.ndarray, pattern: str, seed: int) -> np.ndarray:
    """Sparse map of ``pattern`` (a protocol of :mod:`sensors.protocols` or a pipeline preset of
    :mod:`sensors.imagespace`), deterministic in ``seed``. HxW float32 metres, 0 = none."""
    from sensors.imagespace import PIPELINE_PRESETS, get_pipeline
    from sensors.protocols import make_protocol_input, parse_protocol, protocol_rng

    if pattern in PIPELINE_PRESETS:
        return get_pipeline(pattern)(z_depth, K, protocol_rng(pattern, seed))
    try:
        parse_protocol(pattern)
    except ValueError:
        raise ConfigError(
            f"unknown pattern {pattern!r}; choose random500, spatial, degradation, holes, "
            f"sweep:N or a preset ({', '.join(PIPELINE_PRESETS)})"
        ) from None
    return make_protocol_input(pattern, z_depth, K, seed)


def save_sparse(path: str | Path, sparse: np.ndarray) -> Path:
    """Write the sparse map atomically: ``.npy`` (HxW float32 metres, 0 = none) or ``.npz``
    (keys ``depth`` and ``confidence`` = 1 where measured, the sensor-output layout)."""
    path = Path(path)
    if path.suffix == ".npz":
        return save_npz(path, depth=sparse, confidence=(sparse > 0).astype(np.float32))
    if path.suffix != ".npy":
        raise FrameError(f"{path}: output must end in .npy or .npz")
    return save_npy(path, sparse.astype(np.float32))


@dataclass(frozen=True)
class SparsifyReport:
    """What :func:`sparsify_file` wrote."""

    path: Path
    """The written ``.npy``/``.npz``."""
    source: str
    """Where the depth and K came from (for the log)."""
    shape: tuple[int, int]
    """(H, W) of the map."""
    n_measurements: int
    """Pixels with a measurement (> 0)."""
    n_valid_gt: int
    """Finite, positive ground-truth pixels."""
    range_m: tuple[float, float] | None
    """Smallest and largest measurement, metres (None without any)."""


def sparsify_file(
    input_path: str | Path,
    pattern: str,
    out: str | Path,
    seed: int = 0,
    depth_scale: float | None = None,
    K: np.ndarray | None = None,
) -> SparsifyReport:
    """``dtof sparsify``: :func:`load_depth_input` -> :func:`sparsify` -> :func:`save_sparse`."""
    z, K, source = load_depth_input(input_path, depth_scale, K)
    sparse = sparsify(z, K, pattern, seed)
    path = save_sparse(out, sparse)
    vals = sparse[sparse > 0]
    return SparsifyReport(
        path=path,
        source=source,
        shape=(int(sparse.shape[0]), int(sparse.shape[1])),
        n_measurements=int(vals.size),
        n_valid_gt=int(np.count_nonzero(np.isfinite(z) & (z > 0))),
        range_m=(float(vals.min()), float(vals.max())) if vals.size else None,
    )
