"""TUM RGB-D benchmark sequences (Sturm et al., IROS 2012), Kinect v1.

Published layout (``rgbd_dataset_freiburg<k>_<name>.tgz``)::

    rgb.txt, depth.txt    "# ..." comments, then "timestamp filename" per line
    rgb/<timestamp>.png   RGB 640x480
    depth/<timestamp>.png uint16, metres = value / 5000, 0 = none; registered to the RGB camera

Each depth frame is paired with the RGB frame nearest in time, within 20 ms, one to one (as the
benchmark's ``associate.py``). Intrinsics of the RGB camera by sensor (``freiburg1/2/3`` in the
sequence name; the ROS default 525, 525, 319.5, 239.5 otherwise); images are not undistorted.
Option ``intrinsics`` (``fx,fy,cx,cy``) overrides.

Poses: when the sequence has ``groundtruth.txt`` ("timestamp tx ty tz qx qy qz qw", the colour
camera's optical centre in the motion-capture world, camera axes x right, y down, z forward), each
frame's ``world_from_camera`` is the pose at its RGB timestamp: the sample itself when one lies
within 1 ms, else translation interpolated linearly and rotation by slerp between the samples
around it when they are at most 0.1 s apart; frames outside the trajectory keep the identity
(``spec.json`` ``pose: none``). Option ``poses=false`` ignores the file.

Export (``dtof export tum``) writes the same layout for SLAM and reconstruction tools: ``rgb/`` and
``depth/`` PNGs named by timestamp (``1e9 + index / fps`` s, option ``fps``, default 30), depth
uint16 = round(z * 5000) (0 = none, beyond 13.1 m none), ``rgb.txt``, ``depth.txt``,
``associations.txt`` (``associate.py``'s output: "t rgb/t.png t depth/t.png") and
``groundtruth.txt`` with every frame's ``world_from_camera``. One sequence has one camera: frames
of different intrinsics or size are refused; the intrinsics are in ``dtof_export.json``.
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
    option_choice,
    option_intrinsics,
    png_depth_m,
    read_rgb_and_depth,
    read_text,
)
from datasets.export import exporter_format
from frameio.camera import intrinsics

NAME = "tum"
DEPTH_SCALE = 1.0 / 5000.0
"""Metres per PNG unit."""
MAX_DT_S = 0.02
K_BY_SENSOR = {
    "freiburg1": intrinsics(517.3, 516.5, 318.6, 255.3),
    "freiburg2": intrinsics(520.9, 521.0, 325.1, 249.7),
    "freiburg3": intrinsics(535.4, 539.2, 320.1, 247.6),
}
K_DEFAULT = intrinsics(525.0, 525.0, 319.5, 239.5)
OPTIONS = {
    "intrinsics": "fx,fy,cx,cy instead of the freiburg calibration",
    "poses": "true (default: world_from_camera from groundtruth.txt when present) or false",
}
POSE_EXACT_S = 0.001
POSE_MAX_GAP_S = 0.1


def decode_depth(raw: np.ndarray) -> np.ndarray:
    """TUM depth PNG values -> metres (0 = none)."""
    return png_depth_m(raw, DEPTH_SCALE)


def read_list(path: Path) -> list[tuple[float, str]]:
    out = []
    for line in read_text(NAME, path, path.name).splitlines():
        if not line.strip() or line.lstrip().startswith("#"):
            continue
        p = line.split()
        try:
            out.append((float(p[0]), p[1]))
        except (ValueError, IndexError):
            raise layout_error(NAME, path, f"malformed line {line!r}") from None
    return out


def associate(
    a: list[tuple[float, str]], b: list[tuple[float, str]], max_dt: float = MAX_DT_S
) -> list[tuple[int, int]]:
    """One-to-one pairs (index in a, index in b) with |t_a - t_b| < max_dt, closest first."""
    tb = np.array([t for t, _ in b], dtype=np.float64)
    order = np.argsort(tb)
    tb_sorted = tb[order]
    cands = []
    for i, (ta, _) in enumerate(a):
        lo, hi = np.searchsorted(tb_sorted, [ta - max_dt, ta + max_dt])
        cands += [
            (abs(ta - tb_sorted[k]), i, int(order[k]))
            for k in range(lo, hi)
            if abs(ta - tb_sorted[k]) < max_dt
        ]
    cands.sort()
    used_a, used_b, pairs = set(), set(), []
    for _, i, j in cands:
        if i not in used_a and j not in used_b:
            used_a.add(i)
            used_b.add(j)
            pairs.append((i, j))
    return sorted(pairs)


def sensor_K(name: str) -> np.ndarray:
    return next((K for key, K in K_BY_SENSOR.items() if key in name), K_DEFAULT)


def read_groundtruth(path: Path) -> tuple[np.ndarray, np.ndarray]:
    """``groundtruth.txt``: timestamps (N,) and rows ``tx ty tz qx qy qz qw`` (N, 7), sorted by time."""
    rows = []
    for line in read_text(NAME, path, path.name).splitlines():
        if not line.strip() or line.lstrip().startswith("#"):
            continue
        try:
            values = [float(x) for x in line.split()]
        except ValueError:
            raise layout_error(NAME, path, f"malformed line {line!r}") from None
        if len(values) != 8:
            raise layout_error(NAME, path, f"expected 'timestamp tx ty tz qx qy qz qw', got {line!r}")
        rows.append(values)
    if not rows:
        raise layout_error(NAME, path, "no pose")
    a = np.array(sorted(rows))
    return a[:, 0], a[:, 1:]


def quaternion_to_rotation(q) -> np.ndarray:
    """3x3 rotation of a quaternion ``(qx, qy, qz, qw)`` (normalised first)."""
    x, y, z, w = np.asarray(q, np.float64) / np.linalg.norm(q)
    return np.array(
        [
            [1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
            [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
            [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)],
        ]
    )


def _slerp(q0: np.ndarray, q1: np.ndarray, a: float) -> np.ndarray:
    q0, q1 = q0 / np.linalg.norm(q0), q1 / np.linalg.norm(q1)
    dot = float(np.dot(q0, q1))
    if dot < 0:
        q1, dot = -q1, -dot
    if dot > 0.9995:
        q = q0 + a * (q1 - q0)
        return q / np.linalg.norm(q)
    theta = np.arccos(dot)
    return (np.sin((1 - a) * theta) * q0 + np.sin(a * theta) * q1) / np.sin(theta)


def pose_at(times: np.ndarray, poses: np.ndarray, t: float) -> np.ndarray | None:
    """4x4 ``world_from_camera`` at time ``t`` (see the module docstring), or None."""
    k = int(np.searchsorted(times, t))
    near = [i for i in (k - 1, k) if 0 <= i < len(times)]
    best = min(near, key=lambda i: abs(times[i] - t))
    if abs(times[best] - t) <= POSE_EXACT_S:
        row = poses[best]
    elif 0 < k < len(times) and times[k] - times[k - 1] <= POSE_MAX_GAP_S:
        a = (t - times[k - 1]) / (times[k] - times[k - 1])
        p0, p1 = poses[k - 1], poses[k]
        row = np.concatenate([(1 - a) * p0[:3] + a * p1[:3], _slerp(p0[3:], p1[3:], a)])
    else:
        return None
    M = np.eye(4)
    M[:3, :3] = quaternion_to_rotation(row[3:])
    M[:3, 3] = row[:3]
    return M


def scan(src: Path, split: str | None, options: dict) -> list[SourceFrame]:
    use_poses = option_choice(NAME, options, "poses", (True, False), True)
    depth_list, rgb_list = read_list(src / "depth.txt"), read_list(src / "rgb.txt")
    K, origin = option_intrinsics(options, sensor_K(src.resolve().name))
    gt = src / "groundtruth.txt"
    trajectory = read_groundtruth(gt) if use_poses and gt.is_file() else None
    frames = []
    for i, j in associate(depth_list, rgb_list):
        files = {
            "rgb": listed_path(NAME, src, src / "rgb.txt", rgb_list[j][1]),
            "depth": listed_path(NAME, src, src / "depth.txt", depth_list[i][1]),
        }
        for role, p in files.items():
            if not p.is_file():
                raise layout_error(NAME, p, f"{role} file listed in {role}.txt not found")
        frames.append(
            SourceFrame(
                f"{depth_list[i][0]:.6f}",
                {k: str(v) for k, v in files.items()},
                {
                    "K": K.tolist(),
                    "K_origin": origin,
                    "dt_s": abs(depth_list[i][0] - rgb_list[j][0]),
                    "pose": None if trajectory is None else _pose_list(pose_at(*trajectory, rgb_list[j][0])),
                    "poses": trajectory is not None,
                },
            )
        )
    return frames


def _pose_list(M: np.ndarray | None) -> list | None:
    return None if M is None else M.tolist()


def load(src: SourceFrame) -> FrameData:
    rgb, raw = read_rgb_and_depth(NAME, src, "RGB image", "depth PNG")
    pose = src.meta.get("pose")
    extra = {"depth_encoding": "uint16 PNG, metres = value / 5000", "intrinsics_from": src.meta["K_origin"]}
    if src.meta.get("poses"):
        extra["pose"] = "groundtruth.txt" if pose is not None else "none"
    return FrameData(
        rgb=rgb,
        z_depth=decode_depth(raw),
        K=np.array(src.meta["K"]),
        world_from_camera=None if pose is None else np.array(pose),
        extra=extra,
    )


FORMAT = importer_format(
    __name__,
    title="TUM RGB-D sequence (Kinect v1, depth registered to RGB)",
    layout="<sequence>/{rgb.txt,depth.txt,rgb/*.png,depth/*.png (uint16, m = v/5000)}",
    options=OPTIONS,
    role="raw",
)


# --------------------------------------------------------------------------- export

DEFAULT_FPS = 30.0


def _fps(settings: dict) -> float:
    from datasets.export import ExportError

    fps = settings["options"].get("fps", DEFAULT_FPS)
    if isinstance(fps, bool) or not isinstance(fps, int | float) or not 0 < fps <= 1000:
        raise ExportError(f"tum: option fps={fps!r} must be a number in (0, 1000]")
    return float(fps)


def export_assign(frames: list, settings: dict) -> list[dict]:
    from datasets.export import ExportError, camera_key, check_rigid, frame_timestamp, rotation_to_quaternion

    first = frames[0]
    for info in frames:
        if camera_key(info) != camera_key(first):
            raise ExportError(
                f"{Path(info.folder) / 'camera.json'}: K or size differs from frame {first.index:06d}'s; "
                "a TUM sequence has one camera (export frames of one camera, --frames SEL)"
            )
        check_rigid(info, NAME)
    fps = _fps(settings)
    out = []
    for info in frames:
        stamp = f"{frame_timestamp(info.index, fps):.6f}"
        M = np.asarray(info.world_from_camera, np.float64)
        out.append(
            {
                "split": None,
                "timestamp": stamp,
                "rgb": f"rgb/{stamp}.png",
                "depth": f"depth/{stamp}.png",
                "pose": M[:3, 3].tolist() + rotation_to_quaternion(M[:3, :3]).tolist(),
                "K": np.asarray(info.K).tolist(),
            }
        )
    return out


def export_write(files, frame, target: dict, settings: dict) -> dict:
    from datasets.export import encode_depth_png

    depth, dropped = encode_depth_png(frame.z_depth, 1.0 / DEPTH_SCALE)
    files.rgb_png(target["rgb"], frame.rgb)
    files.png16(target["depth"], depth)
    warnings = ["depth beyond 13.1 m (65535 / 5000) written as none"] if dropped else []
    return {
        "counts": {"gt_pixels": int(np.count_nonzero(depth)), "gt_beyond_range": dropped},
        "warnings": warnings,
    }


def export_finish(files, targets: list[dict], records: list[dict], settings: dict) -> None:
    from datasets.export import float_text

    head = "# exported by dtof export tum\n"
    files.text(
        "rgb.txt",
        "# color images\n"
        + head
        + "# timestamp filename\n"
        + "".join(f"{t['timestamp']} {t['rgb']}\n" for t in targets),
    )
    files.text(
        "depth.txt",
        "# depth maps\n"
        + head
        + "# timestamp filename\n"
        + "".join(f"{t['timestamp']} {t['depth']}\n" for t in targets),
    )
    files.text(
        "associations.txt",
        "".join(f"{t['timestamp']} {t['rgb']} {t['timestamp']} {t['depth']}\n" for t in targets),
    )
    files.text(
        "groundtruth.txt",
        "# ground truth trajectory\n"
        + head
        + "# timestamp tx ty tz qx qy qz qw\n"
        + "".join(t["timestamp"] + " " + " ".join(float_text(v) for v in t["pose"]) + "\n" for t in targets),
    )


EXPORT = exporter_format(
    __name__,
    title="TUM RGB-D (associate.py, evaluate_ate.py, SLAM and reconstruction tools)",
    layout="rgb/<t>.png, depth/<t>.png (uint16, m = v/5000), rgb.txt, depth.txt, associations.txt, "
    "groundtruth.txt (t tx ty tz qx qy qz qw)",
    options={"fps": f"frame rate of the timestamps (default {DEFAULT_FPS:g})"},
)
