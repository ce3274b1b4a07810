"""ETH3D high-resolution multi-view training scenes (Schöps et al., CVPR 2017), DSLR images
with depth rendered from the laser scans, undistorted to a pinhole camera.

Published layout (``multi_view_training_dslr_jpg.7z`` + ``<scene>_dslr_depth.7z``)::

    <scene>/images/dslr_images/DSC_<4d>.JPG               RGB 6048x4032
    <scene>/dslr_calibration_jpg/cameras.txt              COLMAP: CAMERA_ID MODEL W H PARAMS[]
    <scene>/dslr_calibration_jpg/images.txt               COLMAP: ID QW QX QY QZ TX TY TZ CAMERA_ID NAME
    <scene>/ground_truth_depth/dslr_images/DSC_<4d>.JPG   raw little-endian float32, H*W values,
                                                          row-major, no header; inf = no depth

The DSLR images and their depth maps are those of the *distorted* camera: ``cameras.txt`` gives
the DSLR as COLMAP's ``THIN_PRISM_FISHEYE`` (``fx fy cx cy k1 k2 p1 p2 k3 k4 sx1 sy1``), which is up
to ~110 px away from its pinhole part at the image edge. The importer therefore resamples image
and depth to the pinhole camera with the same ``fx, fy, cx, cy`` and size: for every output pixel
the forward model (:func:`distort`, COLMAP's ``src/colmap/sensor/models.h`` exactly) gives the
distorted source position; RGB is sampled bilinearly (``cv2.remap``), depth at the nearest source
pixel (never a blend of two surfaces across an edge). Output pixels whose source falls outside the
image, on an invalid depth, or where the model folds (its Jacobian is not positive) are invalid.
A depth value is kept as it is: the surface point seen along a ray is the same whichever image of
the ray is used, so its distance along the camera's z axis does not change. A 6048x4032 frame takes
about 7-10 s and 1 GB on one core (the maps are computed 256 rows at a time).

Pinhole models (``SIMPLE_PINHOLE``, ``PINHOLE``) are taken as they are; the other models COLMAP
defines with a closed-form forward map (:data:`COLMAP_MODELS`) are undistorted the same way; any
other model is refused naming it and ``cameras.txt``.

COLMAP puts the centre of the top-left pixel at (0.5, 0.5); our K has it at (0, 0), so
``cx, cy`` lose 0.5 (the ETH3D camera-model-implementations README states the same convention).

Valid ground truth: every finite positive depth, no cap (ETH3D publishes no depth range for these
maps; inf means no depth; Marigold's ``eth3d_dataset.py`` evaluates ``1e-5 < d < inf``, the same
pixels). The format takes no options.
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
    read_text,
    require_file,
)
from datasets.tartanair import quat_to_matrix
from frameio.camera import intrinsics
from frameio.errors import ConfigError

NAME = "eth3d"
CALIB = "dslr_calibration_jpg"
COLMAP_MODELS: dict[str, tuple[str, ...]] = {
    "SIMPLE_PINHOLE": ("f", "cx", "cy"),
    "PINHOLE": ("fx", "fy", "cx", "cy"),
    "SIMPLE_RADIAL": ("f", "cx", "cy", "k"),
    "RADIAL": ("f", "cx", "cy", "k1", "k2"),
    "OPENCV": ("fx", "fy", "cx", "cy", "k1", "k2", "p1", "p2"),
    "FULL_OPENCV": ("fx", "fy", "cx", "cy", "k1", "k2", "p1", "p2", "k3", "k4", "k5", "k6"),
    "SIMPLE_RADIAL_FISHEYE": ("f", "cx", "cy", "k"),
    "RADIAL_FISHEYE": ("f", "cx", "cy", "k1", "k2"),
    "OPENCV_FISHEYE": ("fx", "fy", "cx", "cy", "k1", "k2", "k3", "k4"),
    "THIN_PRISM_FISHEYE": ("fx", "fy", "cx", "cy", "k1", "k2", "p1", "p2", "k3", "k4", "sx1", "sy1"),
}
"""COLMAP camera models the importer reads: name -> parameter names in ``cameras.txt`` order."""
PINHOLE_MODELS = ("SIMPLE_PINHOLE", "PINHOLE")
_ROWS_PER_CHUNK = 256
"""Output rows mapped at a time (bounds the float64 temporaries of a 6048-wide image to ~100 MB)."""


# --------------------------------------------------------------------------- COLMAP cameras


def named_params(camera: dict) -> dict[str, float]:
    """The parameters of a ``cameras.txt`` camera by name (``fx, fy`` filled in from ``f``)."""
    p = dict(zip(COLMAP_MODELS[camera["model"]], camera["params"]))
    if "f" in p:
        p["fx"] = p["fy"] = p.pop("f")
    return p


def distort(model: str, p: dict[str, float], x: np.ndarray, y: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Normalised pinhole coordinates ``(x, y) = (X/Z, Y/Z)`` -> the model's normalised distorted
    coordinates (pixel = ``fx * xd + cx``, COLMAP convention), float64.

    As COLMAP's ``ImgFromCam``: the fisheye models first replace the radius ``r`` by the angle
    ``theta = atan(r)`` (equidistant), then apply the polynomial (in ``theta^2``); the others apply
    it in ``r^2``. THIN_PRISM_FISHEYE adds tangential ``p1, p2`` and thin-prism ``sx1, sy1`` terms to
    the radial ``k1..k4`` ones, all on the equidistant coordinates.
    """
    x = np.asarray(x, np.float64)
    y = np.asarray(y, np.float64)
    g = p.get
    if model in PINHOLE_MODELS:
        return x, y
    if model.endswith("FISHEYE"):
        r = np.hypot(x, y)
        eps = np.finfo(np.float64).eps
        scale = np.arctan(r) / np.where(r > eps, r, 1.0)
        scale = np.where(r > eps, scale, 1.0)
        x, y = x * scale, y * scale
    r2 = x * x + y * y
    if model in ("SIMPLE_RADIAL", "SIMPLE_RADIAL_FISHEYE"):
        radial = 1.0 + g("k") * r2
        return x * radial, y * radial
    if model in ("RADIAL", "RADIAL_FISHEYE"):
        radial = 1.0 + r2 * (g("k1") + r2 * g("k2"))
        return x * radial, y * radial
    if model == "OPENCV_FISHEYE":
        radial = 1.0 + r2 * (g("k1") + r2 * (g("k2") + r2 * (g("k3") + r2 * g("k4"))))
        return x * radial, y * radial
    if model in ("OPENCV", "FULL_OPENCV"):
        if model == "OPENCV":
            radial = 1.0 + r2 * (g("k1") + r2 * g("k2"))
        else:
            num = 1.0 + r2 * (g("k1") + r2 * (g("k2") + r2 * g("k3")))
            radial = num / (1.0 + r2 * (g("k4") + r2 * (g("k5") + r2 * g("k6"))))
        xd = x * radial + 2.0 * g("p1") * x * y + g("p2") * (r2 + 2.0 * x * x)
        yd = y * radial + 2.0 * g("p2") * x * y + g("p1") * (r2 + 2.0 * y * y)
        return xd, yd
    if model == "THIN_PRISM_FISHEYE":
        radial = 1.0 + r2 * (g("k1") + r2 * (g("k2") + r2 * (g("k3") + r2 * g("k4"))))
        xd = x * radial + 2.0 * g("p1") * x * y + g("p2") * (r2 + 2.0 * x * x) + g("sx1") * r2
        yd = y * radial + 2.0 * g("p2") * x * y + g("p1") * (r2 + 2.0 * y * y) + g("sy1") * r2
        return xd, yd
    raise ValueError(f"camera model {model!r} has no forward map here")


