"""The RGB-D sample folder of Open3D's test data (``real-samples/rgbd-open3d``): one or more
frames in each of four published encodings, flattened into one folder.

Layout::

    color/<5d>.jpg, depth/<5d>.png, rgbd.match   Redwood (uint16 mm)            -> redwood/<5d>
    other_formats/TUM_color.png, TUM_depth.png   TUM (uint16, m = v / 5000)     -> tum
    other_formats/SUN_color.jpg, SUN_depth.png   SUN RGB-D (bit-rotated mm)      -> sun_rgbd
    other_formats/NYU_color.ppm, NYU_depth.pgm   NYU raw (little-endian disparity) -> nyu_raw

Each part is decoded by its format's own decoder (``redwood``, ``tum``, ``sun_rgbd``,
``nyu_raw``). The folder ships no intrinsics; the values are those its README gives per source.
Any part that is absent is skipped; a folder with none of them is a layout error.

The NYU pair is raw Kinect data, its depth in the *depth* camera's pixels (the README says so):
it is registered into the RGB camera exactly as the ``nyu_raw`` importer does
(:func:`datasets.nyu_raw.register_to_rgb`: the NYU toolbox calibration, z-buffer, no blending
across edges), so its ``camera.json`` K (the toolbox RGB camera, 0-based) fits its depth. The
other parts are already registered by their sensors' drivers.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from datasets import nyu_raw, redwood, sun_rgbd, tum
from datasets.base import (
    FrameData,
    SourceFrame,
    importer_format,
    layout_error,
    read_rgb_and_depth,
)
from frameio.camera import intrinsics

NAME = "rgbd_open3d"
OTHER = {
    "tum": ("TUM_color.png", "TUM_depth.png", tum.K_DEFAULT),
    "sun_rgbd": ("SUN_color.jpg", "SUN_depth.png", intrinsics(519.0, 519.0, 320.0, 240.0)),
    "nyu_raw": ("NYU_color.ppm", "NYU_depth.pgm", nyu_raw.K_NYU_RGB),
}


def scan(src: Path, split: str | None, options: dict) -> list[SourceFrame]:
    frames = []
    if (src / "depth").is_dir():
        for d, c in redwood.pairs(src):
            frames.append(
                SourceFrame(
                    f"redwood/{d.stem}",
                    {"rgb": str(c), "depth": str(d)},
                    {"kind": "redwood", "K": redwood.K_PRIMESENSE.tolist()},
                )
            )
    for kind, (c, d, K) in OTHER.items():
        cp, dp = src / "other_formats" / c, src / "other_formats" / d
        if cp.is_file() and dp.is_file():
            frames.append(
                SourceFrame(kind, {"rgb": str(cp), "depth": str(dp)}, {"kind": kind, "K": K.tolist()})
            )
    if not frames:
        raise layout_error(NAME, src, "none of color/+depth/ or other_formats/{TUM,SUN,NYU}_* found")
    return frames


def load(src: SourceFrame) -> FrameData:
    kind = src.meta["kind"]
    read_depth = nyu_raw.read_pgm16_le if kind == "nyu_raw" else None
    rgb, raw = read_rgb_and_depth(NAME, src, f"{kind} colour image", f"{kind} depth PNG", read_depth)
    decode = {
        "redwood": redwood.decode_depth,
        "tum": tum.decode_depth,
        "sun_rgbd": sun_rgbd.decode_depth,
        "nyu_raw": nyu_raw.decode_depth,
    }[kind]
    z = decode(raw)
    extra = {"encoding_of": kind, "registered_to_rgb": True}
    if kind == "nyu_raw":
        if raw.shape != (nyu_raw.HEIGHT, nyu_raw.WIDTH):
            raise layout_error(
                NAME,
                src.files["depth"],
                f"NYU depth is {raw.shape[1]}x{raw.shape[0]}; the toolbox calibration is for "
                f"{nyu_raw.WIDTH}x{nyu_raw.HEIGHT} frames",
            )
        z = nyu_raw.register_to_rgb(z, np.array(src.meta["K"]))
        extra["registration"] = "nyu_raw.register_to_rgb: NYU toolbox camera_params.m, z-buffer"
        extra["rgb_distortion_opencv"] = nyu_raw.DIST_NYU_RGB.tolist()
    return FrameData(rgb=rgb, z_depth=z, K=np.array(src.meta["K"]), extra=extra)


FORMAT = importer_format(
    __name__,
    title="Open3D RGB-D samples (Redwood, TUM, SUN RGB-D, NYU raw in one folder)",
    layout="{color/,depth/,rgbd.match} and/or other_formats/{TUM,SUN,NYU}_{color,depth}.*",
    role="raw",
    changes=("the NYU frame registered into the RGB camera; NYU and SUN decoders of this session",),
)
