"""NYU Depth v2 raw scenes (Silberman et al., ECCV 2012), Kinect v1, depth registered to RGB.

Published layout (one zip per scene)::

    <scene>/r-<timestamp>-<frame>.ppm   RGB 640x480 (binary P6)
    <scene>/d-<timestamp>-<frame>.pgm   raw Kinect disparity 640x480, P5 with maxval 65535 whose
                                        samples are little-endian (despite the PGM convention;
                                        the toolbox reads them with ``swapbytes``)
    <scene>/a-<timestamp>-<frame>.dump  accelerometer (ignored)

Each depth frame is paired with the RGB frame nearest in time (as the toolbox's
``get_synched_frames.m``).

Every rule below follows the NYU Depth v2 toolbox (``toolbox_nyu_depth_v2``, Silberman), read in
the copies of ``onmyoji-xiao/NYU_Raw_extract`` (``project_depth_map.m``,
``depth_plane2depth_world.m``, ``depth_world2rgb_world.m``) and the toolbox's ``camera_params.m``,
``depth_rel2depth_abs.m`` and ``rgb_world2rgb_plane.m``:

- *Disparity -> depth* (``depth_rel2depth_abs.m``): ``z_m = 351.3 / (1092.5 - raw)`` in the depth
  camera. Invalid: raw = 2047 (no return), z <= 0, and z > 10 m (``maxDepth``: the toolbox
  clamps such values to 10 m; a clamped value is not a measurement, so it is written as none).
- *Pixel grid*: the toolbox back-projects and projects on MATLAB's 1-based grid
  (``meshgrid(1:640, 1:480)``), so its principal points are 1-based; ours are 0-based (OpenCV,
  pixel centres at integers): ``cx = cx_toolbox - 1``, ``cy = cy_toolbox - 1``.
- *Registration* (``project_depth_map.m``): each valid depth pixel is undistorted with the depth
  camera's intrinsics and distortion (Brown-Conrady ``k1, k2, p1, p2, k3``, the same model and
  order as OpenCV), lifted to 3D at its depth, moved into the RGB camera with the toolbox's R and
  t, projected with the RGB intrinsics and rounded to the nearest RGB pixel; where several land on
  one pixel the nearest wins (z-buffer). The toolbox instead undistorts the RGB image and projects
  without the RGB distortion; we keep the RGB image as published and apply the RGB distortion in
  the projection, so the depth lands on the published pixels (``spec.json`` records the RGB
  distortion: the frame's K is the pinhole part of a distorted camera). The depth written is the
  planar z of the RGB camera (the toolbox keeps the depth camera's z; they differ by < 1 cm).
- *Holes* stay invalid (0): disocclusions behind foreground edges and the border the depth camera
  does not see (its field of view is narrower). The only fill is of one-pixel gaps left by
  rounding: an empty pixel whose left and right (or upper and lower) neighbours both hold depth
  within 3 % of each other (one disparity step at 10 m is 2.8 %) takes the nearer of the two; a
  gap between two surfaces at different depths stays empty, so no depth is ever blended across
  an edge.

The toolbox's ``raw < 600 -> 2047`` rule is not applied: it removes values that its bilinear
undistortion of the disparity image invents near holes, and this importer never interpolates.

Option: ``intrinsics`` (``--intrinsics fx,fy,cx,cy``, 0-based) replaces the RGB camera's
intrinsics in the projection and in ``camera.json``; the depth camera, the extrinsics and the
RGB distortion stay the toolbox's.
"""

from __future__ import annotations

import functools
import re
from pathlib import Path

import numpy as np

from datasets.base import (
    FrameData,
    SourceFrame,
    importer_format,
    layout_error,
    option_intrinsics,
    read_rgb_and_depth,
    require_file,
)
from frameio.camera import intrinsics

NAME = "nyu_raw"
HEIGHT, WIDTH = 480, 640
"""The size the toolbox calibration is for (rows, columns)."""