def pinhole_K(camera: dict) -> np.ndarray:
    """Our K (pixel centres at integers) of the camera's pinhole part: ``cx, cy`` lose 0.5."""
    p = named_params(camera)
    return intrinsics(p["fx"], p["fy"], p["cx"] - 0.5, p["cy"] - 0.5)


def source_maps(camera: dict) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """For every pixel of the pinhole image (our pixel indices): the distorted image's position
    (float32 x and y maps, our pixel indices) and whether the forward map is one-to-one there
    (bool: its Jacobian determinant, by finite differences over one pixel, is positive)."""
    w, h = camera["width"], camera["height"]
    p = named_params(camera)
    fx, fy, cx, cy = p["fx"], p["fy"], p["cx"], p["cy"]
    map_x = np.empty((h, w), np.float32)
    map_y = np.empty((h, w), np.float32)
    unfolded = np.empty((h, w), bool)
    cols = np.arange(w + 1, dtype=np.float64)
    for top in range(0, h, _ROWS_PER_CHUNK):
        rows = np.arange(top, min(h, top + _ROWS_PER_CHUNK) + 1, dtype=np.float64)
        u, v = np.meshgrid(cols, rows)  # one extra row and column for the finite differences
        xd, yd = distort(camera["model"], p, (u + 0.5 - cx) / fx, (v + 0.5 - cy) / fy)
        sx = fx * xd + cx - 0.5
        sy = fy * yd + cy - 0.5
        n = len(rows) - 1
        map_x[top : top + n] = sx[:n, :w]
        map_y[top : top + n] = sy[:n, :w]
        dxdu, dydu = sx[:n, 1:] - sx[:n, :-1], sy[:n, 1:] - sy[:n, :-1]
        dxdv, dydv = sx[1:, :w] - sx[:-1, :w], sy[1:, :w] - sy[:-1, :w]
        unfolded[top : top + n] = (dxdu * dydv - dxdv * dydu > 0) & np.isfinite(sx[:n, :w] + sy[:n, :w])
    return map_x, map_y, unfolded


