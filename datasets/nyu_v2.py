"""NYU Depth v2 labelled set (Silberman et al., ECCV 2012): the official 654-image test split.

Published files::

    nyu_depth_v2_labeled.mat  MATLAB v7.3 (HDF5): images (1449, 3, 640, 480) uint8, depths and
                              rawDepths (1449, 640, 480) float32 metres, stored column-major, so
                              image i is images[i].transpose(2, 1, 0) (480x640x3)
    splits.mat                MATLAB v5: trainNdxs (795x1), testNdxs (654x1), 1-based indices

Conventions, each with its source:

- *Ground truth* (option ``gt``): ``depths`` (default) is the toolbox's in-painted depth
  (``fill_depth_colorization.m``), dense; ``raw`` is ``rawDepths``, the Kinect depth projected
  onto the RGB image (``project_depth_map.m``) before in-painting, 0 in its holes, which are
  invalid: the ground truth Marigold scores NYUv2 on (its ``eval.py`` compares with
  ``depth_raw_linear`` under ``valid_mask_raw``, ``min_depth < d < max_depth``).
- *Valid range* (options ``min_depth`` / ``max_depth``, metres; ``max_depth=none`` for no cap):
  ``0.001 m < z < 10 m``, the Eigen-split protocol as Marigold's ``nyu_dataset.py`` writes it
  (``min_depth=1e-3, max_depth=10.0``, both strict). The 10 m bound is also the toolbox's letter:
  ``project_depth_map.m`` clamps farther depths to ``maxDepth`` = 10 m (``camera_params.m``), so
  10 m marks "farther", not a measurement.
- *Intrinsics*: the RGB camera of the toolbox's ``camera_params.m``; its principal point is on
  MATLAB's 1-based grid (``rgb_plane2rgb_world.m`` back-projects ``meshgrid(1:640, 1:480)``),
  so ours (0-based, pixel centres at integers) is ``cx - 1, cy - 1``
  (:data:`datasets.nyu_raw.K_NYU_RGB`).
- *Evaluation region* (option ``eigen_crop``, default true): rows 45..470, columns 41..600
  (0-based; Eigen et al., as Marigold's ``eigen_valid_mask``) bound the valid mask; the white
  border outside it holds no measured depth.

Unknown option keys (``--intrinsics`` included: the camera is calibrated) are refused.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from datasets.base import (
    DepthRange,
    FrameData,
    SourceFrame,
    importer_format,
    layout_error,
    option_choice,
    require_file,
)
from datasets.nyu_raw import K_NYU_RGB

NAME = "nyu_v2"
MAT = "nyu_depth_v2_labeled.mat"
K_NYU = K_NYU_RGB
"""RGB camera of ``camera_params.m``, principal point moved to the 0-based grid."""
GT_KEYS = {"depths": "depths", "raw": "rawDepths"}
"""``--option gt=`` value -> HDF5 key of the ground truth."""
MIN_DEPTH_M = 1e-3
"""Marigold's (and the Eigen-split evaluation's) ``min_depth``: ground truth must exceed it."""
MAX_DEPTH_M = 10.0
"""``camera_params.m`` ``maxDepth``: depths at or beyond it are the toolbox's clamp, invalid."""
OPTIONS = {
    "gt": "depths (in-painted, default) or raw (rawDepths, holes invalid)",
    "eigen_crop": "true (default) or false: bound the valid mask by the Eigen crop",
    **DepthRange.OPTIONS,
}
VALID_RANGE = DepthRange(MIN_DEPTH_M, MAX_DEPTH_M)
"""The Eigen-split protocol: ``0.001 m < z < 10 m``."""
EIGEN_CROP = (45, 471, 41, 601)
"""Rows [45, 471) and columns [41, 601) of the 480x640 image."""


def _files(src: Path) -> tuple[Path, Path]:
    mat = src if src.suffix == ".mat" else src / MAT
    return require_file(NAME, mat, MAT), require_file(NAME, mat.parent / "splits.mat", "splits.mat")


