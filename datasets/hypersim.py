"""Hypersim (Roberts et al., ICCV 2021), each scene with its own camera.

Published layout (one zip per scene, extracted)::

    ai_<VVV>_<NNN>/images/scene_cam_<XX>_final_preview/frame.<IIII>.tonemap.jpg       RGB 1024x768
    ai_<VVV>_<NNN>/images/scene_cam_<XX>_geometry_hdf5/frame.<IIII>.depth_meters.hdf5  key "dataset"
    metadata_images_split_scene_v1.csv  (optional, from the Hypersim repository: the split)
    metadata_camera_parameters.csv      (the per-scene camera table, see below)

``depth_meters`` is the Euclidean distance from the camera centre in metres (float16), NaN where
no geometry is hit (windows to the void).

**The camera.** Many scenes (284 of the 482 rows of the table) were rendered with V-Ray's
tilt-shift parameters, not with the standard camera (60 degrees horizontal field of view,
principal point at the image centre). The camera table ``metadata_camera_parameters.csv``
(:data:`CAMERA_TABLE_PUBLISHED`) gives each scene's ``M_cam_from_uv``: the camera-space ray
direction of a pixel is ``d = M_cam_from_uv @ (u, v, 1)`` with ``u`` in [-1, 1] from the left
edge of the left pixel to the right edge of the right pixel, ``v`` in [-1, 1] from the bottom edge
to the top edge, and Hypersim's camera looking down its -z axis (x right, y up). For OpenCV pixel
indices ``(x, y)`` (centres at integers, y down) of a ``W`` x ``H`` image::

    u = (2 x + 1) / W - 1,   v = 1 - (2 y + 1) / H

A tilt-shift camera is still a pinhole camera, but its image plane is turned against the camera
body (``M_cam_from_uv[2, 0..1]`` non-zero: the z part of a ray depends on the pixel). So the
importer writes the exact pinhole of the image plane: ``K`` (upper triangular, from an RQ
decomposition of the ray map) and the rotation from that pinhole frame to the Hypersim camera's
own frame (OpenCV axes) as ``world_from_camera`` (the scene's camera poses in ``_detail/`` are
not imported, so "world" is the camera body of that image). ``z_depth`` is the planar distance
along that pinhole's optical axis, ``z = r / |K^-1 (x, y, 1)|``; back-projecting it with ``K`` and
``world_from_camera`` puts every pixel at ``r`` along the scene's own ray. A camera whose pixel
grid is sheared in its image plane (31 scenes: both a horizontal and a vertical tilt) needs a
skewed K and is refused by name (``skewed_cameras=skip`` leaves those scenes out).

Options: ``camera_table=PATH`` (default: ``SRC/metadata_camera_parameters.csv``, then ``SRC``'s
parent, as the split CSV); ``skewed_cameras=refuse|skip``. Without the table, a scene known to have
a non-standard camera (:data:`NON_STANDARD_SCENES`) is refused; the others get the standard camera.
"""

from __future__ import annotations

import csv
import io
import math
import re
from pathlib import Path

import numpy as np

from datasets.base import (
    FrameData,
    SourceFrame,
    check_depth_array,
    importer_format,
    layout_error,
    ray_to_z,
    read_h5,
    read_image,
    read_text,
)
from frameio.camera import intrinsics
from frameio.errors import ConfigError

NAME = "hypersim"
FOV_X_RAD = math.pi / 3
SPLIT_CSV = "metadata_images_split_scene_v1.csv"
CAMERA_TABLE = "metadata_camera_parameters.csv"
CAMERA_TABLE_PUBLISHED = (
    "Apple's ml-hypersim repository, contrib/mikeroberts3000/metadata_camera_parameters.csv"
)
M_COLUMNS = tuple(f"M_cam_from_uv_{i}{j}" for i in range(3) for j in range(3))
"""The 3x3 ray map of a scene, row-major."""
SIZE_COLUMNS = ("settings_output_img_width", "settings_output_img_height")
"""The image size the table's camera was rendered at (pixels)."""
OPTIONS = {
    "camera_table": "PATH of metadata_camera_parameters.csv",
    "skewed_cameras": "refuse (default) or skip: scenes whose pixel grid is sheared",
}
SKEW_TOLERANCE_PX = 1e-3
"""Largest |K[0, 1]| (pixels) written as 0; the sheared scenes have 0.01 px and more, the others
below 1e-12 (round-off of the table)."""
STANDARD_TOLERANCE_PX = 0.01
"""A scene's camera is "standard" when no pixel of the image lands further than this from where
the standard camera puts it (how :data:`NON_STANDARD_SCENES` was derived)."""
OPENCV_FROM_HYPERSIM = np.diag([1.0, -1.0, -1.0])
"""Hypersim camera axes (x right, y up, looking down -z) -> OpenCV (x right, y down, z forward)."""
_DEPTH = re.compile(r"^frame\.(\d{4})\.depth_meters\.hdf5$")

