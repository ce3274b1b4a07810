"""ZJUL5 (DELTAR, Li et al., ECCV 2022): an ST VL53L5CX 8x8 zone sensor beside an RGB-D camera.

Published layout (``data/ZJUL5`` of the DELTAR release)::

    ZJUL5/data.json              {"test": [{"filename": "<scene>/<timestamp>.h5"}, ...]}
    ZJUL5/<scene>/<timestamp>.h5 one frame: rgb (480, 640, 3) uint8, depth (480, 640) float metres,
                                 hist_data (64, 2) float: per zone the fitted distance mean and
                                 sigma in metres, fr (64, 4): zone rectangles (y0, x0, y1, x1) in
                                 image pixels, mask (64,) bool: zone has a valid return

The DELTAR loader's intrinsics: fx 611.2, fy 609.6, cx 323.4, cy 244.9. Without ``data.json``
every ``*.h5`` under SRC is imported. ``dtof/native.npz``: each valid zone's mean distance at
its rectangle's centre pixel (confidence 1), plus ``hist_data``, ``fr`` and ``zone_mask`` as
published. The L5 reports distance along the zone's ray; DELTAR uses it as z-depth, and so do we.
Option ``intrinsics`` (``fx,fy,cx,cy``) replaces the loader's camera.

Valid ground truth: ``0.001 m < depth < 10 m``, DELTAR's evaluation to the letter
(``evaluate.py``: ``valid_mask = (gt > args.min_depth) & (gt < args.max_depth)``, with
``configs/test_zjuL5.txt``'s ``--min_depth 1e-3 --max_depth 10``); farther depths are written as
none in ``mask.png``, since ``dtof eval`` scores exactly the mask. Options ``min_depth`` /
``max_depth`` (metres, ``max_depth=none`` for no cap) change the range. The zones'
``dtof/native.npz`` input is not capped (DELTAR feeds every masked zone).

Export (``dtof export zjul5 SRC --zones dtof/<preset>``) writes the same layout from a flash zone
sensor's measurement (``dtof simulate --sensor vl53l5cx_8x8``): ``<split folder>/NNNNNN.h5`` with
``rgb``, ``depth`` (ground truth, float32, 0 = none), ``hist_data`` (each zone's first target:
distance and range sigma in metres, 0 where invalid), ``fr`` (int64 ``y0, x0, y1, x1``, end
exclusive: the zone's rectangle of the sensor's zone grid projected into the image on the plane
z_sensor = the frame's median valid zone distance, with the sensor-to-camera extrinsics), ``mask``
(bool: status 5 or 9 with a positive distance and sigma), zones in row-major order as DELTAR's
``get_hist_parallel`` builds them; and ``data.json`` with "test" (and "train") lists.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from datasets.base import (
    DepthRange,
    FrameData,
    SourceFrame,
    check_depth_array,
    importer_format,
    layout_error,
    native_input,
    option_intrinsics,
    read_h5,
    read_split_listing,
)
from datasets.export import exporter_format
from frameio.camera import intrinsics

NAME = "zjul5"
K_ZJUL5 = intrinsics(611.2, 609.6, 323.4, 244.9)
OPTIONS = {
    "intrinsics": "fx,fy,cx,cy instead of the DELTAR loader's camera (e.g. for frames dtof export wrote)",
    **DepthRange.OPTIONS,
}
VALID_RANGE = DepthRange(1e-3, 10.0)
"""DELTAR's evaluation range (``configs/test_zjuL5.txt``: ``--min_depth 1e-3 --max_depth 10``)."""


def scan(src: Path, split: str | None, options: dict) -> list[SourceFrame]:
    K, origin = option_intrinsics(options, K_ZJUL5)
    depth_range = VALID_RANGE.from_options(NAME, options)
    listing = src / "data.json"
    if listing.is_file():
        paths = read_split_listing(NAME, src, listing, split or "test")
    else:
        paths = sorted(src.rglob("*.h5"))
    frames = []
    for p in paths:
        if not p.is_file():
            raise layout_error(NAME, p, "frame file listed in data.json not found")
        meta = {"K": K.tolist(), "K_origin": origin, "depth_range_m": depth_range}
        frames.append(SourceFrame(str(p.relative_to(src).with_suffix("")), {"h5": str(p)}, meta))
    return frames


