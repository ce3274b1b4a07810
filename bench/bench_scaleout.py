"""Scale-out benchmark (issue 16): can the data loader feed the training step, and how does
``dtof render --engine ray`` scale with workers?

- Data loader: samples/s of the paper's training samples (crops of 300k-450k pixels, online
  simulator ``paper_train``, nearest fill and log normalisation in the worker via
  ``collate_prepared``) from frame folders and from tar shards, with 0 and 2 workers.
- Training step: forward + backward + AdamW of ``dtof_vits`` (batch 1, 476x630, the middle of the
  paper's token ranges: 1400 RGB and 1000 depth tokens) on this machine's CPU; the loader keeps up
  when ``samples/s >= batch / step_s``.
- Rendering: frames/min of ``dtof render --engine ray`` (tabletop, 64x48, 1 spp in quick mode)
  with 1 and 2 workers, and the single-process local run for reference.

``run(quick)`` returns measured figures; ``bench/run_all.py`` collects them.
"""

from __future__ import annotations

import tempfile
import time
from pathlib import Path


def _loader_rate(source: str, workers: int, batches: int, seed: int = 0) -> float:
    import torch

    from trainer.data import (
        DataConfig,
        FrameDataset,
        StepBatchSampler,
        collate_prepared,
        worker_init,
    )

    cfg = DataConfig(data_dirs=(source,), pipeline="paper_train")
    ds = FrameDataset(cfg)
    sampler = StepBatchSampler(len(ds), 2, batches + 1, cfg, seed)
    loader = torch.utils.data.DataLoader(
        ds,
        batch_sampler=sampler,
        num_workers=workers,
        collate_fn=collate_prepared,
        worker_init_fn=worker_init,
        multiprocessing_context="forkserver" if workers else None,
    )
    it = iter(loader)
    next(it)  # worker start-up and first decode are not throughput
    t0 = time.perf_counter()
    n = sum(b["image"].shape[0] for b in it)
    return n / (time.perf_counter() - t0)


def _train_step_s(steps: int) -> float:
    import torch

    from trainer.losses import depth_completion_loss
    from trainer.models.registry import build_model

    torch.manual_seed(0)
    model = build_model("dtof_vits")
    opt = torch.optim.AdamW([p for p in model.parameters() if p.requires_grad], lr=1e-5)
    image = torch.randn(1, 3, 476, 630)
    depth = torch.rand(1, 3, 476, 630) * 2 - 1
    gt = torch.rand(1, 1, 476, 630) * 3 + 1
    valid = torch.ones_like(gt, dtype=torch.bool)
    K = torch.tensor([[[500.0, 0, 315], [0, 500.0, 238], [0, 0, 1]]])
    times = []
    for i in range(steps + 1):
        t0 = time.perf_counter()
        out = model(image, depth, rgb_tokens=1400, depth_tokens=1000)
        loss, _ = depth_completion_loss(
            out["depth"].exp(), out["mask_logits"], gt, valid, K, generator=torch.Generator().manual_seed(i)
        )
        opt.zero_grad(set_to_none=True)
        loss.backward()
        opt.step()
        if i:  # the first step allocates and is not timed
            times.append(time.perf_counter() - t0)
    return float(sorted(times)[len(times) // 2])


def _render_rate(tmp: Path, engine: str, workers: int, count: int, samples: int) -> float:
    """Frames per minute of a render: ``single`` is one process (the studio's render in a fresh
    interpreter: bpy never shares one with torch), ``ray`` the frames as :mod:`farm` tasks on a
    private Ray cluster of ``workers`` CPUs (what ``dtof render --engine ray`` runs), by library
    calls."""
    from farm import render_job, run_job
    from studio.options import render_args
    from tests.helpers.studio_runs import ROOT
    from trainer.fresh_process import render_dataset

    out = tmp / f"render_{engine}_{workers}"
    values = dict(
        recipe=str(ROOT / "scenes" / "tabletop.toml"),
        count=count,
        seed=0,
        out=str(out),
        width=64,
        height=48,
        samples=samples,
        no_denoise=True,
        threads=1,
    )
    t0 = time.perf_counter()
    if engine == "single":
        counts = render_dataset(**values)
    else:
        job = render_job(vars(render_args(**values)), list(range(count)), engine=engine)
        counts = run_job(job, engine=engine, workers=workers, progress=False)
    dt = time.perf_counter() - t0
    if counts["failed"] or counts["ok"] != count:
        raise RuntimeError(f"render {engine} x{workers}: {counts}")
    return count / dt * 60.0


def run(quick: bool = True) -> dict:
    import os

    import torch

    from frameio import pack
    from trainer.data import write_synthetic_dataset

    torch.set_num_threads(1)
    out: dict = {"cpus": os.cpu_count(), "load_average_1min": os.getloadavg()[0]}
    with tempfile.TemporaryDirectory() as tmp:
        tmp = Path(tmp)
        write_synthetic_dataset(tmp / "synth", 4 if quick else 16, 640, 480, seed=0)
        pack([tmp / "synth"], tmp / "shards", shard_size=2)
        batches = 4 if quick else 20
        for name, source in (("folders", tmp / "synth"), ("shards", tmp / "shards")):
            for workers in (0, 2):
                out[f"loader_{name}_{workers}w_samples_per_s"] = round(
                    _loader_rate(str(source), workers, batches), 3
                )
        step = _train_step_s(2 if quick else 5)
        out["train_step_dtof_vits_cpu_s"] = round(step, 3)
        out["train_step_tokens"] = {"rgb": 1400, "depth": 1000, "batch": 1, "input": [476, 630]}
        out["loader_keeps_up_cpu"] = out["loader_folders_2w_samples_per_s"] >= 1.0 / step
        count, spp = (4, 1) if quick else (12, 4)
        out["render_frames"] = {"count": count, "size": [64, 48], "spp": spp, "recipe": "tabletop"}
        out["render_single_process_frames_per_min"] = round(_render_rate(tmp, "single", 1, count, spp), 2)
        for workers in (1, 2):
            out[f"render_ray_{workers}w_frames_per_min"] = round(
                _render_rate(tmp, "ray", workers, count, spp), 2
            )
    return out


if __name__ == "__main__":
    import json
    import sys

    print(json.dumps(run(quick="--full" not in sys.argv), indent=1))
