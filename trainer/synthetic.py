"""Procedurally generated frame folders (analytic box rooms) for smoke tests and benchmarks."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from frameio import frame_dir
from frameio.camera import intrinsics


def write_synthetic_dataset(
    out_dir: str | Path, n_frames: int, width: int = 64, height: int = 48, seed: int = 0
) -> list[Path]:
    """Write ``n_frames`` procedurally generated frame folders (analytic geometry) for smoke tests.

    Each frame is a box room (floor, ceiling, walls) with a few fronto-parallel panels; ``z_depth``
    is exact (ray-plane intersections), RGB colours each surface with a texture whose brightness
    falls with distance, so depth is partly predictable from the image. Writes rgb.png,
    z_depth.exr, mask.png and camera.json in the frame-folder format; returns the folders.
    """
    from frameio import Camera, commit_frame_dir, write_camera, write_exr, write_mask, write_rgb

    out_dir = Path(out_dir)
    folders = []
    for index in range(n_frames):
        rng = np.random.default_rng(np.random.SeedSequence([seed, index]))
        f = width * rng.uniform(0.7, 1.1)
        K = intrinsics(f, f, width / 2 - 0.5, height / 2 - 0.5)
        u, v = np.meshgrid(np.arange(width) + 0.0, np.arange(height) + 0.0)
        dx, dy = (u - K[0, 2]) / f, (v - K[1, 2]) / f  # ray direction (dx, dy, 1)
        room_w, room_h = rng.uniform(3, 6), rng.uniform(2.4, 3.2)
        back = rng.uniform(3, 8)
        cam_y = rng.uniform(-0.3, 0.3) * room_h
        cam_x = rng.uniform(-0.3, 0.3) * room_w
        z = np.full((height, width), back)
        surf = np.zeros((height, width), np.int64)
        planes = [  # (axis value along x or y, coefficient array, surface id)
            ((room_h / 2 - cam_y), dy, 1),
            ((-room_h / 2 - cam_y), dy, 2),
            ((room_w / 2 - cam_x), dx, 3),
            ((-room_w / 2 - cam_x), dx, 4),
        ]
        for offset, coef, sid in planes:
            with np.errstate(divide="ignore", invalid="ignore"):
                t = offset / coef
            hit = np.isfinite(t) & (t > 0) & (t < z)
            z[hit], surf[hit] = t[hit], sid
        for p in range(int(rng.integers(1, 4))):
            pz = rng.uniform(1.0, back * 0.8)
            cx, cy = rng.uniform(-1, 1) * room_w / 3, rng.uniform(-1, 1) * room_h / 4
            hw_, hh_ = rng.uniform(0.3, 1.0), rng.uniform(0.3, 1.0)
            x, y = dx * pz + cam_x, dy * pz + cam_y
            hit = (np.abs(x - cx) < hw_) & (np.abs(y - cy) < hh_) & (pz < z)
            z[hit], surf[hit] = pz, 5 + p
        colours = rng.uniform(0.2, 1.0, size=(8, 3))
        shade = np.clip(1.6 / (0.4 + z), 0.1, 1.0)
        texture = 0.85 + 0.15 * np.sin(u * rng.uniform(0.3, 0.8)) * np.cos(v * rng.uniform(0.3, 0.8))
        rgb = np.clip(colours[surf] * (shade * texture)[..., None] * 255, 0, 255).astype(np.uint8)
        mask = np.ones((height, width), bool)
        if rng.random() < 0.5:  # an open doorway: no geometry there
            x0 = int(rng.integers(0, width - width // 4))
            hole = np.zeros_like(mask)
            hole[: height // 3, x0 : x0 + width // 6] = True
            hole &= surf == 0
            mask &= ~hole
        z = np.where(mask, z, 0.0).astype(np.float32)
        rgb[~mask] = 0
        with commit_frame_dir(out_dir, index, if_finished="replace") as tmp:
            write_rgb(tmp / "rgb.png", rgb)
            write_exr(tmp / "z_depth.exr", z)
            write_mask(tmp / "mask.png", mask)
            camera = Camera(
                K=K,
                width=width,
                height=height,
                world_from_camera=np.eye(4),
                extra={"versions": {"generator": "trainer.synthetic"}},
            )
            write_camera(tmp, camera)
        folders.append(frame_dir(out_dir, index))
    return folders
