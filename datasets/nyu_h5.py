"""NYU Depth v2 as one HDF5 file per frame: the layout of Ma & Karaman's sparse-to-dense
``nyudepthv2`` release, which NLSPN, CompletionFormer and their family read (import and export).

Published layout (``nyudepthv2.tar.gz``; NLSPN's ``data_json/nyu.json`` lists the files)::

    nyudepthv2/train/<scene>/<NNNNN>.h5   rgb (3, H, W) uint8, depth (H, W) float32 metres
    nyudepthv2/val/official/<NNNNN>.h5    the official 654 test frames, same keys
    nyu.json                              {"train": [{"filename": "train/<scene>/<NNNNN>.h5"}, ...],
                                           "val": [...], "test": [...]}  (NLSPN's split file)

The files hold no intrinsics: the loaders hard-code NYU's RGB camera (NLSPN: 518.86 / 2,
519.47 / 2, 325.58 / 2 - 8, 253.74 / 2 - 6 after its resize to 320x240 and centre crop to
304x228). Import takes the toolbox camera for 640x480 frames (:data:`datasets.nyu_raw.K_NYU_RGB`)
and needs option ``intrinsics`` (``fx,fy,cx,cy``) for any other size. Depth 0 (or not finite) is
no value. Splits: ``test`` (``nyu.json`` "test", else ``val/``), ``val`` (``nyu.json`` "val",
else ``val/``), ``train`` (``nyu.json`` "train", else ``train/``).

Valid ground truth: ``depth > 0.0001`` m, no cap, NLSPN's metric to the letter
(``src/metric/nlspnmetric.py``: ``t_valid = 0.0001``, ``mask = gt > t_valid``; its ``max_depth``
10 only clamps predictions). Options ``min_depth`` / ``max_depth`` (metres) change it, e.g.
``max_depth=10`` for the Eigen protocol of the ``nyu_v2`` importer.

Export writes ``train/dtof/NNNNNN.h5`` and ``val/official/NNNNNN.h5`` (the evaluation split)
with exactly the keys ``rgb`` and ``depth`` (ground truth, 0 where invalid), and ``nyu.json``
with the evaluation frames under both "val" and "test". The layout holds no sparse input (the
loaders sample their 500 points from ``depth``) and no intrinsics (``dtof_export.json`` keeps
every frame's K).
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
    option_intrinsics,
    read_h5,
    read_split_listing,
)
from datasets.export import exporter_format
from datasets.nyu_raw import K_NYU_RGB

NAME = "nyu_h5"
SPLIT_JSON = "nyu.json"
OPTIONS = {
    "intrinsics": "fx,fy,cx,cy of the frames (required unless they are 640x480 NYU frames)",
    **DepthRange.OPTIONS,
}
MIN_DEPTH_M = 1e-4
"""NLSPN's ``t_valid``: ground truth must exceed it."""
VALID_RANGE = DepthRange(MIN_DEPTH_M)
"""NLSPN's metric: above ``t_valid``, no cap."""
FOLDERS = {"test": "val", "val": "val", "train": "train"}
"""Split -> folder read when there is no ``nyu.json``."""


def scan(src: Path, split: str | None, options: dict) -> list[SourceFrame]:
    split = split or "test"
    listing = src / SPLIT_JSON
    if listing.is_file():
        paths = read_split_listing(NAME, src, listing, split)
    else:
        folder = src / FOLDERS[split]
        if not folder.is_dir():
            raise layout_error(NAME, folder, f"no {SPLIT_JSON} and no {FOLDERS[split]}/ folder")
        paths = sorted(folder.rglob("*.h5"))
    K, origin = option_intrinsics(options, K_NYU_RGB)
    depth_range = VALID_RANGE.from_options(NAME, options)
    frames = []
    for p in paths:
        if not p.is_file():
            raise layout_error(NAME, p, f"frame file listed in {SPLIT_JSON} not found")
        meta = {"K": K.tolist(), "K_origin": origin, "depth_range_m": depth_range}
        frames.append(SourceFrame(str(p.relative_to(src).with_suffix("")), {"h5": str(p)}, meta))
    return frames


def load(src: SourceFrame) -> FrameData:
    path = src.files["h5"]
    d = read_h5(NAME, path, ("rgb", "depth"))
    rgb, depth = np.asarray(d["rgb"]), np.asarray(d["depth"])
    if rgb.ndim != 3 or rgb.shape[0] != 3 or rgb.dtype != np.uint8:
        raise layout_error(NAME, path, f"key 'rgb' must be (3, H, W) uint8, got {rgb.dtype} {rgb.shape}")
    if depth.shape != rgb.shape[1:] or not np.issubdtype(depth.dtype, np.floating):
        raise layout_error(
            NAME, path, f"key 'depth' must be float {rgb.shape[1:]}, got {depth.dtype} {depth.shape}"
        )
    if src.meta["K_origin"] == "default" and depth.shape != (480, 640):
        raise layout_error(
            NAME,
            path,
            f"a {depth.shape[1]}x{depth.shape[0]} frame: the layout holds no intrinsics and NYU's camera is "
            "640x480; pass --intrinsics fx,fy,cx,cy",
        )
    z = depth.astype(np.float32)
    return FrameData(
        rgb=np.ascontiguousarray(rgb.transpose(1, 2, 0)),
        z_depth=z,
        depth_range=VALID_RANGE.of_frame(src.meta),
        K=np.array(src.meta["K"]),
        extra={
            "depth_encoding": "HDF5 'depth' float metres",
            "intrinsics_from": src.meta["K_origin"],
        },
    )


FORMAT = importer_format(
    __name__,
    title="NYU Depth v2 in the sparse-to-dense / NLSPN HDF5 layout (one .h5 per frame)",
    layout="nyudepthv2/{train/<scene>,val/official}/<N>.h5 (rgb 3xHxW uint8, depth HxW float m) [+ nyu.json]",
    splits=("test", "val", "train"),
    options=OPTIONS,
    changes=("ground truth at or below NLSPN's t_valid 0.0001 m is invalid",),
)


# --------------------------------------------------------------------------- export


def export_assign(frames: list, settings: dict) -> list[dict]:
    from datasets.export import split_frames

    out = []
    for info, split in zip(frames, split_frames(frames, settings, "val")):
        folder = "val/official" if split == "val" else "train/dtof"
        out.append(
            {"split": split, "file": f"{folder}/{info.index:06d}.h5", "K": np.asarray(info.K).tolist()}
        )
    return out


def export_write(files, frame, target: dict, settings: dict) -> dict:
    rgb = np.ascontiguousarray(frame.rgb.transpose(2, 0, 1))
    files.h5(target["file"], {"rgb": rgb, "depth": frame.z_depth.astype(np.float32)})
    return {"counts": {"gt_pixels": int(np.count_nonzero(frame.z_depth))}}


def export_finish(files, targets: list[dict], records: list[dict], settings: dict) -> None:
    train = [{"filename": t["file"]} for t in targets if t["split"] == "train"]
    val = [{"filename": t["file"]} for t in targets if t["split"] == "val"]
    files.json(SPLIT_JSON, {"train": train, "val": val, "test": val})


EXPORT = exporter_format(
    __name__,
    title="NYU Depth v2 HDF5 (sparse-to-dense nyudepthv2, NLSPN / CompletionFormer nyu.json)",
    layout="{train/dtof,val/official}/NNNNNN.h5 (rgb 3xHxW uint8, depth HxW float32 m) + nyu.json",
    eval_split="val",
    eval_fraction=0.1,
)
