"""Named end-to-end training recipes (``python -m trainer.recipes small-cpu``).

A recipe renders (or reuses) its datasets, trains, and evaluates the result on held-out renders and
on the real RGB-D frames of ``trainer.real_eval`` against linear interpolation, IP-Basic and
nearest fill. Every stage skips finished work: renders already present are reused, the training
resumes from ``<out>/checkpoint.pt`` (``trainer.train``), so an interrupted run continues.

``small-cpu``: a CPU-sized model trained from our renders only, in a few hours on 2 cores:

- renders: every shipped recipe (``indoor_room``, ``office``, ``kitchen``, ``tabletop``,
  ``street``) with its defaults (camera pipeline on), 200 frames each at 160x120, 16 spp, seed 0,
  without the Mitsuba export (training reads only the Cycles passes; 2-4.5 s per frame on 2 free
  cores, about an hour for the 1000), the first 20 of each held out of training. Before
  2026-12-24 it was 800 frames of ``indoor_room`` alone, of the look before the realism work;
- model: ``dtof_tiny`` (1.65 M parameters) with ``residual_depth`` and ``guidance`` (the demo's
  from-scratch configuration, docs/model.md) and ``depth_fill = "linear"``: the head corrects a
  linear interpolation of the points instead of their nearest fill (with the nearest-fill base the
  same run beat linear interpolation in Rel on the real frames, 3.82 vs 4.25 %, but not in
  delta<1.025, 68.5 vs 70.2 %), config version 2 (normalised decoder);
- data: crops of 5-12k pixels with 100-1200 random points (``flash:100-1200``): around the density
  of 500 points on a 160x120 image, the size the real frames are completed at (``real_max_side``);
- training: 4000 steps of batch 6, AdamW lr 1e-3 on both groups halved every 1300 steps, 10 %
  low-resolution warm-up, the MoGe losses (0.5 s per step measured on the 2-core machine with
  other jobs at lower priority: about 35 min);
- evaluation: ``random500`` on the held-out renders and the real-frame table (500 points, seed 0),
  written to ``<out>/eval/`` (``eval.md``, ``real.md``, ``real.json``).
"""

from __future__ import annotations

import argparse
import dataclasses
import json
from dataclasses import dataclass, field
from pathlib import Path

from frameio.errors import ConfigError

REPO = Path(__file__).resolve().parent.parent


@dataclass(frozen=True)
class RenderSpec:
    """One dataset of a recipe: ``dtof render --recipe scenes/<recipe>.toml``."""

    recipe: str
    """Scene recipe name (``scenes/<recipe>.toml``)."""
    count: int
    """Frames."""
    width: int = 160
    """Pixels."""
    height: int = 120
    """Pixels."""
    samples: int = 16
    """Cycles samples per pixel."""
    seed: int = 0
    """Dataset seed."""
    mitsuba: bool = False
    """Also write the Mitsuba export (``scene/``, baked textures); training never reads it."""


@dataclass(frozen=True)
class Recipe:
    """Everything a recipe run needs; see the module docstring for ``small-cpu``."""

    name: str
    renders: tuple[RenderSpec, ...]
    root: str
    """Folder of the rendered datasets (``<root>/<recipe>/``)."""
    out_dir: str
    """Run folder: checkpoint.pt (resumable), model.pt (its weights-only export, what eval and
    ``dtof infer`` need), TensorBoard logs, eval/."""
    held_out: int
    """The first frames of every dataset, kept out of training and evaluated."""
    model: str
    model_overrides: dict
    data: dict
    """``DataConfig`` fields (besides data_dirs / frames)."""
    train: dict
    """``TrainConfig`` fields (besides data / out_dir / model / model_overrides)."""
    real_points: int = 500
    """Random sensor points per real frame."""
    real_max_side: int = 160
    """The model completes real frames at this longer side (training density), scored at full size."""
    protocols: tuple[str, ...] = ("random500",)
    """Protocols on the held-out renders."""
    extra: dict = field(default_factory=dict)