# camera_params.m (NYU Depth v2 toolbox, calibrated with RGBDemo); principal points there are on
# MATLAB's 1-based pixel grid, hence the - 1.
K_NYU_RGB = intrinsics(
    5.1885790117450188e02, 5.1946961112127485e02, 3.2558244941119034e02 - 1, 2.5373616633400465e02 - 1
)
"""RGB camera intrinsics in pixels, 0-based (the frame's K)."""
DIST_NYU_RGB = np.array(
    [
        2.0796615318809061e-01,
        -5.8613825163911781e-01,
        7.2231363135888329e-04,
        1.0479627195765181e-03,
        4.9856986684705107e-01,
    ]
)
"""RGB camera distortion ``k1, k2, p1, p2, k3`` (OpenCV order)."""
K_NYU_DEPTH = intrinsics(
    5.8262448167737955e02, 5.8269103270988637e02, 3.1304475870804731e02 - 1, 2.3844389626620386e02 - 1
)
"""Depth (IR) camera intrinsics in pixels, 0-based."""
DIST_NYU_DEPTH = np.array(
    [
        -9.9897236553084481e-02,
        3.9065324602765344e-01,
        1.9290592870229277e-03,
        -1.9422022475975055e-03,
        -5.1031725053400578e-01,
    ]
)
"""Depth camera distortion ``k1, k2, p1, p2, k3`` (OpenCV order)."""
_R_LISTED = np.array(
    [
        [9.9997798940829263e-01, 5.0518419386157446e-03, 4.3011152014118693e-03],
        [-5.0359919480810989e-03, 9.9998051861143999e-01, -3.6879781309514218e-03],
        [-4.3196624923060242e-03, 3.6662365748484798e-03, 9.9998394948385538e-01],
    ]
)
"""The nine numbers of ``camera_params.m``'s R, row by row as listed."""
_T_LISTED_M = np.array([2.5031875059141302e-02, -2.9342312935846411e-04, 6.6238747008330102e-04])
"""``[t_x; t_z; t_y]`` as ``depth_world2rgb_world.m`` stacks them (metres)."""
R_RGB_FROM_DEPTH = np.linalg.inv(_R_LISTED)
"""Rotation depth camera -> RGB camera (OpenCV axes). The toolbox's ``R = inv(R')`` of the negated,
column-major reshaped list is ``-inv(listed)``, and ``R p + t`` there has the point's sign flipped
(z < 0), which the projection's ``X / Z`` hides; flipping it back gives ``inv(listed) p - t``."""
T_RGB_FROM_DEPTH_M = -_T_LISTED_M
"""Translation depth camera -> RGB camera in metres (RGB centre 2.5 cm along the depth camera's +x)."""
DEPTH_PARAM1, DEPTH_PARAM2 = 351.3, 1092.5
"""``depth_rel2depth_abs.m``: ``z = DEPTH_PARAM1 / (DEPTH_PARAM2 - raw)`` metres."""
MAX_DEPTH_M = 10.0
"""``camera_params.m`` ``maxDepth``: farther values are clamped there, invalid here."""
INVALID_RAW = 2047
FILL_REL_TOL = 0.03
"""Two depths across a one-pixel gap agree when they differ by at most this fraction."""
OPTIONS = {"intrinsics": "fx,fy,cx,cy of the RGB camera, 0-based pixels (default: the toolbox's)"}
_NAME = re.compile(r"^([rd])-(\d+(?:\.\d+)?)-(\d+)\.(ppm|pgm)$")


def read_pgm16_le(path: str | Path) -> np.ndarray:
    """A 16-bit binary PGM whose samples are little-endian, as HxW uint16."""
    path = require_file(NAME, path, "depth PGM")
    data = path.read_bytes()
    m = re.match(rb"^P5\s+(?:#[^\n]*\s+)*(\d+)\s+(\d+)\s+(\d+)\s", data)
    if not m:
        raise layout_error(NAME, path, "not a binary PGM (P5) file")
    w, h, maxval = (int(x) for x in m.groups())
    if maxval < 256:
        raise layout_error(NAME, path, f"expected 16-bit samples (maxval > 255), got maxval {maxval}")
    body = data[m.end() :]
    if len(body) < 2 * w * h:
        raise layout_error(NAME, path, f"{len(body)} bytes of samples for a {w}x{h} 16-bit PGM")
    return np.frombuffer(body[: 2 * w * h], dtype="<u2").reshape(h, w)