def scan(src: Path, split: str | None, options: dict) -> list[SourceFrame]:
    import h5py
    import scipy.io

    gt = option_choice(NAME, options, "gt", tuple(GT_KEYS), "depths")
    crop = option_choice(NAME, options, "eigen_crop", (True, False), True)
    depth_range = VALID_RANGE.from_options(NAME, options)
    mat, splits = _files(src)
    try:
        s = scipy.io.loadmat(str(splits))
    except Exception as exc:
        raise layout_error(NAME, splits, f"not a readable MATLAB file ({exc})") from None
    for key in ("trainNdxs", "testNdxs"):
        if key not in s:
            raise layout_error(NAME, splits, f"key {key} missing")
    idx = {"test": s["testNdxs"], "train": s["trainNdxs"]}
    idx["all"] = np.concatenate([idx["test"], idx["train"]], axis=0)
    chosen = sorted(int(i) for i in np.asarray(idx[split or "test"]).reshape(-1))
    try:
        with h5py.File(mat, "r") as f:
            for key in ("images", GT_KEYS[gt]):
                if key not in f:
                    raise layout_error(
                        NAME, mat, f"HDF5 key {key} missing (gt={gt}; is it the v7.3 labelled .mat?)"
                    )
            n = f["images"].shape[0]
    except OSError as exc:
        raise layout_error(NAME, mat, f"not a MATLAB v7.3 (HDF5) file ({exc})") from None
    if chosen and (chosen[0] < 1 or chosen[-1] > n):
        raise layout_error(NAME, splits, f"indices {chosen[0]}..{chosen[-1]} outside 1..{n}")
    files = {"mat": str(mat), "splits": str(splits)}
    meta = {"eigen_crop": crop, "gt": gt, "depth_range_m": depth_range}
    return [SourceFrame(f"{i:04d}", files, {"index": i, **meta}) for i in chosen]


def load(src: SourceFrame) -> FrameData:
    import h5py

    path = src.files["mat"]
    i = src.meta["index"] - 1
    key = GT_KEYS[src.meta.get("gt", "depths")]
    with h5py.File(path, "r") as f:
        img, depth = np.asarray(f["images"][i]), np.asarray(f[key][i])
    if img.ndim != 3 or img.shape[0] != 3 or img.dtype != np.uint8:
        raise layout_error(NAME, path, f"images[{i}] must be (3, W, H) uint8, got {img.dtype} {img.shape}")
    if depth.shape != img.shape[1:] or not np.issubdtype(depth.dtype, np.floating):
        raise layout_error(
            NAME, path, f"{key}[{i}] must be float {img.shape[1:]}, got {depth.dtype} {depth.shape}"
        )
    rgb = np.ascontiguousarray(img.transpose(2, 1, 0))
    z = np.ascontiguousarray(depth.T).astype(np.float32)
    valid = None
    if src.meta.get("eigen_crop", True):
        r0, r1, c0, c1 = EIGEN_CROP
        valid = np.zeros(z.shape, bool)
        valid[r0:r1, c0:c1] = True
    return FrameData(
        rgb=rgb,
        z_depth=z,
        valid=valid,
        depth_range=VALID_RANGE.of_frame(src.meta),
        K=K_NYU,
        extra={
            "depth_encoding": f"MATLAB v7.3 '{key}', metres; >= 10 m (the toolbox's clamp) invalid",
            "ground_truth": key,
            "eigen_crop": bool(src.meta.get("eigen_crop", True)),
            "mat_index_1based": src.meta["index"],
        },
    )


FORMAT = importer_format(
    __name__,
    title="NYU Depth v2 labelled, official test split (654 frames)",
    layout=f"{MAT} (HDF5: images N x 3 x 640 x 480 uint8, depths or rawDepths N x 640 x 480 float m)"
    " + splits.mat (testNdxs)",
    splits=("test", "train", "all"),
    options=OPTIONS,
    changes=(
        "K's principal point 0-based (toolbox - 1); option gt; ground truth valid for 0.001 m < z < 10 m",
    ),
)