def zone_centres(fr: np.ndarray) -> np.ndarray:
    """Centre pixels (u, v) of zone rectangles ``fr`` = (y0, x0, y1, x1), end exclusive."""
    fr = np.asarray(fr, dtype=np.float64)
    return np.stack([(fr[:, 1] + fr[:, 3] - 1) / 2, (fr[:, 0] + fr[:, 2] - 1) / 2], axis=1)


def load(src: SourceFrame) -> FrameData:
    path = src.files["h5"]
    d = read_h5(NAME, path, ("rgb", "depth", "hist_data", "fr", "mask"))
    rgb = np.asarray(d["rgb"])
    if rgb.ndim != 3 or rgb.shape[2] != 3 or rgb.dtype != np.uint8:
        raise layout_error(NAME, path, f"key 'rgb' must be HxWx3 uint8, got {rgb.dtype} {rgb.shape}")
    hw = rgb.shape[:2]
    depth = check_depth_array(NAME, path, d["depth"], hw, "key 'depth'")
    hist, fr, zmask = np.asarray(d["hist_data"]), np.asarray(d["fr"]), np.asarray(d["mask"]).reshape(-1)
    n = zmask.size
    if hist.shape != (n, 2) or fr.shape != (n, 4):
        raise layout_error(
            NAME, path, f"keys hist_data {hist.shape} / fr {fr.shape} must be ({n}, 2) / ({n}, 4)"
        )
    zmask = zmask.astype(bool) & np.isfinite(hist[:, 0]) & (hist[:, 0] > 0)
    uv = np.round(zone_centres(fr)).astype(np.int64)
    inside = zmask & (uv[:, 0] >= 0) & (uv[:, 0] < hw[1]) & (uv[:, 1] >= 0) & (uv[:, 1] < hw[0])
    sparse = np.zeros(hw, np.float32)
    conf = np.zeros(hw, np.float32)
    sparse[uv[inside, 1], uv[inside, 0]] = hist[inside, 0]
    conf[uv[inside, 1], uv[inside, 0]] = 1.0
    native = native_input(
        sparse,
        conf,
        "ST VL53L5CX 8x8",
        hist_data=hist.astype(np.float32),
        fr=fr.astype(np.int32),
        zone_mask=zmask,
        zone_pixel_uv=uv.astype(np.int32),
    )
    return FrameData(
        rgb=rgb.copy(),
        z_depth=depth.astype(np.float32),
        depth_range=VALID_RANGE.of_frame(src.meta),
        K=np.array(src.meta.get("K", K_ZJUL5)),
        native=native,
        extra={
            "depth_encoding": "HDF5 float metres",
            "zones": int(n),
        },
    )


FORMAT = importer_format(
    __name__,
    title="ZJUL5 (DELTAR): VL53L5CX 8x8 zones + RGB-D ground truth",
    layout="ZJUL5/data.json + <scene>/<timestamp>.h5 with keys rgb, depth, hist_data (64x2), fr (64x4),"
    " mask (64)",
    splits=("test",),
    options=OPTIONS,
    changes=("ground truth outside DELTAR's evaluation range 0.001 m < depth < 10 m is invalid",),
)


# --------------------------------------------------------------------------- export

VALID_STATUS = (5, 9)
"""VL53L5CX target status codes of a valid range (5; 9 = valid with a large pulse)."""
FALLBACK_PLANE_M = 1.0
"""Plane the zone grid is projected on when a frame has no valid zone, metres."""