# Scenes of metadata_camera_parameters.csv (ml-hypersim, contrib/mikeroberts3000) whose camera
# moves some pixel of the 1024x768 image by more than STANDARD_TOLERANCE_PX from the standard
# camera; one line per volume: VVV: NNN ... (tests/datasets/test_importers_hypersim_eth3d.py
# re-derives this list from the published table).
_NON_STANDARD = """
007: 005 006 007 008 009
008: 008 009
009: 009
010: 009
012: 002 003 004 005 006 007 008 009 010
013: 001 002 003 006 008 009 010
014: 001 002 003 004 005 008 009
015: 001 002 003 004 005 006 007 008 009 010
016: 001 003 004 005 006 007 008 010
017: 001 002 004 005 007 008 009 010
018: 001 002 003 004 005 006 008 010
019: 001 002 003 004 006 007 008 009
021: 001 002 003 008 009
022: 002 004 005 009 010
023: 001 002 003 004 008 009
024: 001 002 003 004 005 006 007 008 009 011 012 013 014 016 018
026: 001 002 003 004 005 006 007 008 009 011 012 013 015 016
027: 001 003 004 005 006 007 009 010
028: 001 002 003 004 005 006 008
029: 003 004
030: 001 002 003 008 010
031: 001 003 005 006 007 010
032: 002 004 007 008 009
033: 004 005 007 008 010
034: 001 003 005
035: 002 003 004 006 007 009 010
036: 001 002 003 005 006 007 008
037: 001 002 003 004 010
038: 002 003 006 007 009 010
039: 001 002 003 004 005 006 007 008 009
041: 001 002 003 005 007 008 009 010
042: 001 002 003 004 005
043: 003 004 005 006 008 009 010
044: 002 004 005 006 007 008 009 010
045: 001 004 005 006 008
046: 002 003 005 007 008
047: 001 002 003 005 007 009
048: 001 002 003 004 006 007 008 009
050: 001 003 004
051: 001 003 004 005
052: 001 002 003 004 005 006 007 008 009
053: 001 002 003 004 005 006 007 008 009 012 014
054: 001 002 005 006 008 009
055: 003 005 006 007 009
"""
NON_STANDARD_SCENES: frozenset[str] = frozenset(
    f"ai_{vol}_{n}"
    for line in _NON_STANDARD.strip().splitlines()
    for vol, rest in [line.split(":")]
    for n in rest.split()
)
"""Scenes that must not be imported with the standard camera (without the table: refused)."""


class SkewedCamera(ValueError):
    """A camera whose pixel grid is sheared in its image plane (needs K[0, 1] != 0)."""

    def __init__(self, skew_px: float):
        super().__init__(f"its pixel grid is sheared (K[0, 1] = {skew_px:.4g} px)")
        self.skew_px = skew_px


# --------------------------------------------------------------------------- cameras


def hypersim_K(width: int, height: int) -> np.ndarray:
    """The standard Hypersim camera at ``width`` x ``height`` (60 deg horizontal FoV, centred)."""
    f = width / 2 / math.tan(FOV_X_RAD / 2)
    return intrinsics(f, f, width / 2 - 0.5, height / 2 - 0.5)


def uv_from_pixel(width: int, height: int) -> np.ndarray:
    """3x3: OpenCV pixel index ``(x, y, 1)`` (centres at integers, y down) -> Hypersim's
    ``(u, v, 1)`` (u = -1 at the left edge of the left pixel, v = +1 at the top edge)."""
    return np.array(
        [[2.0 / width, 0.0, 1.0 / width - 1.0], [0.0, -2.0 / height, 1.0 - 1.0 / height], [0.0, 0.0, 1.0]]
    )