def undistort(
    camera: dict, rgb: np.ndarray, depth: np.ndarray
) -> tuple[np.ndarray, np.ndarray, np.ndarray, dict]:
    """RGB (HxWx3 uint8) and depth (HxW float32 metres, 0 = none) of the distorted camera ->
    the same of its pinhole camera (same size, :func:`pinhole_K`), the valid mask and a summary.

    RGB bilinear, depth nearest; an output pixel is valid when its source lies inside the image,
    the forward map does not fold there and the nearest source depth is valid.
    """
    import cv2

    h, w = depth.shape
    if camera["model"] in PINHOLE_MODELS:
        return rgb, depth, depth > 0, {"resampled": False}
    map_x, map_y, unfolded = source_maps(camera)
    ix = np.floor(map_x + 0.5).astype(np.int32)
    iy = np.floor(map_y + 0.5).astype(np.int32)
    inside = unfolded & (ix >= 0) & (ix < w) & (iy >= 0) & (iy < h)
    z = np.zeros((h, w), np.float32)
    z[inside] = depth[iy[inside], ix[inside]]
    valid = inside & (z > 0)
    z[~valid] = 0.0
    out_rgb = cv2.remap(rgb, map_x, map_y, cv2.INTER_LINEAR, borderMode=cv2.BORDER_REPLICATE)
    out_rgb[~inside] = 0
    step = 8  # the summary's largest shift on every 8th pixel and the last row and column
    rows = np.r_[0:h:step, h - 1]
    cols = np.r_[0:w:step, w - 1]
    sub = np.ix_(rows, cols)
    shift = np.hypot(map_x[sub] - cols.astype(np.float32), map_y[sub] - rows[:, None].astype(np.float32))
    summary = {
        "resampled": True,
        "max_shift_px": round(float(shift[inside[sub]].max()) if inside[sub].any() else 0.0, 2),
        "pixels_without_source": int((~inside).sum()),
    }
    return out_rgb, z, valid, summary


# --------------------------------------------------------------------------- files


def read_cameras(path: Path) -> dict[int, dict]:
    """COLMAP ``cameras.txt`` -> id -> {model, width, height, params}; a model this importer
    cannot undistort, or a wrong parameter count, is refused naming the model and the file."""
    cams = {}
    for line in read_text(NAME, path, "cameras.txt").splitlines():
        if not line.strip() or line.startswith("#"):
            continue
        p = line.split()
        try:
            cam = {
                "model": p[1],
                "width": int(p[2]),
                "height": int(p[3]),
                "params": [float(x) for x in p[4:]],
            }
            cam_id = int(p[0])
        except (ValueError, IndexError):
            raise layout_error(NAME, path, f"malformed camera line {line!r}") from None
        names = COLMAP_MODELS.get(cam["model"])
        if names is None:
            raise layout_error(
                NAME,
                path,
                f"camera {cam_id}: camera model {cam['model']!r} is not supported "
                f"(supported: {', '.join(COLMAP_MODELS)})",
            )
        if len(cam["params"]) != len(names):
            raise layout_error(
                NAME,
                path,
                f"camera {cam_id}: {cam['model']} has {len(names)} parameters ({' '.join(names)}), "
                f"the line has {len(cam['params'])}",
            )
        if cam["width"] <= 0 or cam["height"] <= 0 or not all(np.isfinite(cam["params"])):
            raise layout_error(
                NAME, path, f"camera {cam_id}: size or parameters not positive/finite in {line!r}"
            )
        cams[cam_id] = cam
    return cams


