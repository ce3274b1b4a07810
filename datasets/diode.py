"""DIODE depth, validation split (Vasiljevic et al., 2019).

Published layout (``val.tar.gz``)::

    val/{indoors,outdoor}/scene_<5d>/scan_<5d>/<scene>_<scan>_<indoors|outdoor>_<a>_<b>.png   RGB 1024x768
                                              .../<same>_depth.npy       float32 (768, 1024, 1), metres
                                              .../<same>_depth_mask.npy  float32 (768, 1024), 1 = valid

One FARO laser scanner for both domains; sky and missing returns have mask 0.

*Intrinsics, disputed* (option ``camera``). The devkit's ``intrinsics.txt`` gives one camera for
every image, ``[fx, fy, cx, cy] = [886.81, 927.06, 512, 384]``, "the computational camera used to
generate RGBD crops" with a 60 x 45 degree field of view (886.81 = 512 / tan 30 deg, 927.06 =
384 / tan 22.5 deg: non-square pixels on a 4:3 image). diode-devkit issue #20 (open, 2024) reports
that point clouds back-projected with it are visibly sheared (room corners not square) and fits
42.3 x 32.4 degrees on surfaces that must be orthogonal (spread under 1 degree), i.e. fx ~ 1323.4,
fy ~ 1321.7: square pixels, which the devkit's numbers are not. The maintainers have not answered.
Default ``camera=devkit`` (the published K, what every peer loader and score uses);
``camera=fitted`` takes the issue's field of view with the same principal point;
``--intrinsics fx,fy,cx,cy`` any other. The depth values are the same either way (planar z, as
the devkit's metrics use them); only ``camera.json`` and what is projected with it change.

*Valid ground truth*: mask 1 and depth > 0, no depth cap, as the devkit's ``metrics.py`` scores
(``valid_mask = gt > 0`` on the masked depth). Peers narrow it: Marigold's ``diode_dataset.py``
``0.6 < d < 350`` (the scanner's range), OMNI-DC's ``diode_base.py`` ``d >= 0.1`` ("min value from
diode official report"); options ``min_depth`` / ``max_depth`` (metres) reproduce them.
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np

from datasets.base import (
    DepthRange,
    FrameData,
    SourceFrame,
    find_root,
    importer_format,
    option_choice,
    option_intrinsics,
    read_image,
    read_npy,
)
from frameio.camera import intrinsics

NAME = "diode"
K_DIODE = intrinsics(886.81, 927.06, 512.0, 384.0)
"""The devkit's ``intrinsics.txt`` (60 x 45 degree field of view)."""
FITTED_FOV_DEG = (42.3, 32.4)
"""Horizontal, vertical field of view fitted in diode-devkit issue #20."""
K_DIODE_FITTED = intrinsics(
    512.0 / math.tan(math.radians(FITTED_FOV_DEG[0] / 2)),
    384.0 / math.tan(math.radians(FITTED_FOV_DEG[1] / 2)),
    512.0,
    384.0,
)
"""The issue's field of view at the devkit's principal point: fx ~ 1323.44, fy ~ 1321.74."""
CAMERAS = {"devkit": K_DIODE, "fitted": K_DIODE_FITTED}
DOMAINS = {"all": ("indoors", "outdoor"), "indoors": ("indoors",), "outdoor": ("outdoor",)}
OPTIONS = {
    "camera": "devkit (default: intrinsics.txt) or fitted (diode-devkit issue #20's 42.3 x 32.4 deg)",
    "intrinsics": "fx,fy,cx,cy instead of either camera",
    **DepthRange.OPTIONS,
}
VALID_RANGE = DepthRange()
"""No depth cap, as the devkit's ``metrics.py`` scores."""


def scan(src: Path, split: str | None, options: dict) -> list[SourceFrame]:
    camera = option_choice(NAME, options, "camera", tuple(CAMERAS), "devkit")
    K, origin = option_intrinsics(options, CAMERAS[camera])
    meta = {
        "K": K.tolist(),
        "K_origin": f"camera={camera}" if origin == "default" else "--intrinsics",
        "depth_range_m": VALID_RANGE.from_options(NAME, options),
    }
    root = find_root(NAME, src, ("", "val"), ("indoors", "outdoor"))
    frames = []
    for domain in DOMAINS[split or "all"]:
        for img in sorted((root / domain).glob("scene_*/scan_*/*.png")):
            files = {
                "rgb": img,
                "depth": img.with_name(img.stem + "_depth.npy"),
                "mask": img.with_name(img.stem + "_depth_mask.npy"),
            }
            rel = img.relative_to(root).with_suffix("")
            frame_meta = {"domain": domain, **meta}
            frames.append(SourceFrame.found(NAME, str(rel), files, frame_meta, f"for {img.name}"))
    return frames


def load(src: SourceFrame) -> FrameData:
    rgb = read_image(NAME, src.files["rgb"], "RGB image")
    hw = rgb.shape[:2]
    depth = read_npy(NAME, src.files["depth"], "depth", hw)
    mask = read_npy(NAME, src.files["mask"], "depth mask", hw, (np.floating, np.integer, np.bool_))
    return FrameData(
        rgb=rgb,
        z_depth=depth.astype(np.float32),
        valid=mask > 0.5,
        depth_range=VALID_RANGE.of_frame(src.meta),
        K=np.array(src.meta.get("K", K_DIODE)),
        extra={
            "domain": src.meta["domain"],
            "depth_encoding": "float32 npy, metres",
            "intrinsics_from": src.meta.get("K_origin", "camera=devkit"),
        },
    )


FORMAT = importer_format(
    __name__,
    title="DIODE validation (771 frames, indoor and outdoor laser scans)",
    layout="val/{indoors,outdoor}/scene_*/scan_*/NAME.png + NAME_depth.npy (float32 HxWx1 m) + "
    "NAME_depth_mask.npy",
    splits=("all", "indoors", "outdoor"),
    options=OPTIONS,
)
