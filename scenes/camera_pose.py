"""Camera poses with rejection: :func:`sample_camera` draws poses from a layout's pose sampler until
one is clear of the scene.

Camera poses are rejected when the camera is closer than ``camera.min_clearance_m`` to any
object's oriented bounding box, or when more than ``camera.max_blocked_fraction`` of a 9x7 grid
of test rays through the field of view hits an object box closer than
``camera.min_view_distance_m`` (the view is blocked at very close range).

A pose whose 16x12 ray grid hits one object with more than ``camera.max_surface_fraction`` of its
rays (a close-up of one wall, floor or cabinet front) is rejected too, for at most
``camera.surface_attempts`` poses; after that the clear pose with the smallest such share is
taken, so the budget stays bounded and the frame is never lost to this check.

The capture model (``camera.capture``, :data:`CAPTURE_MODELS`) gives the camera height, pitch and
roll of a kind of capture when the recipe does not set them, and clips every drawn pitch and roll
to the model's limits: a handheld phone 1.2-1.7 m, pitch mostly -30..+10 deg, small roll; a robot
0.3-1.0 m; a car-mounted camera 1.4-1.8 m, nearly level. Heights are those of phone capture in
RGB-D datasets (ScanNet, ARKitScenes: a person holding the device at chest to eye height), of
wheeled indoor robots (TurtleBot 0.3-0.5 m, service robots up to ~1 m) and of dash and roof
cameras (KITTI's rig at 1.65 m).
"""

from __future__ import annotations

import math

import numpy as np

from scenes.builder import SamplingError, r9, v9
from scenes.schema import Dist, Recipe
from scenes.spec import CameraSpec, rotation_matrix_deg


def _capture_model(
    height_m, pitch_deg, pitch_prior_deg, roll_limit_deg: float, roll_sigma_deg: float
) -> dict:
    """A :data:`CAPTURE_MODELS` entry: heights ``height_m`` (lo, hi; m) drawn uniformly, pitch
    limits ``pitch_deg`` (lo, hi) and pitch drawn from a normal (mean, sigma) ``pitch_prior_deg``,
    roll drawn from a normal of mean 0 and ``roll_sigma_deg`` within +-``roll_limit_deg``."""
    return {
        "defaults": {
            "height_m": {"uniform": list(height_m)},
            "pitch_deg": {"normal": list(pitch_prior_deg)},
            "roll_deg": {"normal": [0.0, roll_sigma_deg]},
        },
        "height_m": height_m,
        "pitch_deg": pitch_deg,
        "roll_deg": (-roll_limit_deg, roll_limit_deg),
    }


CAPTURE_MODELS: dict[str, dict] = {
    # name: _capture_model(height m, pitch limits deg, pitch (mean, sigma) deg, roll limit, roll sigma)
    "phone": _capture_model((1.2, 1.7), (-45.0, 20.0), (-10.0, 10.0), 8.0, 3.0),
    "robot": _capture_model((0.3, 1.0), (-30.0, 15.0), (-5.0, 6.0), 3.0, 1.0),
    "car": _capture_model((1.4, 1.8), (-10.0, 5.0), (-3.0, 2.5), 2.0, 0.7),
}
"""capture model -> the ``[camera]`` defaults it gives and its limits (height m, pitch and roll
deg; draws are clipped to the angle limits). ``custom`` (no entry) takes the recipe's keys as they are."""

SURFACE_GRID = (16, 12)
"""Rays across the field of view for the one-surface share."""


def look_rotation(yaw_deg: float, pitch_deg: float, roll_deg: float) -> np.ndarray:
    """World-from-camera rotation (OpenCV axes) for a forward direction given by yaw (from +x, about
    +z) and pitch (elevation), rolled by ``roll_deg`` about the optical axis; world z is up."""
    yaw, pitch, roll = (math.radians(a) for a in (yaw_deg, pitch_deg, roll_deg))
    f = np.array([math.cos(pitch) * math.cos(yaw), math.cos(pitch) * math.sin(yaw), math.sin(pitch)])
    right = np.cross(f, [0.0, 0.0, 1.0])
    right /= np.linalg.norm(right)
    down = np.cross(f, right)
    cr, sr = math.cos(roll), math.sin(roll)
    x = cr * right + sr * down
    y = -sr * right + cr * down
    return np.stack([x, y, f], axis=1)