def rays_from_pixels(M_cam_from_uv: np.ndarray, width: int, height: int) -> np.ndarray:
    """3x3: pixel index ``(x, y, 1)`` -> ray direction (not normalised) in the Hypersim camera's
    frame with OpenCV axes."""
    return OPENCV_FROM_HYPERSIM @ np.asarray(M_cam_from_uv, np.float64) @ uv_from_pixel(width, height)


def pinhole_camera(M_cam_from_uv: np.ndarray, width: int, height: int) -> tuple[np.ndarray, np.ndarray]:
    """The exact pinhole of a scene's camera at ``width`` x ``height``: ``K`` (pixels, OpenCV) and
    ``body_from_camera`` (3x3 rotation: that pinhole's frame -> the Hypersim camera's frame with
    OpenCV axes), so that every pixel's ray is ``body_from_camera @ K^-1 (x, y, 1)`` up to a
    positive factor.

    RQ decomposition of the projective map ray -> pixel. Raises :class:`SkewedCamera` when the
    pixel grid is sheared by more than :data:`SKEW_TOLERANCE_PX` (smaller skew is set to 0), and
    ``ValueError`` for a map that is not finite, singular or mirrored.
    """
    C = rays_from_pixels(M_cam_from_uv, width, height)
    if not np.isfinite(C).all():
        raise ValueError("M_cam_from_uv has non-finite entries")
    det = np.linalg.det(C)
    if not abs(det) > 1e-300:
        raise ValueError("M_cam_from_uv is singular")
    if det < 0:
        raise ValueError("M_cam_from_uv mirrors the image (negative determinant in OpenCV axes)")
    pixel_from_ray = np.linalg.inv(C)
    # RQ via QR of the row-reversed transpose: pixel_from_ray = K @ Q, K upper triangular.
    flip = np.eye(3)[::-1]
    q, r = np.linalg.qr((flip @ pixel_from_ray).T)
    K = flip @ r.T @ flip
    Q = flip @ q.T
    signs = np.diag(np.sign(np.diag(K)))
    K, Q = K @ signs, signs @ Q
    K = K / K[2, 2]
    if abs(K[0, 1]) > SKEW_TOLERANCE_PX:
        raise SkewedCamera(float(K[0, 1]))
    K[0, 1] = 0.0
    K[1, 0] = K[2, 0] = K[2, 1] = 0.0
    return K, Q.T


def tilt_deg(body_from_camera: np.ndarray) -> float:
    """Angle (degrees) between the pinhole's optical axis and the camera body's forward axis."""
    return math.degrees(math.acos(min(1.0, max(-1.0, float(body_from_camera[2, 2])))))


# --------------------------------------------------------------------------- the camera table


def find_camera_table(src: Path, options: dict) -> Path | None:
    """The camera table: ``options["camera_table"]`` (must exist), else ``SRC/`` or ``SRC/../``
    ``metadata_camera_parameters.csv``; None when there is none."""
    if options.get("camera_table") is not None:
        path = Path(str(options["camera_table"]))
        if not path.is_file():
            raise layout_error(NAME, path, f"camera table (--option camera_table) not found; {_published()}")
        return path
    return next((p for p in (src / CAMERA_TABLE, src.parent / CAMERA_TABLE) if p.is_file()), None)


def _published() -> str:
    return f"it is published in {CAMERA_TABLE_PUBLISHED}"


