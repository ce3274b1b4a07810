"""Redwood indoor RGB-D scans (Choi, Zhou and Koltun, CVPR 2015), PrimeSense Carmine.

Published layout (as in Open3D's sample data)::

    color/<5d>.jpg     RGB 640x480 (also accepted: image/, rgb/)
    depth/<5d>.png     uint16, millimetres, 0 = none
    rgbd.match         optional: "depth/<5d>.png color/<5d>.jpg" per line

Without ``rgbd.match`` frames pair in sorted order (the counts must agree). Intrinsics are the
PrimeSense defaults 525, 525, 319.5, 239.5 (the sequences ship none); option ``intrinsics``
overrides.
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
    option_intrinsics,
    png_depth_m,
    read_rgb_and_depth,
    read_text,
)
from frameio.camera import intrinsics

NAME = "redwood"
DEPTH_SCALE = 0.001
K_PRIMESENSE = intrinsics(525.0, 525.0, 319.5, 239.5)


def decode_depth(raw: np.ndarray) -> np.ndarray:
    """Redwood depth PNG values (millimetres) -> metres."""
    return png_depth_m(raw, DEPTH_SCALE)


def pairs(src: Path) -> list[tuple[Path, Path]]:
    """(depth, colour) file pairs of a Redwood folder."""
    match = src / "rgbd.match"
    if match.is_file():
        out = []
        for n, line in enumerate(read_text(NAME, match, "rgbd.match").splitlines(), 1):
            p = line.split()
            if not p:
                continue
            if len(p) < 2:
                raise layout_error(
                    NAME,
                    match,
                    f"line {n}: expected '<depth file> <colour file>', found {line.strip()[:60]!r}",
                )
            pair = (listed_path(NAME, src, match, p[0]), listed_path(NAME, src, match, p[1]))
            for role, path in zip(("depth", "colour"), pair):
                if not path.is_file():  # named with the index line that lists it
                    raise layout_error(NAME, match, f"line {n}: {role} file {path} not found")
            out.append(pair)
        if not out:
            raise layout_error(NAME, match, "lists no '<depth file> <colour file>' pair")
        return out
    depth = sorted((src / "depth").glob("*.png"))
    colour_dir = next((src / d for d in ("color", "image", "rgb") if (src / d).is_dir()), None)
    if not depth or colour_dir is None:
        raise layout_error(NAME, src, "no depth/*.png with color/ (or image/, rgb/) beside it")
    colour = sorted(p for p in colour_dir.iterdir() if p.suffix.lower() in (".jpg", ".jpeg", ".png"))
    if len(colour) != len(depth):
        raise layout_error(NAME, colour_dir, f"{len(colour)} colour images for {len(depth)} depth images")
    return list(zip(depth, colour))


def scan(src: Path, split: str | None, options: dict) -> list[SourceFrame]:
    K, origin = option_intrinsics(options, K_PRIMESENSE)
    frames = []
    for d, c in pairs(src):
        for role, p in (("depth", d), ("rgb", c)):
            if not p.is_file():
                raise layout_error(NAME, p, f"{role} file not found")
        frames.append(
            SourceFrame(d.stem, {"rgb": str(c), "depth": str(d)}, {"K": K.tolist(), "K_origin": origin})
        )
    return frames


def load(src: SourceFrame) -> FrameData:
    rgb, raw = read_rgb_and_depth(NAME, src, "colour image", "depth PNG")
    return FrameData(
        rgb=rgb,
        z_depth=decode_depth(raw),
        K=np.array(src.meta["K"]),
        extra={"depth_encoding": "uint16 PNG, millimetres", "intrinsics_from": src.meta["K_origin"]},
    )


FORMAT = importer_format(
    __name__,
    title="Redwood indoor RGB-D (PrimeSense, millimetre PNG)",
    layout="{color/*.jpg,depth/*.png (uint16 mm)} [+ rgbd.match]",
    role="raw",
)