def decode_depth(raw: np.ndarray) -> np.ndarray:
    """Raw Kinect disparity -> z-depth metres in the depth camera's pixels (0 = none).

    ``depth_rel2depth_abs.m``: ``z = 351.3 / (1092.5 - raw)``; raw = 2047, z <= 0 and
    z > 10 m (``maxDepth``) are none."""
    raw = np.asarray(raw).astype(np.float64)
    with np.errstate(divide="ignore"):
        z = DEPTH_PARAM1 / (DEPTH_PARAM2 - raw)
    ok = (raw != INVALID_RAW) & np.isfinite(z) & (z > 0) & (z <= MAX_DEPTH_M)
    return np.where(ok, z, 0.0).astype(np.float32)


@functools.lru_cache(maxsize=4)
def _depth_rays(hw: tuple[int, int]) -> np.ndarray:
    """HxWx2 undistorted normalised coordinates (x/z, y/z) of every depth-camera pixel centre."""
    import cv2

    h, w = hw
    u, v = np.meshgrid(np.arange(w, dtype=np.float64), np.arange(h, dtype=np.float64))
    pts = np.stack([u.ravel(), v.ravel()], axis=1)[:, None, :]
    criteria = (cv2.TERM_CRITERIA_COUNT | cv2.TERM_CRITERIA_EPS, 50, 1e-12)
    xy = cv2.undistortPointsIter(pts, K_NYU_DEPTH, DIST_NYU_DEPTH, None, None, criteria)
    rays = xy.reshape(h, w, 2)
    rays.setflags(write=False)
    return rays


