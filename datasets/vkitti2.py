"""Virtual KITTI 2 (Cabon et al., 2020).

Published layout (``vkitti_2.0.3_{rgb,depth,textgt}.tar``, extracted into one folder or side by
side)::

    Scene<NN>/<variation>/frames/rgb/Camera_<c>/rgb_<5d>.jpg        RGB 1242x375
    Scene<NN>/<variation>/frames/depth/Camera_<c>/depth_<5d>.png    uint16, centimetres, z-depth
    Scene<NN>/<variation>/intrinsic.txt   "frame cameraID K[0,0] K[1,1] K[0,2] K[1,2]" + one row each
    Scene<NN>/<variation>/extrinsic.txt   "frame cameraID r1,1 ... t3 0 0 0 1": camera_from_world

Depth 65535 (655.35 m, the far clip) is the sky: mask 0.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from datasets.base import (
    FrameData,
    SourceFrame,
    importer_format,
    layout_error,
    png_depth_m,
    read_rgb_and_depth,
    read_text,
)
from frameio.camera import intrinsics

NAME = "vkitti2"
SKY_CODE = 65535
DEPTH_SCALE = 0.01
"""Metres per PNG unit (centimetres)."""


def _roots(src: Path) -> list[Path]:
    return [src] + [src / f"vkitti_2.0.3_{k}" for k in ("rgb", "depth", "textgt")]


def _find(src: Path, rel: Path) -> Path | None:
    return next((r / rel for r in _roots(src) if (r / rel).exists()), None)


def _table(path: Path, n_values: int) -> dict[tuple[int, int], list[float]]:
    rows = {}
    lines = read_text(NAME, path, path.name).splitlines()
    for line in lines[1:]:
        parts = line.split()
        if not parts:
            continue
        if len(parts) != 2 + n_values:
            raise layout_error(NAME, path, f"expected {2 + n_values} columns per row, got {len(parts)}")
        rows[(int(parts[0]), int(parts[1]))] = [float(x) for x in parts[2:]]
    return rows


def scan(src: Path, split: str | None, options: dict) -> list[SourceFrame]:
    images = sorted(
        {
            p.relative_to(r)
            for r in _roots(src)
            if r.is_dir()
            for p in r.glob("Scene*/*/frames/rgb/Camera_*/rgb_*.jpg")
        }
    )
    if not images:
        raise layout_error(NAME, src, "no Scene*/<variation>/frames/rgb/Camera_*/rgb_*.jpg")
    frames = []
    for rel in images:
        scene_var = rel.parents[3]
        cam = int(rel.parent.name.split("_")[1])
        index = int(rel.stem.split("_")[1])
        depth_rel = scene_var / "frames" / "depth" / rel.parent.name / f"depth_{index:05d}.png"
        depth = _find(src, depth_rel)
        intr = _find(src, scene_var / "intrinsic.txt")
        if depth is None:
            raise layout_error(NAME, src / depth_rel, f"depth for {rel} not found")
        if intr is None:
            raise layout_error(NAME, src / scene_var / "intrinsic.txt", "intrinsics file not found")
        files = {"rgb": str(_find(src, rel)), "depth": str(depth), "intrinsics": str(intr)}
        extr = _find(src, scene_var / "extrinsic.txt")
        if extr is not None:
            files["extrinsics"] = str(extr)
        frames.append(SourceFrame(str(rel.with_suffix("")), files, {"camera": cam, "frame": index}))
    return frames


def load(src: SourceFrame) -> FrameData:
    rgb, raw = read_rgb_and_depth(NAME, src, "RGB image", "depth PNG")
    key = (src.meta["frame"], src.meta["camera"])
    table = _table(Path(src.files["intrinsics"]), 4)
    if key not in table:
        raise layout_error(NAME, src.files["intrinsics"], f"no row for frame {key[0]} camera {key[1]}")
    K = intrinsics(*table[key])
    pose = None
    if "extrinsics" in src.files:
        ext = _table(Path(src.files["extrinsics"]), 16)
        if key in ext:
            pose = np.linalg.inv(np.array(ext[key]).reshape(4, 4))
    return FrameData(
        rgb=rgb,
        z_depth=png_depth_m(raw, DEPTH_SCALE),
        valid=(raw > 0) & (raw != SKY_CODE),
        K=K,
        world_from_camera=pose,
        extra={"depth_encoding": "uint16 PNG, centimetres; 65535 = sky"},
    )


FORMAT = importer_format(
    __name__,
    title="Virtual KITTI 2 (all scenes, variations and cameras; sky masked)",
    layout="Scene*/<variation>/frames/{rgb/Camera_*/rgb_NNNNN.jpg,"
    "depth/Camera_*/depth_NNNNN.png (uint16 cm)} "
    "+ <variation>/intrinsic.txt",
    role="train",
)