def zone_records(m: dict, K: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray, float]:
    """``hist_data`` (n, 2) float32, ``fr`` (n, 4) int64, ``mask`` (n,) bool of a flash zone
    sensor's measurement ``m`` (``frameio.read_measurement``) in the image of intrinsics ``K``, and
    the distance (metres, sensor z) of the plane the rectangles are projected on."""
    d = np.asarray(m["target_distance_m"], np.float64)[:, :, 0]
    s = np.asarray(m["target_sigma_m"], np.float64)[:, :, 0]
    status = np.asarray(m["target_status"])[:, :, 0]
    rows, cols = d.shape
    valid = np.isin(status, VALID_STATUS) & np.isfinite(d) & (d > 0) & np.isfinite(s) & (s > 0)
    Kz = np.asarray(m["sensor_K"], np.float64)
    T = np.asarray(m["camera_from_sensor"], np.float64)
    # plane of the rectangles: sensor z of the valid zones' centre points (range along the centre ray)
    u, v = np.meshgrid(np.arange(cols, dtype=float), np.arange(rows, dtype=float))
    rays = np.stack([(u - Kz[0, 2]) / Kz[0, 0], (v - Kz[1, 2]) / Kz[1, 1], np.ones_like(u)], axis=-1)
    z_centre = d / np.linalg.norm(rays, axis=-1)
    plane = float(np.median(z_centre[valid])) if valid.any() else FALLBACK_PLANE_M
    # zone (r, c) spans u in [c - 0.5, c + 0.5], v in [r - 0.5, r + 0.5] of the zone grid
    cu, cv = np.meshgrid(np.arange(cols + 1) - 0.5, np.arange(rows + 1) - 0.5)
    corners = np.stack([(cu - Kz[0, 2]) / Kz[0, 0] * plane, (cv - Kz[1, 2]) / Kz[1, 1] * plane], axis=-1)
    P = np.concatenate([corners, np.full(cu.shape + (1,), plane)], axis=-1) @ T[:3, :3].T + T[:3, 3]
    # rounded to 1e-6 px first, so that a corner exactly on a pixel border stays on it
    px = np.round(K[0, 0] * P[..., 0] / P[..., 2] + K[0, 2], 6)
    py = np.round(K[1, 1] * P[..., 1] / P[..., 2] + K[1, 2], 6)
    fr = np.zeros((rows, cols, 4), np.int64)
    for r in range(rows):
        for c in range(cols):
            xs, ys = px[r : r + 2, c : c + 2], py[r : r + 2, c : c + 2]
            # pixel i covers [i - 0.5, i + 0.5): the rectangle's pixels, end exclusive
            fr[r, c] = [
                np.floor(ys.min() + 0.5),
                np.floor(xs.min() + 0.5),
                np.floor(ys.max() + 0.5),
                np.floor(xs.max() + 0.5),
            ]
    hist = np.stack([np.where(valid, d, 0.0), np.where(valid, s, 0.0)], axis=-1).astype(np.float32)
    return hist.reshape(-1, 2), fr.reshape(-1, 4), valid.reshape(-1), plane


def export_assign(frames: list, settings: dict) -> list[dict]:
    from datasets.export import split_frames

    return [
        {"split": split, "file": f"dtof_{split}/{info.index:06d}.h5", "K": np.asarray(info.K).tolist()}
        for info, split in zip(frames, split_frames(frames, settings, "test"))
    ]


def export_write(files, frame, target: dict, settings: dict) -> dict:
    from datasets.export import ExportError

    hist, fr, mask, plane = zone_records(frame.zones, frame.K)
    n = int(round(np.sqrt(mask.size)))
    if n * n != mask.size:
        raise ExportError(
            f"{frame.zones_path}: a {mask.size}-zone grid; DELTAR's loader needs a square grid (8x8)"
        )
    files.h5(
        target["file"],
        {
            "rgb": frame.rgb,
            "depth": frame.z_depth.astype(np.float32),
            "hist_data": hist,
            "fr": fr,
            "mask": mask,
        },
    )
    warnings = []
    if frame.rgb.shape[:2] != (480, 640):
        warnings.append("frames not 640x480: DELTAR's patch_info_from_rect_data pads against 480 and 640")
    if n != 8:
        warnings.append(f"{n}x{n} zones: DELTAR is configured for 8x8 (zone_num)")
    return {
        "counts": {"gt_pixels": int(np.count_nonzero(frame.z_depth)), "zones_valid": int(mask.sum())},
        "zone_plane_m": plane,
        "warnings": warnings,
    }


def export_finish(files, targets: list[dict], records: list[dict], settings: dict) -> None:
    listing: dict[str, list] = {}
    for t in targets:
        listing.setdefault(t["split"], []).append({"filename": t["file"]})
    files.json(
        "data.json",
        {"test": listing.get("test", []), **({"train": listing["train"]} if "train" in listing else {})},
    )


EXPORT = exporter_format(
    __name__,
    title="ZJUL5 / DELTAR (VL53L5CX 8x8 zones): DELTAR's src/dataloader/zjuL5.py",
    layout="data.json + dtof_<split>/NNNNNN.h5 with rgb (HxWx3 uint8), depth (HxW float32 m), "
    "hist_data (64x2 float32), fr (64x4 int64 y0,x0,y1,x1), mask (64 bool)",
    holds=("zones",),
    needs=("zones",),
    eval_split="test",
    eval_fraction=1.0,
)