def distort(x: np.ndarray, y: np.ndarray, dist: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Brown-Conrady distortion of normalised coordinates (``k1, k2, p1, p2, k3``, as OpenCV and
    the toolbox's ``camera_params.m``): undistorted (x, y) -> distorted (x, y)."""
    k1, k2, p1, p2, k3 = dist
    r2 = x * x + y * y
    radial = 1.0 + r2 * (k1 + r2 * (k2 + r2 * k3))
    xd = x * radial + 2.0 * p1 * x * y + p2 * (r2 + 2.0 * x * x)
    yd = y * radial + p1 * (r2 + 2.0 * y * y) + 2.0 * p2 * x * y
    return xd, yd


def fill_rounding_gaps(z: np.ndarray, rel_tol: float = FILL_REL_TOL) -> np.ndarray:
    """Fill one-pixel gaps of a splatted depth map (metres, 0 = none) without blending edges.

    An empty pixel whose two horizontal (or, failing that, two vertical) neighbours both hold
    depth, within ``rel_tol`` of each other, takes the nearer of the two. Only depths splatted
    before the fill are used (no cascade), so gaps between different surfaces stay empty."""
    out = z.copy()
    for axis in (1, 0):
        a = np.roll(z, 1, axis=axis)
        b = np.roll(z, -1, axis=axis)
        near = np.minimum(a, b)
        ok = (out == 0) & (z == 0) & (near > 0) & (np.abs(a - b) <= rel_tol * near)
        if axis == 1:
            ok[:, 0] = ok[:, -1] = False
        else:
            ok[0, :] = ok[-1, :] = False
        out[ok] = near[ok]
    return out


def register_to_rgb(z_depth_cam: np.ndarray, K_rgb: np.ndarray = K_NYU_RGB) -> np.ndarray:
    """Depth in the depth camera's pixels (HxW metres, 0 = none) -> planar z of the RGB camera
    on the RGB image's pixels (HxW float32 metres, 0 = none).

    Undistort (depth camera), lift, ``R_RGB_FROM_DEPTH p + T_RGB_FROM_DEPTH_M``, distort (RGB
    camera, ``DIST_NYU_RGB``) and project with ``K_rgb``, round to the nearest pixel; the nearest
    point wins a pixel; then :func:`fill_rounding_gaps`. Follows ``project_depth_map.m``."""
    z_d = np.asarray(z_depth_cam, dtype=np.float64)
    h, w = z_d.shape
    rows, cols = np.nonzero(np.isfinite(z_d) & (z_d > 0))
    out = np.full((h, w), np.inf)
    if rows.size:
        ray = _depth_rays((h, w))[rows, cols]
        z = z_d[rows, cols]
        p = np.stack([ray[:, 0] * z, ray[:, 1] * z, z], axis=1) @ R_RGB_FROM_DEPTH.T + T_RGB_FROM_DEPTH_M
        zr = p[:, 2]
        front = zr > 0
        p, zr = p[front], zr[front]
        xd, yd = distort(p[:, 0] / zr, p[:, 1] / zr, DIST_NYU_RGB)
        u = np.rint(K_rgb[0, 0] * xd + K_rgb[0, 1] * yd + K_rgb[0, 2]).astype(np.int64)
        v = np.rint(K_rgb[1, 1] * yd + K_rgb[1, 2]).astype(np.int64)
        inside = (u >= 0) & (u < w) & (v >= 0) & (v < h)
        np.minimum.at(out, (v[inside], u[inside]), zr[inside])
    out[~np.isfinite(out)] = 0.0
    return fill_rounding_gaps(out).astype(np.float32)


def scan(src: Path, split: str | None, options: dict) -> list[SourceFrame]:
    K, origin = option_intrinsics(options, K_NYU_RGB)
    scenes = sorted({p.parent for p in src.rglob("d-*.pgm")})
    frames = []
    for scene in scenes:
        rgbs, depths = [], []
        for p in scene.iterdir():
            m = _NAME.match(p.name)
            if m:
                (rgbs if m.group(1) == "r" else depths).append((float(m.group(2)), p))
        if not rgbs:
            raise layout_error(NAME, scene, "depth frames (d-*.pgm) but no RGB frame (r-*.ppm)")
        rgbs.sort()
        times = np.array([t for t, _ in rgbs])
        for t, d in sorted(depths):
            j = int(np.argmin(np.abs(times - t)))
            rel = f"{scene.relative_to(src).as_posix()}/{d.stem}" if scene != src else d.stem
            frames.append(
                SourceFrame(
                    rel,
                    {"rgb": str(rgbs[j][1]), "depth": str(d)},
                    {"K": K.tolist(), "K_origin": origin, "dt_s": abs(times[j] - t)},
                )
            )
    return frames


def load(src: SourceFrame) -> FrameData:
    rgb, raw = read_rgb_and_depth(NAME, src, "RGB PPM", read_depth=read_pgm16_le)
    if raw.shape != (HEIGHT, WIDTH):
        raise layout_error(
            NAME,
            src.files["depth"],
            f"depth is {raw.shape[1]}x{raw.shape[0]}; the toolbox calibration is for {WIDTH}x{HEIGHT} frames",
        )
    K = np.array(src.meta["K"])
    z = register_to_rgb(decode_depth(raw), K)
    return FrameData(
        rgb=rgb,
        z_depth=z,
        K=K,
        extra={
            "depth_encoding": "PGM little-endian Kinect disparity, z = 351.3 / (1092.5 - raw), > 10 m none",
            "registered_to_rgb": True,
            "registration": "NYU toolbox camera_params.m: undistort depth, R t, RGB distortion, z-buffer",
            "rgb_distortion_opencv": DIST_NYU_RGB.tolist(),
            "rgb_dt_s": src.meta["dt_s"],
            "intrinsics_from": src.meta["K_origin"],
        },
    )


FORMAT = importer_format(
    __name__,
    title="NYU Depth v2 raw scenes (Kinect disparity, registered to the RGB camera)",
    layout="<scene>/{r-<t>-<n>.ppm,d-<t>-<n>.pgm (16-bit little-endian disparity)}, 640x480",
    options=OPTIONS,
    role="raw",
    changes=("depth registered into the RGB camera (toolbox calibration); K's principal point 0-based",),
)