def read_images(path: Path) -> dict[str, dict]:
    """COLMAP ``images.txt`` -> image name -> {camera_id, qvec (w, x, y, z), tvec}."""
    text = read_text(NAME, path, "images.txt")
    lines = [ln for ln in text.splitlines() if not ln.startswith("#")]
    out = {}
    for line in lines[::2]:  # every image line is followed by its 2D points line
        p = line.split()
        if len(p) < 10:
            raise layout_error(NAME, path, f"malformed image line {line!r}")
        out[p[9]] = {"camera_id": int(p[8]), "q": [float(x) for x in p[1:5]], "t": [float(x) for x in p[5:8]]}
    return out


def scan(src: Path, split: str | None, options: dict) -> list[SourceFrame]:
    if options:
        raise ConfigError(
            f"{NAME}: this format takes no options, got {', '.join(map(repr, sorted(options)))}"
        )
    if (src / "images").is_dir():
        scenes = [src]
    else:
        scenes = sorted(p for p in src.iterdir() if (p / "images").is_dir())
    if not scenes:
        raise layout_error(NAME, src, "no <scene>/images folder")
    frames = []
    for scene in scenes:
        cams = read_cameras(scene / CALIB / "cameras.txt")
        images = read_images(scene / CALIB / "images.txt")
        for name, im in sorted(images.items()):
            if not name.startswith("dslr_images/"):
                continue
            rgb = scene / "images" / name
            depth = scene / "ground_truth_depth" / name
            for role, p in (("rgb", rgb), ("depth", depth)):
                if not p.is_file():
                    raise layout_error(NAME, p, f"{role} file for {name} not found")
            if im["camera_id"] not in cams:
                raise layout_error(
                    NAME, scene / CALIB / "cameras.txt", f"camera {im['camera_id']} of {name} missing"
                )
            files = {"rgb": str(rgb), "depth": str(depth), "intrinsics": str(scene / CALIB / "cameras.txt")}
            frames.append(
                SourceFrame(
                    f"{scene.name}/{Path(name).stem}",
                    files,
                    {"camera": cams[im["camera_id"]], "q": im["q"], "t": im["t"]},
                )
            )
    return frames


def read_depth(path: str | Path, width: int, height: int) -> np.ndarray:
    """An ETH3D raw float32 depth map; inf and non-positive values become 0."""
    path = require_file(NAME, path, "ground-truth depth")
    data = np.fromfile(path, dtype="<f4")
    if data.size != width * height:
        raise layout_error(
            NAME, path, f"{data.size} float32 values, expected {width}x{height} = {width * height}"
        )
    data = data.reshape(height, width)
    return np.where(np.isfinite(data) & (data > 0), data, 0.0).astype(np.float32)


def load(src: SourceFrame) -> FrameData:
    cam = src.meta["camera"]
    rgb = read_image(NAME, src.files["rgb"], "DSLR image")
    if rgb.shape[:2] != (cam["height"], cam["width"]):
        raise layout_error(
            NAME,
            src.files["rgb"],
            f"image is {rgb.shape[1]}x{rgb.shape[0]}, cameras.txt says {cam['width']}x{cam['height']}",
        )
    z_distorted = read_depth(src.files["depth"], cam["width"], cam["height"])
    rgb, z, valid, summary = undistort(cam, rgb, z_distorted)
    cam_from_world = np.eye(4)
    qw, qx, qy, qz = src.meta["q"]
    cam_from_world[:3, :3] = quat_to_matrix(qx, qy, qz, qw)
    cam_from_world[:3, 3] = src.meta["t"]
    return FrameData(
        rgb=rgb,
        z_depth=z,
        valid=valid,
        K=pinhole_K(cam),
        world_from_camera=np.linalg.inv(cam_from_world),
        extra={
            "depth_encoding": "raw float32, inf = none",
            "distortion": {
                "model": cam["model"],
                "params": dict(zip(COLMAP_MODELS[cam["model"]], cam["params"])),
                "undistorted_to": "pinhole K (same fx, fy, cx, cy); RGB bilinear, depth nearest",
                **summary,
            },
        },
    )


FORMAT = importer_format(
    __name__,
    title="ETH3D high-res multi-view training (DSLR, depth from laser scans, undistorted to pinhole)",
    layout="<scene>/{images/dslr_images/DSC_NNNN.JPG,"
    "ground_truth_depth/dslr_images/DSC_NNNN.JPG (raw float32),"
    "dslr_calibration_jpg/{cameras,images}.txt}",
    changes=("distorted DSLR cameras (THIN_PRISM_FISHEYE, ...) undistorted to their pinhole K",),
)
