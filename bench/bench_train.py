"""Benchmark of the trainer: training throughput of dtof_tiny on this machine, and the latency of
the weight-free baselines (nearest fill, IP-Basic) at 640x480 with 500 points.

``run(quick)`` returns measured figures; ``bench/run_all.py`` collects them.
"""

from __future__ import annotations

import tempfile
import time
from pathlib import Path


def run(quick: bool = True) -> dict:
    import numpy as np
    import torch

    from trainer.baselines import ip_basic, nearest_fill
    from trainer.data import DataConfig, write_synthetic_dataset
    from trainer.train import TrainConfig, train

    out: dict = {"torch_threads": torch.get_num_threads()}
    with tempfile.TemporaryDirectory() as tmp:
        root = Path(tmp) / "synth"
        write_synthetic_dataset(root, 8, 128, 96, seed=0)
        steps = 20 if quick else 200
        data = DataConfig(data_dirs=(str(root),), pipeline="paper_train", crop_pixels=(3000, 6000))
        cfg = TrainConfig(
            data=data,
            out_dir=str(Path(tmp) / "run"),
            model="dtof_tiny",
            iterations=steps + 5,
            batch_size=4,
            warmup_fraction=0.0,
            max_tokens_per_patch=2.0,
            num_workers=0,
            checkpoint_every=10**9,
            log_every=10**9,
            image_every=0,
            device="cpu",
        )
        train(cfg, stop_at_step=5, progress=False)  # warm-up: first shapes, allocator, imports
        t0 = time.perf_counter()
        res = train(cfg, progress=False)
        dt = time.perf_counter() - t0
        out["train_dtof_tiny_cpu_steps_per_s"] = steps / dt
        out["train_dtof_tiny_cpu_batch"] = 4
        out["train_dtof_tiny_crop_pixels"] = list(data.crop_pixels)
        out["train_dtof_tiny_final_loss"] = float(np.mean(res.losses[-5:]))

    rng = np.random.default_rng(0)
    H, W = 480, 640
    yy, xx = np.mgrid[:H, :W]
    z = (2.0 + 0.004 * xx + 0.002 * yy).astype(np.float32)
    sparse = np.zeros_like(z)
    idx = rng.choice(H * W, 500, replace=False)
    sparse.flat[idx] = z.flat[idx]
    rgb = np.zeros((H, W, 3), np.uint8)
    reps = 3 if quick else 20
    for name, fn in (("nearest_fill", nearest_fill), ("ip_basic", ip_basic)):
        fn(rgb, sparse)
        t0 = time.perf_counter()
        for _ in range(reps):
            pred = fn(rgb, sparse)
        out[f"{name}_640x480_ms"] = 1000 * (time.perf_counter() - t0) / reps
        out[f"{name}_640x480_rel_plane"] = float(np.mean(np.abs(pred - z) / z))
    return out


if __name__ == "__main__":
    import json

    print(json.dumps(run(quick=True), indent=2))
