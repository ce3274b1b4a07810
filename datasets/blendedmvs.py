"""BlendedMVS (Yao et al., CVPR 2020), low-resolution set (768x576).

Published layout::

    <PID>/blended_images/<8d>.jpg            RGB (``<8d>_masked.jpg`` are skipped)
    <PID>/rendered_depth_maps/<8d>.pfm       float32 PFM, metres-free scene units, z-depth, 0 = none
    <PID>/cams/<8d>_cam.txt                  "extrinsic" 4x4 camera_from_world, "intrinsic" 3x3 K,
                                             then depth_min depth_interval [depth_num depth_max]
    training_list.txt / validation_list.txt  one PID per line (``--split train|val``)

Scenes are reconstructions in arbitrary scale, so depth is in the scene's units (recorded as
``depth_units`` in spec.json); the paper uses it for relative supervision all the same.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from datasets.base import (
    FrameData,
    SourceFrame,
    importer_format,
    layout_error,
    listed_path,
    read_image,
    read_pfm,
    read_text,
    require_file,
)

NAME = "blendedmvs"
SPLIT_FILES = {"train": "training_list.txt", "val": "validation_list.txt"}


def read_cam(path: str | Path) -> tuple[np.ndarray, np.ndarray]:
    """``(K, camera_from_world)`` of an MVSNet-style ``*_cam.txt``."""
    path = require_file(NAME, path, "camera file")
    tokens = read_text(NAME, path, "camera file").split()
    try:
        e = tokens.index("extrinsic")
        i = tokens.index("intrinsic")
        ext = np.array(tokens[e + 1 : e + 17], dtype=np.float64).reshape(4, 4)
        K = np.array(tokens[i + 1 : i + 10], dtype=np.float64).reshape(3, 3)
    except (ValueError, IndexError):
        raise layout_error(
            NAME, path, "expected 'extrinsic' + 16 numbers and 'intrinsic' + 9 numbers"
        ) from None
    return K, ext


def scan(src: Path, split: str | None, options: dict) -> list[SourceFrame]:
    if split and split != "all":
        listing = require_file(NAME, src / SPLIT_FILES[split], "split list")
        pids = [line.strip() for line in read_text(NAME, listing, "split list").splitlines() if line.strip()]
        pids = [listed_path(NAME, src, listing, pid).relative_to(src).as_posix() for pid in pids]
    else:
        pids = sorted(p.name for p in src.iterdir() if (p / "blended_images").is_dir())
    if not pids:
        raise layout_error(NAME, src, "no <PID>/blended_images folder")
    frames = []
    for pid in pids:
        for img in sorted((src / pid / "blended_images").glob("*.jpg")):
            if img.stem.endswith("_masked"):
                continue
            files = {
                "rgb": img,
                "depth": src / pid / "rendered_depth_maps" / f"{img.stem}.pfm",
                "intrinsics": src / pid / "cams" / f"{img.stem}_cam.txt",
            }
            frames.append(SourceFrame.found(NAME, f"{pid}/{img.stem}", files, of=f"for {pid}/{img.name}"))
    return frames


def load(src: SourceFrame) -> FrameData:
    rgb = read_image(NAME, src.files["rgb"], "blended image")
    z = read_pfm(NAME, src.files["depth"], hw=rgb.shape[:2])
    K, cam_from_world = read_cam(src.files["intrinsics"])
    return FrameData(
        rgb=rgb,
        z_depth=z,
        K=K,
        world_from_camera=np.linalg.inv(cam_from_world),
        extra={"depth_encoding": "PFM float32 z-depth", "depth_units": "scene units (arbitrary scale)"},
    )


FORMAT = importer_format(
    __name__,
    title="BlendedMVS low-res (768x576; rendered depth of textured meshes)",
    layout="<PID>/{blended_images/NNNNNNNN.jpg,rendered_depth_maps/NNNNNNNN.pfm,cams/NNNNNNNN_cam.txt}",
    splits=("all", "train", "val"),
    role="train",
)
