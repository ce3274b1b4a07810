"""``camera.json``: the frame's camera (OpenCV axes: x right, y down, z forward): K, size, pose and
an optional OpenCV lens ``distortion`` (:mod:`frameio.lens`; absent = pinhole)."""

from __future__ import annotations

import dataclasses
import os
from pathlib import Path

import numpy as np

from frameio.atomic import read_json, write_json
from frameio.errors import FrameError
from frameio.layout import CAMERA
from frameio.lens import COEFF_NAMES, COEFF_RANGE, as_coeffs, fold_problem, is_distorted


@dataclasses.dataclass
class Camera:
    """The typed content of ``camera.json``; keys beyond the four below are kept in ``extra``."""

    K: np.ndarray
    """3x3 float64 intrinsics in pixels; pixel (u, v) = (column, row) has its centre at integer u, v."""
    width: int
    """Image width in pixels, >= 1."""
    height: int
    """Image height in pixels, >= 1."""
    world_from_camera: np.ndarray
    """4x4 float64 rigid transform from OpenCV camera coordinates to world coordinates, metres."""
    extra: dict = dataclasses.field(default_factory=dict)
    """Everything else the writer recorded (``hfov_deg``, ``clip_start_m``, ``versions``, ...)."""

    @property
    def distortion(self) -> np.ndarray:
        """(5,) float64 OpenCV ``k1, k2, p1, p2, k3`` (:mod:`frameio.lens`); zeros when the file has
        no ``distortion`` key (every camera.json written before lens distortion existed)."""
        return as_coeffs(self.extra.get("distortion"))

    @property
    def is_distorted(self) -> bool:
        return is_distorted(self.distortion)

    def to_dict(self) -> dict:
        """Plain JSON data (lists, not arrays)."""
        return {
            "K": np.asarray(self.K, dtype=np.float64).tolist(),
            "width": int(self.width),
            "height": int(self.height),
            "world_from_camera": np.asarray(self.world_from_camera, dtype=np.float64).tolist(),
            **self.extra,
        }

    def as_dict(self) -> dict:
        """Every key, with ``K`` and ``world_from_camera`` as arrays (what the readers used to return)."""
        return {
            **self.extra,
            "K": self.K,
            "width": self.width,
            "height": self.height,
            "world_from_camera": self.world_from_camera,
        }


def camera_from_dict(
    data: dict, source: str | os.PathLike = CAMERA, required_extra: tuple[str, ...] = ()
) -> Camera:
    """Validate a ``camera.json`` object; errors name ``source`` and the key."""
    for key in ("K", "width", "height", "world_from_camera", *required_extra):
        if key not in data:
            raise FrameError(f"{source}: missing key '{key}'")
    K = _matrix(data, "K", (3, 3), source)
    M = _matrix(data, "world_from_camera", (4, 4), source)
    if K[0, 0] <= 0 or K[1, 1] <= 0:
        raise FrameError(
            f"{source}: key 'K' needs positive focal lengths K[0][0], K[1][1], found {K[0, 0]:g}, {K[1, 1]:g}"
        )
    for key in ("width", "height"):
        value = data[key]
        if isinstance(value, bool) or not isinstance(value, int) or value <= 0:
            raise FrameError(f"{source}: key '{key}' must be a positive integer, got {value!r}")
    if "distortion" in data:
        _check_distortion(data["distortion"], K, data["width"], data["height"], source)
    extra = {k: v for k, v in data.items() if k not in ("K", "width", "height", "world_from_camera")}
    return Camera(K=K, width=data["width"], height=data["height"], world_from_camera=M, extra=extra)


def _matrix(data: dict, key: str, shape: tuple[int, int], source) -> np.ndarray:
    """``data[key]`` as a finite float64 matrix of ``shape``; errors name the key and what was found."""
    rows = "x".join(map(str, shape))
    try:
        a = np.asarray(data[key], dtype=np.float64)
    except (TypeError, ValueError):
        found = repr(data[key])
        found = found if len(found) <= 60 else found[:57] + "..."
        raise FrameError(f"{source}: key '{key}' must be a {rows} matrix of numbers, found {found}") from None
    if a.shape != shape:
        raise FrameError(f"{source}: key '{key}' must be {rows}, found shape {a.shape}")
    if not np.isfinite(a).all():
        raise FrameError(
            f"{source}: key '{key}' must hold finite numbers, found {int((~np.isfinite(a)).sum())} NaN/inf"
        )
    return a


