"""Sim-to-real check on the real RGB-D frames of ``../shared/real-samples/rgbd-open3d/`` (measure
on them, never train).

The frames are decoded by the ``rgbd_open3d`` importer (``datasets``: each part with its
dataset's published encoding and intrinsics), in memory, without writing frame folders.

Protocol (the paper's random-point benchmark on real sensor depth): per frame, ``n_points`` (500)
valid pixels of the sensor's own depth are drawn at random (seed from ``(seed, frame index)``),
every method completes from them, and Rel and delta<1.025 are scored on the *other* valid pixels
(the drawn ones are excluded). Methods: the model, linear (Delaunay) interpolation, IP-Basic and
nearest fill, all on the same points; the model may run at a reduced size (``max_side``: the image
is area-downscaled, the points are kept by ``preprocess.resize_sparse``, the prediction is resized
back bilinearly) so that a model trained on small renders sees its training density.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import cv2
import numpy as np

from frameio import FrameError
from trainer.metrics import depth_metrics

REAL_ROOT = Path(__file__).resolve().parents[2] / "shared" / "real-samples" / "rgbd-open3d"
"""Default location: ``<repo>/../shared/real-samples/rgbd-open3d`` (the workspace layout)."""
REDWOOD_K = (525.0, 525.0, 319.5, 239.5)


@dataclass(frozen=True)
class RealFrame:
    """One real RGB-D frame."""

    name: str
    """``redwood_00000``, ``tum``, ``sun``, ``nyu``."""
    rgb: np.ndarray
    """HxWx3 uint8."""
    z_depth: np.ndarray
    """HxW float32 metres, 0 where the sensor has no depth."""
    K: np.ndarray
    """3x3 intrinsics, pixels."""


def load_rgbd_open3d(root: str | Path = REAL_ROOT) -> list[RealFrame]:
    """The eight frames (five Redwood, then NYU raw, SUN RGB-D, TUM) with depth in metres."""
    from datasets import get_format

    root = Path(root)
    if not root.is_dir():
        raise FrameError(f"{root}: real-sample folder not found")
    fmt = get_format("rgbd_open3d")
    frames = []
    for src in sorted(
        fmt.scan(root, None, {}), key=lambda f: (not f.source_id.startswith("redwood"), f.source_id)
    ):
        data = fmt.load(src)
        z = np.where(data.valid_mask(), data.z_depth, 0.0).astype(np.float32)
        frames.append(RealFrame(src.source_id.replace("/", "_"), data.rgb, z, np.asarray(data.K, np.float64)))
    return frames


def random_points(z: np.ndarray, n: int, seed: int, name: str = "depth") -> tuple[np.ndarray, np.ndarray]:
    """(sparse map with ``n`` random valid pixels of ``z``, their boolean mask): the ``sweep:n``
    protocol of :mod:`sensors.protocols` (``random500`` for n = 500), so that "500 random points"
    means the same draw here and in ``dtof eval``. ``name``: the frame, for errors."""
    from sensors.protocols import make_protocol_input

    valid = int(np.count_nonzero(z > 0))
    if valid < n:
        raise FrameError(f"{name}: only {valid} valid depth pixels, {n} points asked for")
    sparse = np.asarray(make_protocol_input(f"sweep:{n}", z, np.eye(3), seed), dtype=np.float32)
    return sparse, sparse > 0


class DownscaledCompleter:
    """Run a completer at a smaller size: RGB area-resized so its longer side is ``max_side``, the
    sparse points kept by ``preprocess.resize_sparse``, the prediction resized back bilinearly."""

    def __init__(self, completer, max_side: int):
        self.completer, self.max_side = completer, int(max_side)

    def __call__(self, rgb, sparse, K=None):
        import torch

        from trainer.preprocess import resize_sparse

        H, W = rgb.shape[:2]
        s = self.max_side / max(H, W)
        if s >= 1:
            return self.completer(rgb, sparse, K)
        h, w = int(round(H * s)), int(round(W * s))
        small = cv2.resize(rgb, (w, h), interpolation=cv2.INTER_AREA)
        t = torch.from_numpy(np.ascontiguousarray(sparse, dtype=np.float32))[None, None]
        zt, _ = resize_sparse(t, t > 0, (h, w))
        pred = self.completer(small, zt[0, 0].numpy(), K)
        if hasattr(self.completer, "last_seconds"):
            self.last_seconds = self.completer.last_seconds
        return cv2.resize(pred, (W, H), interpolation=cv2.INTER_LINEAR)


def evaluate_real(methods: dict, frames: list[RealFrame], n_points: int = 500, seed: int = 0) -> dict:
    """Per method: per-frame and mean Rel / delta<1.025 (and the other metrics) on the valid pixels
    not used as input. JSON-able."""
    out: dict = {"n_points": n_points, "seed": seed, "frames": [f.name for f in frames], "methods": {}}
    for m in methods:
        out["methods"][m] = {"per_frame": {}}
    for i, f in enumerate(frames):
        frame_seed = int(np.random.SeedSequence([seed, i]).generate_state(1)[0])
        sparse, chosen = random_points(f.z_depth, n_points, frame_seed, f.name)
        score = (f.z_depth > 0) & ~chosen
        for m, fn in methods.items():
            out["methods"][m]["per_frame"][f.name] = depth_metrics(fn(f.rgb, sparse, f.K), f.z_depth, score)
    for m in methods:
        rows = list(out["methods"][m]["per_frame"].values())
        out["methods"][m]["mean"] = {k: float(np.mean([r[k] for r in rows])) for k in ("rel", "delta_1025")}
    return out


def markdown_real(result: dict) -> str:
    """Table: per frame Rel % and the mean Rel % / delta<1.025 % per method."""
    names = result["frames"]
    lines = [
        f"Real RGB-D (rgbd-open3d), {result['n_points']} random sensor points, seed {result['seed']}; "
        "scored on the other valid pixels.\n",
        "| Method | " + " | ".join(names) + " | mean Rel % | mean δ<1.025 % |",
        "|---|" + "---|" * (len(names) + 2),
    ]
    for m, e in result["methods"].items():
        cells = [f"{100 * e['per_frame'][n]['rel']:.2f}" for n in names]
        lines.append(
            f"| {m} | " + " | ".join(cells) + f" | {100 * e['mean']['rel']:.2f} | "
            f"{100 * e['mean']['delta_1025']:.2f} |"
        )
    return "\n".join(lines) + "\n"


def evaluate_real_seeds(
    methods: dict, frames: list[RealFrame], n_points: int = 500, seeds=(0, 1, 2, 3, 4)
) -> dict:
    """:func:`evaluate_real` once per point seed. Returns ``{"n_points", "frames", "seeds",
    "per_seed": {seed: evaluate_real's result}, "methods": {m: {"mean": {...}, "min": {...},
    "max": {...}}}}``: the mean, lowest and highest over the seeds of each method's per-seed mean
    Rel and delta<1.025 (fractions, 0..1). JSON-able."""
    seeds = [int(s) for s in seeds]
    if not seeds:
        raise ValueError("evaluate_real_seeds: no seeds given")
    per_seed = {str(s): evaluate_real(methods, frames, n_points, s) for s in seeds}
    out: dict = {
        "n_points": n_points,
        "frames": [f.name for f in frames],
        "seeds": seeds,
        "per_seed": per_seed,
    }
    out["methods"] = {}
    for m in methods:
        stats: dict = {"mean": {}, "min": {}, "max": {}}
        for key in ("rel", "delta_1025"):
            for stat, value in seed_range([r["methods"][m]["mean"][key] for r in per_seed.values()]).items():
                stats[stat][key] = value
        out["methods"][m] = stats
    return out


def seed_range(values) -> dict:
    """``{"mean", "min", "max"}`` (floats) of one metric's per-seed values."""
    v = np.asarray(values, np.float64)
    return {"mean": float(v.mean()), "min": float(v.min()), "max": float(v.max())}