RECIPES: dict[str, Recipe] = {
    "small-cpu": Recipe(
        name="small-cpu",
        renders=tuple(
            RenderSpec(name, 200, seed=0)
            for name in ("indoor_room", "office", "kitchen", "tabletop", "street")
        ),
        root="renders/small",
        out_dir="runs/small",
        held_out=20,
        model="dtof_tiny",
        model_overrides={"residual_depth": True, "guidance": True, "depth_fill": "linear"},
        data={
            "pipeline": "flash:100-1200",
            "crop_pixels": (5000, 12000),
            "aspect_range": (0.75, 1.6),
            "max_zoom": 1.5,
        },
        train={
            "iterations": 4000,
            "batch_size": 6,
            "lr_encoder": 1e-3,
            "lr_decoder": 1e-3,
            "lr_halving_steps": 1300,
            "warmup_fraction": 0.1,
            "max_tokens_per_patch": 2.0,
            "num_workers": 1,
            "checkpoint_every": 250,
            "log_every": 25,
            "image_every": 1000,
            "device": "cpu",
            "amp": "off",
            "seed": 0,
            "working_max_side": 160,
        },
    ),
}
RECIPE_NAMES = tuple(RECIPES)

TRAIN_PRESETS: dict[str, str] = {"cpu-small": "small-cpu"}
"""``dtof train --preset NAME``: the recipe whose model, crops, simulator and schedule the run
starts from (the flags given change them). ``cpu-small``: ``small-cpu``'s ``dtof_tiny`` (residual +
guided, linear fill), crops of 5-12k pixels (a 160x120 frame holds 19.2k), 100-1200 random points,
batch 6, lr 1e-3, one loader worker, CPU without autocast, working size 160 px: about 0.5 s a step
on 2 cores, so ``--iterations 200`` is a two-minute run and the recipe's 4000 steps about 35 min."""


def preset_config(name: str, data_dirs, out_dir: str | Path, model_overrides: dict | None = None):
    """The ``TrainConfig`` of ``dtof train --preset NAME`` on ``data_dirs`` (every frame: pass
    ``--frames`` to hold some out); ``model_overrides`` are added to the preset's."""
    from trainer.data import DataConfig
    from trainer.train import TrainConfig

    if name not in TRAIN_PRESETS:
        raise ConfigError(f"unknown training preset {name!r}; known: {', '.join(TRAIN_PRESETS)}")
    recipe = RECIPES[TRAIN_PRESETS[name]]
    return TrainConfig(
        data=DataConfig(data_dirs=tuple(str(d) for d in data_dirs), **recipe.data),
        out_dir=str(out_dir),
        model=recipe.model,
        model_overrides={**recipe.model_overrides, **(model_overrides or {})},
        **recipe.train,
    )


def frames_done(folder: Path) -> int:
    """Finished frames of a rendered dataset folder (``NNNNNN/`` with its camera.json); 0 if none."""
    if not folder.is_dir():
        return 0
    return sum(1 for p in folder.glob("[0-9]" * 6) if (p / "camera.json").is_file())


def render_stage(recipe: Recipe) -> list[Path]:
    """Render each dataset that has fewer finished frames than asked (the studio's render in a
    fresh process, :mod:`trainer.fresh_process`: bpy never shares a process with torch); returns
    the dataset folders."""
    from trainer.fresh_process import render_recipe

    dirs = []
    for spec in recipe.renders:
        out = REPO / recipe.root / spec.recipe
        dirs.append(out)
        if frames_done(out) >= spec.count:
            print(f"recipe {recipe.name}: {out} has its {spec.count} frames, reused", flush=True)
            continue
        print(f"recipe {recipe.name}: rendering {spec.count} frames of {spec.recipe} into {out}", flush=True)
        counts = render_recipe(
            spec.recipe,
            out,
            spec.count,
            spec.seed,
            spec.width,
            spec.height,
            spec.samples,
            no_mitsuba=not spec.mitsuba,
        )
        if counts["failed"]:
            raise SystemExit(f"recipe {recipe.name}: rendering {out} failed")
    return dirs


def train_config(recipe: Recipe, data_dirs, out_dir: str | Path, iterations: int | None = None):
    """The recipe's ``TrainConfig`` on ``data_dirs`` (frames from ``held_out`` on)."""
    from trainer.data import DataConfig
    from trainer.train import TrainConfig

    dirs = tuple(str(d) for d in data_dirs)
    data = DataConfig(data_dirs=dirs, frames=(recipe.held_out, None), **recipe.data)
    kw = dict(recipe.train)
    if iterations is not None:
        kw["iterations"] = int(iterations)
        kw["lr_halving_steps"] = max(1, min(kw["lr_halving_steps"], int(iterations)))
    return TrainConfig(
        data=data,
        out_dir=str(out_dir),
        model=recipe.model,
        model_overrides=dict(recipe.model_overrides),
        **kw,
    )