def sample_camera(recipe: Recipe, objects, pose_sampler, rng: np.random.Generator):
    """The first pose of ``pose_sampler(rng)`` clear of the ``objects`` (module docstring), as a
    :class:`CameraSpec`, and the number of attempts it took; raises :class:`SamplingError`."""
    cam = recipe.sections["camera"]
    boxes = _object_boxes(objects)
    width, height = cam["width"].sample(rng), cam["height"].sample(rng)
    clip_start, clip_end = cam["clip_start_m"].sample(rng), cam["clip_end_m"].sample(rng)
    min_clear = cam["min_clearance_m"].sample(rng)
    min_view = cam["min_view_distance_m"].sample(rng)
    max_blocked = cam["max_blocked_fraction"].sample(rng)
    attempts = cam["max_attempts"].sample(rng)
    model = CAPTURE_MODELS.get(cam.get("capture", "custom"))
    max_surface = cam["max_surface_fraction"].sample(rng) if "max_surface_fraction" in cam else 1.0
    surface_budget = cam["surface_attempts"].sample(rng) if "surface_attempts" in cam else 0
    best = None  # (share, camera) of the clear pose with the smallest one-surface share
    for attempt in range(1, attempts + 1):
        hfov = cam["hfov_deg"].sample(rng)
        pose = pose_sampler(rng)
        if len(pose) == 3:  # pose sampler fixed the pitch (look-at cameras)
            pos, yaw, pitch = pose
        else:
            (pos, yaw), pitch = pose, cam["pitch_deg"].sample(rng)
        roll = cam["roll_deg"].sample(rng) if isinstance(cam["roll_deg"], Dist) else 0.0
        if model is not None:
            pitch = min(max(pitch, model["pitch_deg"][0]), model["pitch_deg"][1])
            roll = min(max(roll, model["roll_deg"][0]), model["roll_deg"][1])
        R = look_rotation(yaw, pitch, roll)
        pos = np.asarray(pos, dtype=np.float64)
        if _min_box_distance(pos, boxes) < min_clear:
            continue
        vfov = 2 * math.degrees(math.atan(math.tan(math.radians(hfov) / 2) * height / width))
        if _blocked_fraction(pos, R, hfov, vfov, boxes, min_view) > max_blocked:
            continue
        M = np.eye(4)
        M[:3, :3], M[:3, 3] = R, pos
        spec = CameraSpec(
            width=int(width),
            height=int(height),
            hfov_deg=r9(hfov),
            world_from_camera=tuple(v9(row) for row in M),
            clip_start_m=r9(clip_start),
            clip_end_m=r9(clip_end),
        )
        if max_surface >= 1.0:
            return spec, attempt
        share = surface_share(pos, R, hfov, vfov, boxes)
        if share <= max_surface:
            return spec, attempt
        if best is None or share < best[0]:
            best = (share, spec)
        surface_budget -= 1
        if surface_budget <= 0:
            return best[1], attempt
    if best is not None:
        return best[1], attempts
    raise SamplingError(
        f"{recipe.path}: no valid camera pose in {attempts} attempts "
        "(camera.min_clearance_m / min_view_distance_m / max_blocked_fraction too strict?)"
    )


def _object_boxes(objects):
    """Arrays (N,3) centres, (N,3,3) rotations (columns = local axes), (N,3) half extents."""
    if not objects:
        return np.zeros((0, 3)), np.zeros((0, 3, 3)), np.zeros((0, 3))
    c = np.array([o.location_m for o in objects], dtype=np.float64)
    R = np.array([rotation_matrix_deg(o.rotation_deg) for o in objects], dtype=np.float64)
    h = np.array([o.size_m for o in objects], dtype=np.float64) / 2.0
    h[[o.shape == "plane" for o in objects], 2] = 0.0
    return c, R, h