def _check_distortion(value, K: np.ndarray, width: int, height: int, source) -> None:
    """``distortion`` = ``{"k1": .., "k2": .., "p1": .., "p2": .., "k3": ..}``, finite, within
    :data:`frameio.lens.COEFF_RANGE` (the bounds of ``spec.json``), not folding."""
    if not isinstance(value, dict) or set(value) != set(COEFF_NAMES):
        raise FrameError(f"{source}: key 'distortion' must be an object with keys {', '.join(COEFF_NAMES)}")
    for name in COEFF_NAMES:
        x = value[name]
        if isinstance(x, bool) or not isinstance(x, int | float) or not np.isfinite(x):
            raise FrameError(f"{source}: key 'distortion.{name}' must be a finite number, got {x!r}")
        lo, hi = COEFF_RANGE
        if not lo <= x <= hi:
            raise FrameError(
                f"{source}: key 'distortion.{name}': expected a number in {lo:g}..{hi:g} (as spec.json), "
                f"found {x!r}"
            )
    problem = fold_problem(as_coeffs(value), K, width, height)
    if problem:
        raise FrameError(f"{source}: key 'distortion': {problem}")


def distortion_dict(coeffs) -> dict:
    """The ``camera.json`` form of (k1, k2, p1, p2, k3): ``{"k1": .., ...}``."""
    return {k: float(v) for k, v in zip(COEFF_NAMES, as_coeffs(coeffs))}


def refuse_distorted(camera: Camera, frame: str | os.PathLike, what: str) -> None:
    """Raise :class:`FrameError` when ``camera`` has lens distortion: for consumers whose maths is
    pinhole-only (``what`` says which), so that they never silently use a wrong K."""
    if camera.is_distorted:
        coeffs = ", ".join(f"{k}={v:g}" for k, v in zip(COEFF_NAMES, camera.distortion))
        raise FrameError(
            f"{frame}: camera.json has lens distortion ({coeffs}); {what} handles pinhole frames only "
            "(render the dataset without [camera] k1..k3/p1/p2, or undistort it first)"
        )


def read_camera(folder_or_file: str | os.PathLike, required_extra: tuple[str, ...] = ()) -> Camera:
    """Read a frame's ``camera.json`` (give the frame folder or the file itself)."""
    path = Path(folder_or_file)
    if path.is_dir():
        if not (path / CAMERA).is_file():
            raise FrameError(f"{path}: not a frame folder (no {CAMERA})")
        path = path / CAMERA
    return camera_from_dict(read_json(path), path, required_extra)


def write_camera(folder: str | os.PathLike, camera: Camera | dict) -> Path:
    """Write ``<folder>/camera.json`` atomically (validated first, as every reader validates it,
    so a bad camera is never written). ``camera``: a :class:`Camera` or the same keys as a dict."""
    path = Path(folder) / CAMERA
    data = camera.to_dict() if isinstance(camera, Camera) else camera
    return write_json(path, camera_from_dict(data, path).to_dict())


def intrinsics(fx: float, fy: float, cx: float, cy: float) -> np.ndarray:
    """The pinhole K, 3x3 float64 ``[[fx, 0, cx], [0, fy, cy], [0, 0, 1]]``, from focal lengths and
    principal point in pixels (OpenCV: pixel centres at integers). The one place K is built."""
    return np.array([[fx, 0.0, cx], [0.0, fy, cy], [0.0, 0.0, 1.0]], dtype=np.float64)


def pinhole_K(width: int, height: int, hfov_deg: float) -> np.ndarray:
    """K for square pixels and the principal point at the image centre (cx = W/2 - 0.5)."""
    fx = (width / 2.0) / np.tan(np.radians(hfov_deg) / 2.0)
    return intrinsics(fx, fx, width / 2.0 - 0.5, height / 2.0 - 0.5)