def read_camera_table(path: Path, scenes: set[str]) -> dict[str, dict]:
    """The rows of ``scenes`` in the camera table: scene -> ``{"M_cam_from_uv": 3x3 list,
    "width": px, "height": px}``. Every scene must have a row with numeric values; errors name the
    table, the scene and the column."""
    with io.StringIO(read_text(NAME, path, "camera table"), newline="") as f:
        reader = csv.DictReader(f)
        header = reader.fieldnames or []
        missing = [c for c in ("scene_name", *SIZE_COLUMNS, *M_COLUMNS) if c not in header]
        if missing:
            raise layout_error(NAME, path, f"camera table lacks column(s) {', '.join(missing)}")
        rows = {row["scene_name"]: row for row in reader if row.get("scene_name") in scenes}
    absent = sorted(scenes - set(rows))
    if absent:
        raise layout_error(
            NAME,
            path,
            f"no row for scene(s) {', '.join(absent)} in the camera table; the complete table is in "
            f"{CAMERA_TABLE_PUBLISHED}",
        )
    out = {}
    for scene, row in rows.items():
        values = {}
        for col in (*SIZE_COLUMNS, *M_COLUMNS):
            try:
                values[col] = float(row[col])
            except (TypeError, ValueError):
                raise layout_error(
                    NAME, path, f"scene {scene}: column {col} is {row[col]!r}, not a number"
                ) from None
            if not math.isfinite(values[col]):
                raise layout_error(NAME, path, f"scene {scene}: column {col} is {row[col]!r}, not finite")
        width, height = values[SIZE_COLUMNS[0]], values[SIZE_COLUMNS[1]]
        if width <= 0 or height <= 0:
            raise layout_error(NAME, path, f"scene {scene}: image size {width} x {height} is not positive")
        M = np.array([values[c] for c in M_COLUMNS]).reshape(3, 3)
        out[scene] = {"M_cam_from_uv": M.tolist(), "width": int(round(width)), "height": int(round(height))}
    return out


# --------------------------------------------------------------------------- scan and load


def _check_options(options: dict) -> str:
    unknown = sorted(set(options) - set(OPTIONS))
    if unknown:
        known = "; ".join(f"{k}: {v}" for k, v in OPTIONS.items())
        raise ConfigError(f"{NAME}: unknown option(s) {', '.join(map(repr, unknown))}; options are {known}")
    skewed = str(options.get("skewed_cameras", "refuse"))
    if skewed not in ("refuse", "skip"):
        raise ConfigError(f"{NAME}: option skewed_cameras must be refuse or skip, got {skewed!r}")
    return skewed


def _split_table(src: Path, split: str) -> set[tuple[str, str, int]] | None:
    if split == "all":
        return None
    path = next((p for p in (src / SPLIT_CSV, src.parent / SPLIT_CSV) if p.is_file()), None)
    if path is None:
        raise layout_error(NAME, src / SPLIT_CSV, f"split file needed for --split {split}")
    keep = set()
    with io.StringIO(read_text(NAME, path, "split file"), newline="") as f:
        for row in csv.DictReader(f):
            try:
                public = row["included_in_public_release"].strip().lower() == "true"
                if public and row["split_partition_name"] == split:
                    keep.add((row["scene_name"], row["camera_name"], int(row["frame_id"])))
            except KeyError as exc:
                raise layout_error(NAME, path, f"column {exc} missing") from None
    return keep


def _scene_cameras(src: Path, scenes: list[str], options: dict, skewed: str) -> tuple[dict, Path | None]:
    """scene -> camera record for ``SourceFrame.meta`` (None = standard camera), and the table
    used. Every problem of every scene is found here, before anything is written."""
    table = find_camera_table(src, options)
    if table is None:
        unknown = [s for s in scenes if s in NON_STANDARD_SCENES]
        if unknown:
            raise layout_error(
                NAME,
                src / CAMERA_TABLE,
                f"scene(s) {', '.join(unknown)} have a non-standard (tilt-shift) camera and need the "
                f"camera table {CAMERA_TABLE} (in SRC, SRC's parent or --option camera_table=PATH); "
                f"{_published()}",
            )
        return {s: None for s in scenes}, None
    rows = read_camera_table(table, set(scenes))
    cameras, sheared = {}, []
    for scene in scenes:
        row = rows[scene]
        try:
            pinhole_camera(np.array(row["M_cam_from_uv"]), row["width"], row["height"])
        except SkewedCamera as exc:
            sheared.append(f"{scene} ({exc.skew_px:.3g} px)")
            continue
        except ValueError as exc:
            raise layout_error(NAME, table, f"scene {scene}: camera is not a pinhole camera: {exc}") from None
        cameras[scene] = row
    if sheared and skewed == "refuse":
        raise layout_error(
            NAME,
            table,
            f"scene(s) {', '.join(sheared)}: the camera's pixel grid is sheared, which a K without skew "
            f"cannot express; refused (--option skewed_cameras=skip leaves these scenes out)",
        )
    return cameras, table


