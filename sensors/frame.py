"""Reading the studio's frame folders (``docs/format.md``).

A dataset is a folder of frame folders ``000000/``, ``000001/``, ... beside a ``manifest.jsonl``.
A frame folder is created under a temporary name and renamed when complete, so every folder
whose name is six digits and that holds ``camera.json`` is a finished frame.
"""

from __future__ import annotations

import dataclasses
import re
from collections.abc import Iterable
from pathlib import Path

import numpy as np

from sensors.io import FrameError, read_exr, read_json, read_mask, read_png16, read_rgb

FRAME_NAME = re.compile(r"^\d{6}$")

#: field name -> (file name, reader kind)
FIELDS: dict[str, tuple[str, str]] = {
    "rgb": ("rgb.png", "rgb"),
    "z_depth": ("z_depth.exr", "scalar"),
    "ray_distance": ("ray_distance.exr", "scalar"),
    "normal": ("normal.exr", "vector"),
    "albedo": ("albedo.exr", "vector"),
    "nir_reflectance": ("nir_reflectance.exr", "scalar"),
    "mask": ("mask.png", "mask"),
    "instance": ("instance.png", "png16"),
    "material_id": ("material_id.png", "png16"),
}


@dataclasses.dataclass
class Frame:
    """One rendered frame. Arrays not asked for in :func:`load_frame` are ``None``."""

    path: Path
    """The frame folder."""
    K: np.ndarray
    """3x3 float64 intrinsics in pixels, OpenCV convention (x right, y down, z forward)."""
    world_from_camera: np.ndarray
    """4x4 float64 camera-to-world transform, OpenCV camera axes, metres."""
    width: int
    """Image width in pixels."""
    height: int
    """Image height in pixels."""
    camera: dict
    """The whole ``camera.json`` (versions and anything else the renderer recorded)."""
    rgb: np.ndarray | None = None
    """HxWx3 uint8 sRGB."""
    z_depth: np.ndarray | None = None
    """HxW float32 planar depth along the optical axis in metres; 0 = no hit."""
    ray_distance: np.ndarray | None = None
    """HxW float32 Euclidean distance from the camera centre in metres; 0 = no hit."""
    normal: np.ndarray | None = None
    """HxWx3 float32 unit normals in the camera frame (OpenCV axes); 0 where no hit."""
    albedo: np.ndarray | None = None
    """HxWx3 float32 linear RGB albedo, 0..1."""
    nir_reflectance: np.ndarray | None = None
    """HxW float32 reflectance at the sensor wavelength (about 905-940 nm), 0..1."""
    mask: np.ndarray | None = None
    """HxW bool, True where the pixel sees geometry."""
    instance: np.ndarray | None = None
    """HxW uint16 object instance id, 0 = background."""
    material_id: np.ndarray | None = None
    """HxW uint16 material id, 0 = background."""

    @property
    def name(self) -> str:
        return self.path.name

    @property
    def camera_from_world(self) -> np.ndarray:
        return np.linalg.inv(self.world_from_camera)


def _read_camera(folder: Path) -> dict:
    path = folder / "camera.json"
    if not path.is_file():
        raise FrameError(f"{folder}: not a frame folder (no camera.json)")
    camera = read_json(path)
    for key in ("K", "width", "height", "world_from_camera"):
        if key not in camera:
            raise FrameError(f"{path}: missing key '{key}'")
    K = np.asarray(camera["K"], dtype=np.float64)
    if K.shape != (3, 3):
        raise FrameError(f"{path}: key 'K' must be 3x3, got shape {K.shape}")
    M = np.asarray(camera["world_from_camera"], dtype=np.float64)
    if M.shape != (4, 4):
        raise FrameError(f"{path}: key 'world_from_camera' must be 4x4, got shape {M.shape}")
    for key in ("width", "height"):
        if not isinstance(camera[key], int) or camera[key] <= 0:
            raise FrameError(f"{path}: key '{key}' must be a positive integer, got {camera[key]!r}")
    camera["K"], camera["world_from_camera"] = K, M
    return camera


def load_frame(folder: str | Path, fields: Iterable[str] = ("rgb", "z_depth", "mask")) -> Frame:
    """Load ``camera.json`` and the requested ``fields`` of a frame folder.

    Every map is checked against the camera's ``width`` x ``height``; a missing or malformed file
    raises :class:`FrameError` naming it. Depth maps are cleaned so that "no value" is exactly 0
    (NaN, inf and negative values become 0).
    """
    folder = Path(folder)
    camera = _read_camera(folder)
    frame = Frame(path=folder, K=camera["K"], world_from_camera=camera["world_from_camera"],
                  width=camera["width"], height=camera["height"], camera=camera)
    for field in fields:
        if field not in FIELDS:
            raise ValueError(f"unknown frame field {field!r}; valid: {', '.join(FIELDS)}")
        file_name, kind = FIELDS[field]
        path = folder / file_name
        if kind == "rgb":
            value = read_rgb(path)
        elif kind == "mask":
            value = read_mask(path)
        elif kind == "png16":
            value = read_png16(path)
        else:
            value = read_exr(path)
            if kind == "scalar" and value.ndim == 3:
                value = value[:, :, 0]  # tools that only write RGB store the scalar in every channel
            if kind == "vector" and value.ndim != 3:
                raise FrameError(f"{path}: expected a 3-channel map, got shape {value.shape}")
            if kind == "scalar":
                value = np.where(np.isfinite(value) & (value > 0), value, 0).astype(np.float32)
        if value.shape[:2] != (frame.height, frame.width):
            raise FrameError(
                f"{path}: size {value.shape[1]}x{value.shape[0]} does not match camera.json "
                f"{frame.width}x{frame.height}"
            )
        setattr(frame, field, value)
    return frame


def list_frames(dataset_dir: str | Path) -> list[Path]:
    """The finished frame folders of a dataset, sorted by index.

    Raises :class:`FrameError` when ``dataset_dir`` does not exist or holds no finished frame.
    """
    dataset_dir = Path(dataset_dir)
    if not dataset_dir.is_dir():
        raise FrameError(f"{dataset_dir}: dataset folder not found")
    frames = sorted(p for p in dataset_dir.iterdir()
                    if p.is_dir() and FRAME_NAME.match(p.name) and (p / "camera.json").is_file())
    if not frames:
        raise FrameError(f"{dataset_dir}: no finished frame folders (NNNNNN/ with camera.json)")
    return frames