def _min_box_distance(p: np.ndarray, boxes) -> float:
    c, R, h = boxes
    if len(c) == 0:
        return math.inf
    local = np.einsum("nji,nj->ni", R, p[None, :] - c)  # R^T (p - c)
    d = np.maximum(np.abs(local) - h, 0.0)
    return float(np.sqrt((d**2).sum(axis=1)).min())


def ray_box_hits(origin: np.ndarray, dirs: np.ndarray, boxes) -> np.ndarray:
    """Nearest hit distance along each unit ray (K,3) against oriented boxes; inf where none.

    A ray starting inside a box reports 0 for it (the camera is inside geometry)."""
    return ray_box_first(origin, dirs, boxes)[0]


def ray_box_first(origin: np.ndarray, dirs: np.ndarray, boxes) -> tuple[np.ndarray, np.ndarray]:
    """(nearest hit distance, index of the box hit; -1 where none) along each unit ray (K,3)."""
    c, R, h = boxes
    if len(c) == 0:
        return np.full(len(dirs), np.inf), np.full(len(dirs), -1)
    o_local = np.einsum("nji,nj->ni", R, origin[None, :] - c)  # (N,3)
    d_local = np.einsum("nji,kj->kni", R, dirs)  # (K,N,3)
    with np.errstate(divide="ignore", invalid="ignore"):
        inv = 1.0 / d_local
        t1 = (-h[None] - o_local[None]) * inv
        t2 = (h[None] - o_local[None]) * inv
    parallel = np.abs(d_local) < 1e-12
    outside = np.abs(o_local[None]) > h[None]
    t_lo = np.where(parallel, np.where(outside, np.inf, -np.inf), np.minimum(t1, t2))
    t_hi = np.where(parallel, np.where(outside, -np.inf, np.inf), np.maximum(t1, t2))
    t_near, t_far = np.nanmax(t_lo, axis=2), np.nanmin(t_hi, axis=2)
    hit = (t_near <= t_far) & (t_far >= 0)
    t = np.where(hit, np.maximum(t_near, 0.0), np.inf)
    idx = t.argmin(axis=1)
    tmin = t[np.arange(len(t)), idx]
    return tmin, np.where(np.isfinite(tmin), idx, -1)


def surface_share(pos, R, hfov, vfov, boxes, grid=SURFACE_GRID) -> float:
    """Largest share of a ``grid`` of rays across the field of view that hit one object box (rays
    that hit nothing, the sky, count in the denominator)."""
    tx = np.tan(np.radians(hfov) / 2) * np.linspace(-1, 1, grid[0] * 2 + 1)[1::2]
    ty = np.tan(np.radians(vfov) / 2) * np.linspace(-1, 1, grid[1] * 2 + 1)[1::2]
    gx, gy = np.meshgrid(tx, ty)
    d_cam = np.stack([gx.ravel(), gy.ravel(), np.ones(gx.size)], axis=1)
    d_cam /= np.linalg.norm(d_cam, axis=1, keepdims=True)
    _, idx = ray_box_first(np.asarray(pos, dtype=np.float64), d_cam @ np.asarray(R).T, boxes)
    idx = idx[idx >= 0]
    return float(np.bincount(idx).max() / gx.size) if len(idx) else 0.0


def _blocked_fraction(pos, R, hfov, vfov, boxes, min_view) -> float:
    if min_view <= 0:
        return 0.0
    tx = np.tan(np.radians(hfov) / 2) * np.linspace(-0.9, 0.9, 9)
    ty = np.tan(np.radians(vfov) / 2) * np.linspace(-0.9, 0.9, 7)
    gx, gy = np.meshgrid(tx, ty)
    d_cam = np.stack([gx.ravel(), gy.ravel(), np.ones(gx.size)], axis=1)
    d_cam /= np.linalg.norm(d_cam, axis=1, keepdims=True)
    t = ray_box_hits(pos, d_cam @ R.T, boxes)
    return float((t < min_view).mean())
