"""SUN RGB-D (Song et al., CVPR 2015): one folder per frame.

Published layout (``SUNRGBD.zip``)::

    SUNRGBD/<sensor>/<collection>/<frame>/image/<name>.jpg   RGB
    SUNRGBD/<sensor>/<collection>/<frame>/depth/<name>.png   uint16, millimetres with the bits
                                                             rotated: d = (raw >> 3) | (raw << 13)
    SUNRGBD/<sensor>/<collection>/<frame>/intrinsics.txt     3x3 K (row-major, 9 numbers)

``depth_bfx/`` (the in-painted version) is ignored. A frame folder is any folder holding
``image/`` and ``depth/``.

Conventions, each with its source (the SUNRGBDtoolbox shipped with the dataset,
``readData/read3dPoints.m`` and ``read_3d_pts_general.m``):

- *Depth*: ``bitor(bitshift(d, -3), bitshift(d, 16 - 3)) / 1000``: the 16 bits rotated right by 3
  (MATLAB's uint16 ``bitshift`` drops the bits shifted out), millimetres -> metres; 0 = none
  (``invalid = depthInpaint == 0``).
- *Far values* (option ``far``): the toolbox clamps depths above 8 m to 8 m
  (``depthInpaint(depthInpaint > 8) = 8``); ``far=clamp`` reproduces that. The default,
  ``far=invalid``, writes them as none, as depth evaluation does (ZoeDepth's
  ``sun_rgbd_loader.py``: ``depth[depth > 8] = -1``): a clamped 8 m is not a measurement.
- *Intrinsics*: ``read_3d_pts_general.m`` back-projects ``(x - cx) * z / fx`` on
  ``meshgrid(1:W, 1:H)``, MATLAB's 1-based grid, so ``intrinsics.txt``'s principal point is
  1-based; ours (0-based, pixel centres at integers) is ``cx - 1, cy - 1``.

Unknown option keys (``--intrinsics`` included: every frame has its ``intrinsics.txt``) are
refused.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from datasets.base import (
    FrameData,
    SourceFrame,
    importer_format,
    layout_error,
    option_choice,
    read_matrix_text,
    read_rgb_and_depth,
)

NAME = "sun_rgbd"
MAX_DEPTH_M = 8.0
"""``read3dPoints.m``: the toolbox's far limit (it clamps to it)."""
FAR_RULES = ("invalid", "clamp")
OPTIONS = {"far": "invalid (default: depths > 8 m are none) or clamp (to 8 m, as read3dPoints.m)"}


def decode_depth(raw: np.ndarray, far: str = "invalid") -> np.ndarray:
    """SUN RGB-D depth PNG values -> metres (rotate the 16 bits right by 3, millimetres; 0 = none).

    Depths above 8 m are none (``far="invalid"``) or 8 m (``far="clamp"``, the toolbox's
    ``read3dPoints.m``)."""
    if far not in FAR_RULES:
        raise ValueError(f"far must be one of {', '.join(FAR_RULES)}, got {far!r}")
    raw = np.asarray(raw, dtype=np.uint16)
    mm = (raw >> np.uint16(3)) | (raw << np.uint16(13))
    z = mm.astype(np.float32) / np.float32(1000.0)
    far_value = np.float32(MAX_DEPTH_M) if far == "clamp" else np.float32(0.0)
    return np.where(z <= MAX_DEPTH_M, z, far_value).astype(np.float32)


def toolbox_K_to_ours(K_toolbox: np.ndarray) -> np.ndarray:
    """``intrinsics.txt`` K (principal point on MATLAB's 1-based grid) -> 0-based K."""
    K = np.array(K_toolbox, dtype=np.float64)
    K[0, 2] -= 1.0
    K[1, 2] -= 1.0
    return K


def _single(folder: Path, pattern: str, what: str) -> Path:
    found = sorted(folder.glob(pattern))
    if len(found) != 1:
        raise layout_error(NAME, folder, f"expected exactly one {what} ({pattern}), found {len(found)}")
    return found[0]


def scan(src: Path, split: str | None, options: dict) -> list[SourceFrame]:
    far = option_choice(NAME, options, "far", FAR_RULES, "invalid")
    dirs = sorted({p.parent for p in src.rglob("depth") if p.is_dir() and (p.parent / "image").is_dir()})
    frames = []
    for d in dirs:
        files = {
            "rgb": _single(d / "image", "*.jpg", "RGB image"),
            "depth": _single(d / "depth", "*.png", "depth PNG"),
            "intrinsics": d / "intrinsics.txt",
        }
        if not files["intrinsics"].is_file():
            raise layout_error(NAME, files["intrinsics"], "intrinsics file not found")
        rel = d.relative_to(src).as_posix() if d != src else d.name
        frames.append(SourceFrame(rel, {k: str(v) for k, v in files.items()}, {"far": far}))
    return frames


def load(src: SourceFrame) -> FrameData:
    rgb, raw = read_rgb_and_depth(NAME, src, "RGB image", "depth PNG")
    far = src.meta.get("far", "invalid")
    z = decode_depth(raw, far)
    K = toolbox_K_to_ours(read_matrix_text(NAME, src.files["intrinsics"], (3, 3), "intrinsics.txt"))
    return FrameData(
        rgb=rgb,
        z_depth=z,
        K=K,
        extra={
            "depth_encoding": "uint16 PNG, bits rotated right by 3, millimetres; "
            + ("> 8 m clamped to 8 m (read3dPoints.m)" if far == "clamp" else "> 8 m invalid"),
            "intrinsics_convention": "intrinsics.txt cx, cy are 1-based (read_3d_pts_general.m); written - 1",
        },
    )


FORMAT = importer_format(
    __name__,
    title="SUN RGB-D (per-frame folders, four sensors)",
    layout="<frame>/{image/*.jpg,depth/*.png (uint16 bit-rotated mm),intrinsics.txt}",
    options=OPTIONS,
    role="raw",
    changes=("depth beyond 8 m invalid (option far); K's principal point 0-based (intrinsics.txt - 1)",),
)
