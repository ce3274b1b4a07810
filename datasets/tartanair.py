"""TartanAir v1 (Wang et al., IROS 2020), left camera.

Published layout (one zip per environment and difficulty, extracted)::

    <env>/<Easy|Hard>/P<3d>/image_left/<6d>_left.png          RGB 640x480
                           /depth_left/<6d>_left_depth.npy    float32 (480, 640), metres, z-depth
                           /pose_left.txt                     tx ty tz qx qy qz qw per frame (NED)

Intrinsics (all environments): fx = fy = 320, cx = 320, cy = 240. The sky is a sphere at a large
distance (about 10 km), so depths beyond :data:`SKY_DEPTH_M` are marked as sky (mask 0).
Poses are the NED body frame (x forward, y right, z down); camera.json gets the OpenCV camera
(x right, y down, z forward) in that world frame.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from datasets.base import (
    FrameData,
    SourceFrame,
    importer_format,
    layout_error,
    read_image,
    read_npy,
    read_number_rows,
)
from frameio.camera import intrinsics

NAME = "tartanair"
K_TARTANAIR = intrinsics(320.0, 320.0, 320.0, 240.0)
SKY_DEPTH_M = 1000.0
"""Depths at or beyond this are the sky sphere."""
NED_FROM_OPENCV = np.array([[0, 0, 1], [1, 0, 0], [0, 1, 0]], dtype=np.float64)
"""Columns: the OpenCV camera axes x, y, z expressed in the NED body frame."""


def quat_to_matrix(qx: float, qy: float, qz: float, qw: float) -> np.ndarray:
    """Rotation matrix of a unit quaternion (x, y, z, w)."""
    q = np.array([qw, qx, qy, qz], dtype=np.float64)
    w, x, y, z = q / np.linalg.norm(q)
    return np.array(
        [
            [1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
            [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
            [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)],
        ]
    )


def scan(src: Path, split: str | None, options: dict) -> list[SourceFrame]:
    seqs = sorted({p.parent for p in src.rglob("image_left") if p.is_dir()})
    if (src / "image_left").is_dir():
        seqs = sorted(set(seqs) | {src})
    if not seqs:
        raise layout_error(NAME, src, "no P*/image_left folder")
    frames = []
    for seq in seqs:
        images = sorted((seq / "image_left").glob("*_left.png"))
        poses = None
        pose_file = seq / "pose_left.txt"
        if pose_file.is_file():
            poses = read_number_rows(NAME, pose_file, 7, "pose_left.txt")
            if poses.shape != (len(images), 7):
                raise layout_error(
                    NAME, pose_file, f"expected {len(images)} lines of 7 numbers, got {poses.shape}"
                )
        for i, img in enumerate(images):
            stem = img.stem[: -len("_left")]
            depth = seq / "depth_left" / f"{stem}_left_depth.npy"
            if not depth.is_file():
                raise layout_error(NAME, depth, f"depth for {img.name} not found")
            rel = str(img.relative_to(src).with_suffix("")) if seq != src else f"image_left/{img.stem}"
            meta = {"pose": poses[i].tolist()} if poses is not None else {}
            frames.append(SourceFrame(rel, {"rgb": str(img), "depth": str(depth)}, meta))
    return frames


def load(src: SourceFrame) -> FrameData:
    rgb = read_image(NAME, src.files["rgb"], "image_left PNG")
    z = read_npy(NAME, src.files["depth"], "depth_left", rgb.shape[:2])
    pose = None
    if "pose" in src.meta:
        tx, ty, tz, qx, qy, qz, qw = src.meta["pose"]
        pose = np.eye(4)
        pose[:3, :3] = quat_to_matrix(qx, qy, qz, qw) @ NED_FROM_OPENCV
        pose[:3, 3] = (tx, ty, tz)
    z = z.astype(np.float32)
    valid = np.isfinite(z) & (z > 0) & (z < SKY_DEPTH_M)
    return FrameData(
        rgb=rgb,
        z_depth=z,
        valid=valid,
        K=K_TARTANAIR,
        world_from_camera=pose,
        extra={"depth_encoding": "float32 npy, metres", "sky": f">= {SKY_DEPTH_M} m"},
    )


FORMAT = importer_format(
    __name__,
    title="TartanAir v1 (left camera; 640x480; sky sphere masked)",
    layout="<env>/<Easy|Hard>/P*/image_left/NNNNNN_left.png + depth_left/NNNNNN_left_depth.npy (float32 m)",
    role="train",
)
