"""iBims-1 (Koch et al., ECCV-W 2018), core set, raw PNG release.

Published layout (``ibims1_core_raw.zip``)::

    imagelist.txt                           one frame name per line (beside or inside the folder)
    ibims1_core_raw/rgb/<name>.png          RGB 640x480
    ibims1_core_raw/depth/<name>.png        uint16, metres = value / 65535 * 50
    ibims1_core_raw/mask_invalid/<name>.png 8-bit, 1 = valid, 0 = invalid depth (scanner holes)
    ibims1_core_raw/mask_transp/<name>.png  8-bit, 1 = opaque, 0 = transparent surface
    ibims1_core_raw/calib/<name>.txt        one line ``fx,fy,cx,cy``: four comma-separated numbers

*Calibration file.* ``calib/<name>.txt`` is read as peer loaders of the raw release read it:
``fx, fy, cx, cy = np.loadtxt(calib_path, delimiter=",")`` (a ZoeDepth-derived ``ibims.py``; an
OMNI-DC iBims evaluation reads the same file with ``np.loadtxt(..., delimiter=',')`` as its
``K = [fx, fy, cx, cy]``); exactly four numbers, separated by commas (spaces around them are
allowed), are accepted, anything else is refused naming the file. No published calib file was at
hand to check byte for byte; ``tests/datasets/test_importers.py`` writes one in this layout.

*Pixel grid.* The toolbox's own use of the calibration is 1-based: ``evaluate_ibims_error_metrics.py``
(``compute_planarity_error``, Koch) back-projects with ``np.meshgrid(range(1, W + 1), range(1, H + 1))``
(the 0-based line above it is commented out) and the principal point of the ``.mat`` release's
``calib`` (MATLAB's transposed K: ``cx = calib[2, 0]``, ``cy = calib[2, 1]``). Our K is 0-based
(pixel centres at integers), so ``cx - 1, cy - 1``, the same rule as NYU's and SUN RGB-D's
toolboxes. This assumes the raw ``calib/*.txt`` holds the numbers of the ``.mat``'s ``calib``
(both are the release's one calibration per frame).

*Valid ground truth*: both masks non-zero and depth > 0, no depth cap, as the official
``evaluate_ibims.py`` scores (``mask_transp * mask_invalid * mask_missing``). Options ``min_depth``
/ ``max_depth`` (metres) narrow it, e.g. ``max_depth=10`` as ZoeDepth's iBims configuration.
"""

from __future__ import annotations

import re
from pathlib import Path

import numpy as np

from datasets.base import (
    DepthRange,
    FrameData,
    SourceFrame,
    importer_format,
    layout_error,
    read_rgb_and_depth,
    read_text,
    require_file,
)
from frameio.camera import intrinsics

NAME = "ibims1"
DEPTH_SCALE = 50.0 / 65535.0
"""Metres per PNG unit."""
FOLDERS = {
    "rgb": ("rgb", ".png"),
    "depth": ("depth", ".png"),
    "mask_invalid": ("mask_invalid", ".png"),
    "mask_transp": ("mask_transp", ".png"),
    "intrinsics": ("calib", ".txt"),
}
VALID_RANGE = DepthRange()
"""No depth cap, as ``evaluate_ibims.py`` scores."""
OPTIONS = dict(DepthRange.OPTIONS)
CALIB_LAYOUT = "one line fx,fy,cx,cy (four comma-separated numbers, principal point 1-based)"


def read_calib(path: str | Path) -> np.ndarray:
    """``calib/<name>.txt`` (``fx,fy,cx,cy``, 1-based principal point) -> our 0-based 3x3 K."""
    path = require_file(NAME, path, "calib file")
    text = read_text(NAME, path, "calib file")
    fields = [f for f in re.split(r"[,\s]+", text.strip()) if f]
    try:
        values = [float(f) for f in fields]
    except ValueError:
        raise layout_error(
            NAME, path, f"calib: expected {CALIB_LAYOUT}, found {text.strip()[:80]!r}"
        ) from None
    if len(values) != 4 or text.count(",") != 3:
        raise layout_error(
            NAME, path, f"calib: expected {CALIB_LAYOUT}, found {len(values)} numbers: {text.strip()[:80]!r}"
        )
    fx, fy, cx, cy = values
    if not (np.isfinite(values).all() and fx > 0 and fy > 0):
        raise layout_error(NAME, path, f"calib: focal lengths must be finite and > 0, found {values}")
    return intrinsics(fx, fy, cx - 1.0, cy - 1.0)


def scan(src: Path, split: str | None, options: dict) -> list[SourceFrame]:
    depth_range = VALID_RANGE.from_options(NAME, options)
    root = src / "ibims1_core_raw" if (src / "ibims1_core_raw").is_dir() else src
    # The download has imagelist.txt beside the zip; some copies keep it inside ibims1_core_raw/.
    found = [p for p in (root / "imagelist.txt", root.parent / "imagelist.txt") if p.is_file()]
    listing = found[0] if found else require_file(NAME, root / "imagelist.txt", "imagelist.txt")
    frames = []
    for name in (ln.strip() for ln in read_text(NAME, listing, "imagelist.txt").splitlines()):
        if not name:
            continue
        name = Path(name).stem
        files = {role: root / d / f"{name}{ext}" for role, (d, ext) in FOLDERS.items()}
        frames.append(SourceFrame.found(NAME, name, files, {"depth_range_m": depth_range}, f"of {name}"))
    return frames


def _mask(path: str) -> np.ndarray:
    import cv2

    m = cv2.imread(path, cv2.IMREAD_UNCHANGED)
    if m is None:
        raise layout_error(NAME, path, "mask is not a readable image")
    return (m if m.ndim == 2 else m[:, :, 0]) > 0


def load(src: SourceFrame) -> FrameData:
    rgb, raw = read_rgb_and_depth(NAME, src)
    hw = rgb.shape[:2]
    m_inv, m_tr = _mask(src.files["mask_invalid"]), _mask(src.files["mask_transp"])
    for role, a in (("mask_invalid", m_inv), ("mask_transp", m_tr)):
        if a.shape != hw:
            raise layout_error(NAME, src.files[role], f"{role} is {a.shape}, the image {hw}")
    K = read_calib(src.files["intrinsics"])
    z = (raw.astype(np.float64) * DEPTH_SCALE).astype(np.float32)
    return FrameData(
        rgb=rgb,
        z_depth=z,
        valid=m_inv & m_tr,
        depth_range=VALID_RANGE.of_frame(src.meta),
        K=K,
        extra={
            "depth_encoding": "uint16 PNG, metres = value / 65535 * 50",
            "intrinsics_from": "calib/<name>.txt fx,fy,cx,cy; principal point - 1 (1-based in the toolbox)",
        },
    )


FORMAT = importer_format(
    __name__,
    title="iBims-1 core (100 indoor frames, laser-scan depth)",
    layout="ibims1_core_raw/{imagelist.txt,rgb/*.png,depth/*.png (uint16, m = v/65535*50),"
    "mask_invalid/*.png,mask_transp/*.png,calib/*.txt (fx,fy,cx,cy)}",
    options=OPTIONS,
    changes=("calib/<name>.txt read as the published fx,fy,cx,cy line; principal point 0-based (- 1)",),
)