def scan(src: Path, split: str | None, options: dict) -> list[SourceFrame]:
    skewed = _check_options(options)
    keep = _split_table(src, split or "all")
    scenes = [src] if src.name.startswith("ai_") else sorted(p for p in src.glob("ai_*") if p.is_dir())
    if not scenes:
        raise layout_error(NAME, src, "no ai_VVV_NNN scene folder")
    found: dict[str, list[tuple[str, dict]]] = {}
    for scene in scenes:
        for geo in sorted((scene / "images").glob("scene_cam_*_geometry_hdf5")):
            cam = geo.name[len("scene_") : -len("_geometry_hdf5")]
            for depth in sorted(geo.glob("frame.*.depth_meters.hdf5")):
                i = int(_DEPTH.match(depth.name).group(1))
                if keep is not None and (scene.name, cam, i) not in keep:
                    continue
                rgb = scene / "images" / f"scene_{cam}_final_preview" / f"frame.{i:04d}.tonemap.jpg"
                if not rgb.is_file():
                    raise layout_error(NAME, rgb, f"tone-mapped preview for {depth.name} not found")
                found.setdefault(scene.name, []).append(
                    (f"{scene.name}/{cam}/frame.{i:04d}", {"rgb": str(rgb), "depth": str(depth)})
                )
    cameras, table = _scene_cameras(src, sorted(found), options, skewed)
    frames = []
    for scene, items in found.items():
        if scene not in cameras:  # sheared camera, skipped on request
            continue
        for source_id, files in items:
            if table is not None:
                files = {**files, "camera_table": str(table)}
            frames.append(SourceFrame(source_id, files, {"scene": scene, "camera": cameras[scene]}))
    return frames


def _camera_of(src: SourceFrame, width: int, height: int) -> tuple[np.ndarray, np.ndarray, dict]:
    """K, body_from_camera and the spec.json record of the frame's camera at its image size."""
    cam = src.meta.get("camera")
    if cam is None:
        return hypersim_K(width, height), np.eye(3), {"source": "standard (60 deg horizontal FoV, centred)"}
    table = src.files.get("camera_table", CAMERA_TABLE)
    if abs(width * cam["height"] - height * cam["width"]) > 1e-6 * width * cam["height"]:
        raise layout_error(
            NAME,
            src.files["depth"],
            f"image is {width}x{height} but {table} describes scene {src.meta['scene']} at "
            f"{cam['width']}x{cam['height']} (another aspect ratio)",
        )
    K, body_from_camera = pinhole_camera(np.array(cam["M_cam_from_uv"]), width, height)
    record = {
        "source": f"{Path(table).name} row {src.meta['scene']}",
        "M_cam_from_uv": cam["M_cam_from_uv"],
        "image_plane_tilt_deg": round(tilt_deg(body_from_camera), 6),
    }
    return K, body_from_camera, record


def load(src: SourceFrame) -> FrameData:
    rgb = read_image(NAME, src.files["rgb"], "tonemap.jpg")
    h, w = rgb.shape[:2]
    raw = read_h5(NAME, src.files["depth"], ("dataset",))["dataset"]
    ray = check_depth_array(NAME, src.files["depth"], raw, (h, w), "key 'dataset'").astype(np.float32)
    valid = np.isfinite(ray) & (ray > 0)
    K, body_from_camera, record = _camera_of(src, w, h)
    z = ray_to_z(np.where(valid, ray, 0.0), K)
    pose = np.eye(4)
    pose[:3, :3] = body_from_camera
    return FrameData(
        rgb=rgb,
        z_depth=z,
        valid=valid,
        K=K,
        world_from_camera=pose,
        extra={
            "depth_encoding": "HDF5 'dataset', ray distance in metres, converted to z along K's optical axis",
            "camera": record,
            "world": "the Hypersim camera's own frame (OpenCV axes); scene poses are not imported",
        },
    )


FORMAT = importer_format(
    __name__,
    title="Hypersim (tone-mapped previews; ray distance converted to planar z with the scene's camera)",
    layout="ai_VVV_NNN/images/scene_cam_XX_{final_preview/frame.IIII.tonemap.jpg,"
    "geometry_hdf5/frame.IIII.depth_meters.hdf5 (key dataset)} + metadata_camera_parameters.csv",
    splits=("all", "train", "val", "test"),
    role="train",
    changes=(
        "each scene's own camera from metadata_camera_parameters.csv: K, world_from_camera and planar z",
    ),
)