def eval_stage(
    recipe: Recipe,
    ckpt: Path,
    data_dirs,
    out: Path,
    real_root=None,
    real_frames: int | None = None,
    progress: bool = True,
) -> dict:
    """Held-out renders (``eval.md``) and real frames (``real.md``, ``real.json``) into ``out``."""
    from frameio import atomic_write_text, write_json
    from trainer import real_eval
    from trainer.baselines import BASELINES
    from trainer.evaluate import default_methods, run_evaluation
    from trainer.infer import DepthCompleter

    out.mkdir(parents=True, exist_ok=True)
    synth = run_evaluation(
        default_methods(ckpt),  # the model, nearest fill, IP-Basic and linear interpolation
        data_dirs,
        list(recipe.protocols),
        out,
        seed=0,
        frame_filter=lambda _di, f: int(f.name) < recipe.held_out,
        progress=progress,
    )
    frames = real_eval.load_rgbd_open3d(real_root or real_eval.REAL_ROOT)[:real_frames]
    model = real_eval.DownscaledCompleter(DepthCompleter.from_checkpoint(ckpt), recipe.real_max_side)
    real_methods = {
        f"{recipe.model} (ours, {recipe.name})": model,
        "linear interpolation": BASELINES["linear"],
        "IP-Basic": BASELINES["ip_basic"],
        "nearest fill": BASELINES["nearest"],
    }
    real = real_eval.evaluate_real(real_methods, frames, recipe.real_points, seed=0)
    md = real_eval.markdown_real(real)
    atomic_write_text(out / "real.md", md)
    write_json(out / "real.json", real)
    return {"synthetic_markdown": synth["markdown"], "real": real, "real_markdown": md}


def run_recipe(
    name: str,
    out_dir: str | None = None,
    data_dirs=None,
    iterations: int | None = None,
    real_root=None,
    real_frames: int | None = None,
    progress: bool = True,
    **changes,
) -> dict:
    """Run recipe ``name``: render (unless ``data_dirs`` are given: reuse them), train (resuming),
    evaluate. ``iterations`` / ``real_frames`` and ``changes`` (Recipe fields, e.g. ``held_out``,
    ``train``) shrink it for smoke tests. Returns the summary."""
    from trainer.checkpoint import export_weights
    from trainer.train import train

    if name not in RECIPES:
        raise ConfigError(f"unknown recipe {name!r}; known: {', '.join(RECIPE_NAMES)}")
    recipe = dataclasses.replace(RECIPES[name], **changes)
    out = Path(out_dir or REPO / recipe.out_dir)
    dirs = [Path(d) for d in data_dirs] if data_dirs else render_stage(recipe)
    cfg = train_config(recipe, dirs, out, iterations)
    result = train(cfg, progress=progress)
    weights = export_weights(result.checkpoint, out / "model.pt")
    summary = eval_stage(recipe, weights, dirs, out / "eval", real_root, real_frames, progress)
    summary.update(
        checkpoint=str(result.checkpoint),
        weights=str(weights),
        steps=result.steps,
        train_seconds=round(result.seconds, 1),
        train_config=dataclasses.asdict(cfg),
    )
    return summary


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description="run a named training recipe (render, train, evaluate)")
    parser.add_argument("recipe", choices=RECIPE_NAMES)
    parser.add_argument("--out", help="run folder (default: the recipe's, e.g. runs/small)")
    parser.add_argument("--data", nargs="+", metavar="DIR", help="reuse these datasets instead of rendering")
    parser.add_argument("--iterations", type=int, help="override the recipe's training steps")
    parser.add_argument("--real-frames", type=int, help="evaluate only the first N real frames")
    args = parser.parse_args(argv)
    s = run_recipe(args.recipe, args.out, args.data, args.iterations, real_frames=args.real_frames)
    print(s["synthetic_markdown"])
    print(s["real_markdown"])
    print(json.dumps({k: s[k] for k in ("checkpoint", "steps", "train_seconds")}))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())


__all__ = [
    "RECIPES",
    "RECIPE_NAMES",
    "TRAIN_PRESETS",
    "Recipe",
    "RenderSpec",
    "main",
    "preset_config",
    "run_recipe",
    "train_config",
]