def markdown_real_seeds(result: dict) -> str:
    """Table of :func:`evaluate_real_seeds`: per method the mean Rel % and delta<1.025 % over the
    seeds with their range, and per seed the mean Rel %."""
    seeds = result["seeds"]
    lines = [
        f"Real RGB-D (rgbd-open3d: {', '.join(result['frames'])}), {result['n_points']} random sensor "
        f"points per frame, point seeds {', '.join(map(str, seeds))}; scored on the other valid pixels.\n",
        "| Method | Rel % (seed range) | δ<1.025 % (seed range) | "
        + " | ".join(f"Rel % seed {s}" for s in seeds)
        + " |",
        "|---|---|---|" + "---|" * len(seeds),
    ]
    for m, e in result["methods"].items():
        per = [100 * result["per_seed"][str(s)]["methods"][m]["mean"]["rel"] for s in seeds]
        lines.append(
            f"| {m} | {100 * e['mean']['rel']:.2f} "
            f"({100 * e['min']['rel']:.2f}-{100 * e['max']['rel']:.2f}) | "
            f"{100 * e['mean']['delta_1025']:.2f} ({100 * e['min']['delta_1025']:.2f}-"
            f"{100 * e['max']['delta_1025']:.2f}) | " + " | ".join(f"{v:.2f}" for v in per) + " |"
        )
    return "\n".join(lines) + "\n"


__all__ = [
    "DownscaledCompleter",
    "RealFrame",
    "evaluate_real",
    "evaluate_real_seeds",
    "load_rgbd_open3d",
    "markdown_real",
    "markdown_real_seeds",
    "random_points",
    "seed_range",
]
