"""KITTI depth completion, ``depth_selection/val_selection_cropped`` (Uhrig et al., 3DV 2017).

Published layout (``data_depth_selection.zip``)::

    depth_selection/val_selection_cropped/
        image/<drive>_sync_image_<frame:010d>_image_<cam:02d>.png                 RGB, 1216x352
        velodyne_raw/<drive>_sync_velodyne_raw_<frame>_image_<cam>.png            sparse LiDAR
        groundtruth_depth/<drive>_sync_groundtruth_depth_<frame>_image_<cam>.png  semi-dense GT
        intrinsics/<drive>_sync_image_<frame>_image_<cam>.txt                     3x3 K, 9 numbers

Depth PNGs are uint16, metres = value / 256, 0 = no measurement. ``velodyne_raw`` (the Velodyne
HDL-64 projected into the image) becomes ``dtof/native.npz`` (confidence 1 where measured).
The split ships no raw point clouds, so none are stored.

Valid ground truth: every pixel of ``groundtruth_depth`` that is not 0, no depth cap, as the
devkit's ``evaluate_depth.cpp`` scores every pixel whose ground truth is valid (NLSPN's metric,
``gt > 0.0001``, takes the same pixels). Options ``min_depth`` / ``max_depth`` (metres) narrow the
range for other protocols, e.g. ``max_depth=80`` for the Eigen-split habit of Marigold's
``kitti_dataset.py`` (``1e-5 < d < 80``).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from datasets.base import (
    DepthRange,
    FrameData,
    SourceFrame,
    find_root,
    importer_format,
    layout_error,
    png_depth_m,
    read_image,
    read_matrix_text,
    read_png_layers,
    sparse_png_input,
)
from datasets.export import exporter_format

NAME = "kitti_dc"
DEPTH_SCALE = 1.0 / 256.0
"""Metres per PNG unit."""
VALID_RANGE = DepthRange()
"""No depth cap: the devkit scores every pixel whose ground truth is valid."""
OPTIONS = dict(DepthRange.OPTIONS)
ROOT_WRAPPERS = ("", "val_selection_cropped", "depth_selection/val_selection_cropped")
"""Where ``val_selection_cropped`` may sit below SRC (as given, or the folders of the zip)."""


def scan(src: Path, split: str | None, options: dict) -> list[SourceFrame]:
    depth_range = VALID_RANGE.from_options(NAME, options)
    root = find_root(NAME, src, ROOT_WRAPPERS, ("image",))
    frames = []
    for img in sorted((root / "image").glob("*.png")):
        if "_sync_image_" not in img.name:
            raise layout_error(
                NAME, img, "image name must look like <drive>_sync_image_<frame>_image_<cam>.png"
            )
        files = {
            "rgb": img,
            "depth": root
            / "groundtruth_depth"
            / img.name.replace("_sync_image_", "_sync_groundtruth_depth_", 1),
            "sparse": root / "velodyne_raw" / img.name.replace("_sync_image_", "_sync_velodyne_raw_", 1),
            "intrinsics": root / "intrinsics" / (img.stem + ".txt"),
        }
        frame_meta = {"depth_range_m": depth_range}
        frames.append(SourceFrame.found(NAME, img.stem, files, frame_meta, f"for {img.name}"))
    return frames


def load(src: SourceFrame) -> FrameData:
    rgb = read_image(NAME, src.files["rgb"], "RGB image")
    layers = {"depth": "groundtruth_depth PNG", "sparse": "velodyne_raw PNG"}
    gt, sparse = read_png_layers(NAME, src, rgb.shape[:2], layers)
    K = read_matrix_text(NAME, src.files["intrinsics"], (3, 3), "intrinsics")
    z = png_depth_m(gt, DEPTH_SCALE)
    return FrameData(
        rgb=rgb,
        z_depth=z,
        depth_range=VALID_RANGE.of_frame(src.meta),
        K=K,
        native=sparse_png_input(sparse, DEPTH_SCALE, "Velodyne HDL-64E"),
        extra={
            "depth_encoding": "uint16 PNG, metres = value / 256",
            "ground_truth": "groundtruth_depth",
        },
    )


FORMAT = importer_format(
    __name__,
    title="KITTI depth completion val_selection_cropped (1000 frames, Velodyne HDL-64 input)",
    layout="val_selection_cropped/{image,velodyne_raw,groundtruth_depth}/*.png (uint16, m = v/256) "
    "and intrinsics/*.txt (3x3 K)",
    options=OPTIONS,
)


# --------------------------------------------------------------------------- export

EXPORT_DATE = "2000_01_01"
"""Placeholder recording date of exported drive names ``<date>_drive_<NNNN>_sync`` (KITTI's own
pattern, which loaders split on; no KITTI recording has this date)."""
CAMERA = "image_02"
"""Exported frames are the left colour camera (``P_rect_02`` in the drive calibration)."""


def _export_drive(group: int) -> str:
    return f"{EXPORT_DATE}_drive_{group:04d}_sync"


def export_assign(frames: list, settings: dict) -> list[dict]:
    from datasets.export import group_by_camera, split_frames

    splits = split_frames(frames, settings, "val")
    groups = group_by_camera(frames, splits)
    out = []
    for info, split, group in zip(frames, splits, groups):
        drive, name = _export_drive(group), f"{info.index:010d}"
        base = f"{split}/{drive}"
        target = {
            "split": split,
            "drive": drive,
            "K": np.asarray(info.K).tolist(),
            "width": info.width,
            "height": info.height,
            "rgb": f"{base}/{CAMERA}/data/{name}.png",
            "sparse": f"{base}/proj_depth/velodyne_raw/{CAMERA}/{name}.png",
            "gt": f"{base}/proj_depth/groundtruth/{CAMERA}/{name}.png",
            "calib": f"{base}/calib_cam_to_cam.txt",
        }
        if split == "val":
            sel = "depth_selection/val_selection_cropped"
            target["selection"] = {
                "rgb": f"{sel}/image/{drive}_image_{name}_{CAMERA}.png",
                "sparse": f"{sel}/velodyne_raw/{drive}_velodyne_raw_{name}_{CAMERA}.png",
                "gt": f"{sel}/groundtruth_depth/{drive}_groundtruth_depth_{name}_{CAMERA}.png",
                "K": f"{sel}/intrinsics/{drive}_image_{name}_{CAMERA}.txt",
            }
        out.append(target)
    return out


def intrinsics_text(K) -> str:
    """A ``val_selection_cropped/intrinsics/*.txt`` line: the 9 numbers of K, row by row, one
    space apart on one line (loaders read ``readline().split(' ')``), exact in float64."""
    from datasets.export import float_text

    return " ".join(float_text(v) for v in np.asarray(K, np.float64).ravel()) + "\n"


def calib_text(K, width: int, height: int) -> str:
    """``calib_cam_to_cam.txt`` of an exported drive: ``key: values`` lines as KITTI raw writes them,
    with ``P_rect_02`` = [K | 0] (the loaders' source of K) and the rectified image size."""
    from datasets.export import float_text

    K = np.asarray(K, np.float64)
    P = np.hstack([K, np.zeros((3, 1))])

    def line(key, values):
        return f"{key}: " + " ".join(float_text(v) for v in np.asarray(values, np.float64).ravel()) + "\n"

    return (
        line("S_02", [width, height])
        + line("K_02", K)
        + line("D_02", np.zeros(5))
        + line("R_02", np.eye(3))
        + line("T_02", np.zeros(3))
        + line("S_rect_02", [width, height])
        + line("R_rect_02", np.eye(3))
        + line("P_rect_02", P)
    )


def export_write(files, frame, target: dict, settings: dict) -> dict:
    from datasets.export import encode_depth_png

    gt, gt_dropped = encode_depth_png(frame.z_depth, 1.0 / DEPTH_SCALE)
    velo, velo_dropped = encode_depth_png(frame.sparse, 1.0 / DEPTH_SCALE)
    sel = target.get("selection")
    for where in [target] + ([sel] if sel else []):
        files.rgb_png(where["rgb"], frame.rgb)
        files.png16(where["sparse"], velo)
        files.png16(where["gt"], gt)
    if sel:
        files.text(sel["K"], intrinsics_text(frame.K))
    warnings = []
    for what, png in (("groundtruth", gt), ("velodyne_raw", velo)):
        if 0 < int(png.max()) <= 255:
            warnings.append(
                f"{what} PNGs whose largest value is 1..255 (< 1 m): "
                "NLSPN's read_depth asserts max == 0 or > 255"
            )
    return {
        "counts": {
            "gt_pixels": int(np.count_nonzero(gt)),
            "gt_beyond_range": gt_dropped,
            "sparse_points": int(np.count_nonzero(velo)),
            "sparse_beyond_range": velo_dropped,
        },
        "warnings": warnings,
    }


def export_finish(files, targets: list[dict], records: list[dict], settings: dict) -> None:
    calibs = {}
    split_json: dict[str, list] = {"train": [], "val": [], "test": []}
    for t in targets:
        calibs.setdefault(t["calib"], calib_text(t["K"], t["width"], t["height"]))
        entry = {"rgb": t["rgb"], "depth": t["sparse"], "gt": t["gt"], "K": t["calib"]}
        split_json[t["split"]].append(entry)
        if t.get("selection"):
            s = t["selection"]
            split_json["test"].append({"rgb": s["rgb"], "depth": s["sparse"], "gt": s["gt"], "K": s["K"]})
    for path, text in sorted(calibs.items()):
        files.text(path, text)
    files.json("kitti_dc.json", split_json)


EXPORT = exporter_format(
    __name__,
    title="KITTI depth completion (NLSPN / CompletionFormer kitti_dc.json, devkit val_selection_cropped)",
    layout="{train,val}/<date>_drive_<NNNN>_sync/{image_02/data, proj_depth/{velodyne_raw,groundtruth}/"
    "image_02}/<frame:010d>.png + calib_cam_to_cam.txt; depth_selection/val_selection_cropped/"
    "{image,velodyne_raw,groundtruth_depth,intrinsics}/ (val); kitti_dc.json; uint16 PNG, m = v/256",
    holds=("sparse",),
    needs=("sparse",),
    eval_split="val",
    eval_fraction=0.1,
)
