"""Which look of the synthetic frames transfers to real images: the transfer study of issue 26
(``python -m trainer.transfer_study``, ``make transfer-study``).

For one fixed budget (frames, resolution, training steps) it renders one dataset per *variant* of
the shipped recipes (the default, the default with one feature of the camera pipeline switched
off in turn, and the previous look without any), trains the ``small-cpu`` recipe's model
(:mod:`trainer.recipes`) on each from the same initialisation and seed, and scores each on the real
RGB-D frames of :mod:`trainer.real_eval` (500 random points of the sensor's own depth per frame,
seeds 0-4, scored on the other valid pixels, the model at its 160 px working size) beside linear
interpolation of the same points. Every variant renders the same scenes and camera poses (the
frame seeds are the same; the camera pipeline draws from its own stream), so the look is the only
difference.

Outputs, under ``--out`` (default ``runs/transfer``): ``<variant>/recipes/*.toml`` (the edited
recipes), ``<variant>/renders/<recipe>/`` (frames), ``<variant>/run/`` (checkpoint, TensorBoard,
``model.pt``), ``<variant>/real.json`` (per seed and frame), with ``--train-seeds`` also
``<variant>/run-seed<S>/`` and ``real-seed<S>.json`` per further training seed; ``linear.json`` (linear
interpolation's scores, once per budget); ``transfer.json`` (the summary); and
with ``--docs DIR`` the table ``DIR/transfer-results.md`` and the plot ``DIR/transfer-results.png``.
Every stage skips finished work (renders present are reused, training resumes, a variant's
scores are kept when its training and the budget have not changed), so an interrupted study continues.
"""

from __future__ import annotations

import argparse
import dataclasses
import os
import platform
import re
import sys
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from frameio.errors import ConfigError

REPO = Path(__file__).resolve().parent.parent
RECIPES = ("indoor_room", "office", "kitchen", "tabletop", "street")
"""The shipped scene recipes (``scenes/<name>.toml``), all in the study's datasets by default."""


def cut_photo(text: str) -> str:
    """The recipe without its ``[photo]`` table (every shipped recipe ends with it)."""
    head, found, _ = text.partition("\n[photo]\n")
    if not found:
        raise ConfigError("recipe has no [photo] table")
    return head + "\n"


def set_photo_keys(**values) -> Callable[[str], str]:
    """An edit setting keys of the recipe's ``[photo]`` table (each must be there) to TOML values
    given as text, e.g. ``jpeg="false"``."""

    def edit(text: str) -> str:
        head, found, photo = text.partition("\n[photo]\n")
        if not found:
            raise ConfigError("recipe has no [photo] table")
        for key, value in values.items():
            photo, n = re.subn(rf"(?m)^{re.escape(key)}\s*=.*$", f"{key} = {value}", photo, count=1)
            if n != 1:
                raise ConfigError(f"recipe's [photo] table has no key {key!r}")
        return head + found + photo

    return edit


@dataclass(frozen=True)
class Variant:
    """One look of the datasets."""

    title: str
    """What is different, for the table."""
    edit: Callable[[str], str] | None
    """Recipe text -> the variant's recipe text; None = the shipped recipe."""


VARIANTS: dict[str, Variant] = {
    "default": Variant("shipped defaults (camera pipeline on)", None),
    "no_photo": Variant("previous look: no camera pipeline (linear render to sRGB)", cut_photo),
    "no_blur": Variant(
        "no defocus or motion blur", set_photo_keys(defocus_sigma_frac="0.0", motion_blur_frac="0.0")
    ),
    "no_noise": Variant("no shot or read noise", set_photo_keys(noise_shot="0.0", noise_read="0.0")),
    "no_jpeg": Variant("no JPEG round trip", set_photo_keys(jpeg="false")),
    "no_vignetting": Variant("no vignetting", set_photo_keys(vignetting="0.0")),
    "no_sharpen": Variant("no sharpening (edge enhancement)", set_photo_keys(sharpen_amount="0.0")),
    "no_exposure": Variant(
        "no auto exposure or metering error",
        set_photo_keys(auto_exposure="false", exposure_compensation_ev="0.0"),
    ),
    "no_white_balance": Variant(
        "neutral white balance (6504 K)", set_photo_keys(white_balance_kelvin="6504.0")
    ),
    "more_noise": Variant(
        "shot noise 0.01-0.06, read 0.001-0.006",
        set_photo_keys(noise_shot="{uniform = [0.01, 0.06]}", noise_read="{uniform = [0.001, 0.006]}"),
    ),
}
"""The study's variants; ``default`` first. Each ``no_*`` switches one feature of the default off;
``more_noise`` sets shot noise 0.01-0.06 and read noise 0.001-0.006 in every recipe: twice the
ranges the recipes shipped with until they sharpened (2026-12-24: shot 0.005-0.03, read
0.0005-0.003; now shot 0.008-0.018 with the sharpening), a probe of whether the noise was too weak."""


@dataclass(frozen=True)
class Budget:
    """What every variant gets."""

    frames: int = 200
    """Rendered frames per variant, split evenly over the recipes."""
    steps: int = 1000
    """Training steps (batch 6, the ``small-cpu`` schedule)."""
    width: int = 160
    """Render width, pixels."""
    height: int = 120
    """Render height, pixels."""
    samples: int = 16
    """Cycles samples per pixel."""
    seeds: tuple[int, ...] = (0, 1, 2, 3, 4)
    """Seeds of the real frames' random points."""
    points: int = 500
    """Random sensor points per real frame."""


def write_variant_recipes(
    variant: str, recipes: Sequence[str], folder: Path, renders: Path | None = None
) -> list[Path]:
    """``folder/<recipe>.toml`` for each recipe, edited for ``variant``; returns the paths.

    ``renders``: the variant's render folder. A recipe file whose dataset there already has
    finished frames is kept as it is, even when ``scenes/`` has changed since: those frames were
    rendered from it, a resumed render goes on with it, and the file keeps describing the frames
    (a note says when it differs from today's recipe)."""
    if variant not in VARIANTS:
        raise ConfigError(f"unknown variant {variant!r}; known: {', '.join(VARIANTS)}")
    from frameio import atomic_write_text
    from trainer.recipes import frames_done

    edit = VARIANTS[variant].edit
    folder.mkdir(parents=True, exist_ok=True)
    paths = []
    for recipe in recipes:
        source = REPO / "scenes" / f"{recipe}.toml"
        if not source.is_file():
            raise ConfigError(f"{source}: no such recipe")
        text = source.read_text(encoding="utf-8")
        try:
            text = edit(text) if edit else text
        except ConfigError as exc:
            raise ConfigError(f"{source}: {exc}") from None
        path = folder / f"{recipe}.toml"
        old = path.read_text(encoding="utf-8") if path.is_file() else None
        if old is not None and old != text and renders is not None and frames_done(renders / recipe) > 0:
            print(
                f"transfer study {variant}: {path} differs from today's {source.name}; kept, "
                f"the frames in {renders / recipe} were rendered from it",
                flush=True,
            )
        elif old != text:
            atomic_write_text(path, text)
        paths.append(path)
    return paths


def render_variant(variant: str, recipes: Sequence[Path], budget: Budget, out: Path) -> list[Path]:
    """Render the variant's datasets from its recipe files (frames split over them, frame seeds
    from 0, no Mitsuba export) in a fresh process each; reuses finished frames. Returns the
    dataset folders."""
    from trainer.fresh_process import render_dataset
    from trainer.recipes import frames_done

    per_recipe = max(1, budget.frames // len(recipes))
    dirs = []
    for path in recipes:
        data = out / variant / "renders" / path.stem
        dirs.append(data)
        if frames_done(data) >= per_recipe:
            continue
        print(
            f"transfer study {variant}: rendering {per_recipe} frames of {path.stem} into {data}", flush=True
        )
        t0 = time.perf_counter()
        counts = render_dataset(
            recipe=str(path),
            count=per_recipe,
            seed=0,
            out=str(data),
            width=budget.width,
            height=budget.height,
            samples=budget.samples,
            no_mitsuba=True,
        )
        if counts["failed"] or frames_done(data) < per_recipe:
            raise ConfigError(f"transfer study {variant}: rendering {data} failed ({counts})")
        print(f"transfer study {variant}: {path.stem} in {time.perf_counter() - t0:.0f} s", flush=True)
    return dirs


def score_real(model_path: Path | None, frames, budget: Budget, max_side: int) -> dict:
    """Per seed: the mean over ``frames`` of Rel and delta<1.025 of the model (``model_path``;
    None = linear interpolation of the points), and the per-frame values."""
    from trainer import real_eval
    from trainer.baselines import BASELINES

    if model_path is None:
        method = BASELINES["linear"]
    else:
        from trainer.infer import DepthCompleter

        method = real_eval.DownscaledCompleter(DepthCompleter.from_checkpoint(model_path), max_side)
    result = real_eval.evaluate_real_seeds({"m": method}, frames, budget.points, budget.seeds)
    return {
        seed: {"mean": r["methods"]["m"]["mean"], "per_frame": r["methods"]["m"]["per_frame"]}
        for seed, r in result["per_seed"].items()
    }


def _mean_over_training(by_seed: dict) -> dict:
    """Point seed -> ``{"mean": {rel, delta_1025}}``, the mean over the training seeds of
    ``by_seed`` (training seed -> ``{"per_seed": ...}``); with one training seed, its own scores
    (per-frame values included)."""
    runs = [b["per_seed"] for b in by_seed.values()]
    if len(runs) == 1:
        return runs[0]
    return {
        point: {
            "mean": {
                key: float(np.mean([r[point]["mean"][key] for r in runs])) for key in ("rel", "delta_1025")
            }
        }
        for point in runs[0]
        if all(point in r for r in runs)
    }


def _stats(per_seed: dict, key: str) -> dict:
    from trainer.real_eval import seed_range

    return seed_range([s["mean"][key] for s in per_seed.values()])


def _train_and_score(
    variant: str,
    seed: int,
    tagged: bool,
    recipe,
    dirs: list[Path],
    budget: Budget,
    out: Path,
    stamp: dict,
    frames,
    progress: bool,
) -> dict:
    """Train ``variant`` with training ``seed`` on its renders ``dirs`` (resuming) and score it on
    the real ``frames``, reusing kept scores whose ``stamp`` (budget, frames, steps) still holds.
    ``tagged``: not the recipe's seed, so ``run-seed<S>/`` and ``real-seed<S>.json``. Returns its
    per-point-seed scores, training seconds and their stats."""
    from frameio import read_json, write_json
    from frameio.stop import Stopped
    from trainer.checkpoint import export_weights
    from trainer.recipes import train_config
    from trainer.train import train

    tag = f"-seed{seed}" if tagged else ""
    run = out / variant / f"run{tag}"
    seeded = dataclasses.replace(recipe, train={**recipe.train, "seed": seed})
    result = train(train_config(seeded, dirs, run, budget.steps), progress=progress)
    if result.stopped_by is not None:  # Ctrl-C / SIGTERM in training: checkpointed, not scored
        raise Stopped(
            result.stopped_by,
            f"transfer study {variant}: training stopped by signal "
            f"{result.stopped_by} at step {result.steps}; rerun to resume",
        )
    weights = export_weights(result.checkpoint, run / "model.pt")
    scores_path = out / variant / f"real{tag}.json"
    stamp = {"steps": result.steps, **stamp, **({"train_seed": seed} if tagged else {})}
    kept = read_json(scores_path) if scores_path.is_file() else None
    if kept is None or kept.get("stamp") != stamp:
        kept = {"stamp": stamp, "per_seed": score_real(weights, frames, budget, recipe.real_max_side)}
        write_json(scores_path, kept)
    return {
        "per_seed": kept["per_seed"],
        "train_seconds": round(result.seconds, 1),
        **{key: _stats(kept["per_seed"], key) for key in ("rel", "delta_1025")},
    }


def run_transfer_study(
    out: str | Path = REPO / "runs" / "transfer",
    variants: Sequence[str] = tuple(VARIANTS),
    recipes: Sequence[str] = RECIPES,
    budget: Budget = Budget(),
    real_root=None,
    real_frames: int | None = None,
    train_changes: dict | None = None,
    data_changes: dict | None = None,
    train_seeds: Sequence[int] | None = None,
    progress: bool = True,
) -> dict:
    """Render, train and score each variant (in order, resuming finished work); returns the
    summary written to ``out/transfer.json``. ``train_changes``: ``TrainConfig`` fields over the
    recipe's (smoke tests shrink the batch), ``data_changes`` its ``DataConfig`` fields (the crop
    size); ``real_frames``: only the first N real frames.

    ``train_seeds``: training seeds (initialisation and batch order) to train each variant with,
    on the same renders (default: the recipe's one seed). The recipe's seed trains in
    ``<variant>/run/`` and is scored into ``<variant>/real.json``, any other seed ``S`` in
    ``<variant>/run-seed<S>/`` and ``real-seed<S>.json``. A variant's ``per_seed`` is then the mean
    over its training seeds, point seed by point seed; ``train_seeds`` holds each one's scores, so
    a difference between two variants can be set against the spread of training alone.

    Variants of an earlier run in the same folder (same budget, recipes, real frames, model and
    training settings) that this call does not run are kept in the summary, so a second seed can
    be added to two variants without training the other seven again."""
    from frameio import read_json, write_json
    from trainer import real_eval
    from trainer.recipes import RECIPES as TRAIN_RECIPES

    unknown = [v for v in variants if v not in VARIANTS]
    if unknown:
        raise ConfigError(f"unknown variant(s) {', '.join(unknown)}; known: {', '.join(VARIANTS)}")
    out = Path(out)
    recipe = TRAIN_RECIPES["small-cpu"]
    recipe = dataclasses.replace(
        recipe,
        held_out=0,
        train={**recipe.train, **(train_changes or {})},
        data={**recipe.data, **(data_changes or {})},
    )
    recipe_seed = int(recipe.train["seed"])
    seeds = [recipe_seed] if train_seeds is None else [int(x) for x in train_seeds]
    if not seeds or len(set(seeds)) != len(seeds) or min(seeds) < 0:
        raise ConfigError(f"train_seeds {list(train_seeds)}: give distinct seeds >= 0")
    frames = real_eval.load_rgbd_open3d(real_root or real_eval.REAL_ROOT)[:real_frames]
    summary = {
        "budget": {**dataclasses.asdict(budget), "seeds": list(budget.seeds)},  # as JSON reads it back
        "recipes": list(recipes),
        "real_frames": [f.name for f in frames],
        "train": {k: recipe.train[k] for k in ("batch_size", "lr_encoder", "lr_decoder", "seed")},
        "model": recipe.model,
        "machine": f"{platform.machine()}, {os.cpu_count()} CPUs",
        "linear": {},
        "variants": {},
    }
    # linear interpolation depends only on the real frames and the points: scored once per budget
    linear_path, linear_stamp = (
        out / "linear.json",
        {"budget": summary["budget"], "frames": summary["real_frames"]},
    )
    linear = read_json(linear_path) if linear_path.is_file() else None
    if linear is None or linear.get("stamp") != linear_stamp:
        linear = {"stamp": linear_stamp, "per_seed": score_real(None, frames, budget, recipe.real_max_side)}
        write_json(linear_path, linear)
    summary["linear"]["per_seed"] = linear["per_seed"]
    for key in ("rel", "delta_1025"):
        summary["linear"][key] = _stats(summary["linear"]["per_seed"], key)
    earlier = read_json(out / "transfer.json") if (out / "transfer.json").is_file() else None
    if earlier is not None and all(
        earlier.get(k) == summary[k] for k in ("budget", "recipes", "real_frames", "model", "train")
    ):
        summary["variants"] = dict(earlier.get("variants", {}))  # kept; the ones run now are replaced
    # every variant's recipes now, so that an edit of scenes/ during a long study reaches none of them
    recipe_files = {
        v: write_variant_recipes(v, recipes, out / v / "recipes", out / v / "renders") for v in variants
    }
    for variant in variants:
        t0 = time.perf_counter()
        dirs = render_variant(variant, recipe_files[variant], budget, out)
        render_s = time.perf_counter() - t0
        stamp = {"budget": summary["budget"], "frames": summary["real_frames"]}
        by_seed = {
            str(seed): _train_and_score(
                variant, seed, seed != recipe_seed, recipe, dirs, budget, out, stamp, frames, progress
            )
            for seed in seeds
        }
        entry = {
            "title": VARIANTS[variant].title,
            "per_seed": _mean_over_training(by_seed),
            "train_seconds": round(sum(b["train_seconds"] for b in by_seed.values()), 1),
            "render_seconds_this_run": round(render_s, 1),
            "train_seeds": by_seed,
        }
        for key in ("rel", "delta_1025"):
            entry[key] = _stats(entry["per_seed"], key)
        summary["variants"][variant] = entry
        write_json(out / "transfer.json", summary)
        lin = summary["linear"]
        print(
            f"transfer study {variant}: Rel {100 * entry['rel']['mean']:.2f} %, "
            f"delta<1.025 {100 * entry['delta_1025']['mean']:.2f} % (linear interpolation "
            f"{100 * lin['rel']['mean']:.2f} % / {100 * lin['delta_1025']['mean']:.2f} %)",
            flush=True,
        )
    return summary


def markdown_table(summary: dict, command: str = "") -> str:
    """The study's table: per variant, Rel and delta<1.025 (mean over seeds, with the range over
    seeds), the ratio of its Rel to linear interpolation's and, paired seed by seed against
    ``default`` (the same points, and the default's run of the same training seed), the mean change
    of Rel and in how many seeds it was worse.
    Where a variant was trained with more than one training seed, its scores are the mean over
    them, and a last column gives the change against the default training seed by training seed,
    beside the default's own spread over its training seeds (what training alone moves)."""
    b = summary["budget"]
    lin = summary["linear"]
    several = any(len(v.get("train_seeds", {})) > 1 for v in summary["variants"].values())
    lines = [
        "# Transfer study: results",
        "",
        f"Budget per variant: {b['frames']} frames at {b['width']}x{b['height']} ({b['samples']} spp) over "
        f"{', '.join(summary['recipes'])}; {b['steps']} training steps of `{summary['model']}` "
        f"(the `small-cpu` recipe, batch {summary['train']['batch_size']}, "
        f"training seed {summary['train']['seed']}"
        + (" and others where the last column says" if several else "")
        + "). Scored on "
        f"{len(summary['real_frames'])} real RGB-D frames ({', '.join(summary['real_frames'])}), "
        f"{b['points']} random points, seeds {', '.join(map(str, b['seeds']))}; the other valid pixels. "
        f"Machine: {summary['machine']}.",
    ]
    if command:
        lines += ["", f"Command: `{command}`"]
    lines += [
        "",
        "| variant | what differs | Rel % (seed range) | δ<1.025 % (seed range) | Rel / linear "
        "| Rel − default's, points (seeds worse) |"
        + (" per training seed: Rel − default's, points |" if several else ""),
        "|---|---|---|---|---|---|" + ("---|" if several else ""),
    ]
    base = summary["variants"].get("default")

    def cell(s: dict) -> str:
        return f"{100 * s['mean']:.2f} ({100 * s['min']:.2f}-{100 * s['max']:.2f})"

    def runs(v: dict) -> dict | None:
        """Training seed -> point-seed scores of a variant (an entry written before training
        seeds existed is the recipe's seed); None for linear interpolation, which trains nothing."""
        if "train_seeds" in v:
            return {k: t["per_seed"] for k, t in v["train_seeds"].items()}
        return {str(summary["train"]["seed"]): v["per_seed"]} if "title" in v else None

    def paired(v: dict) -> str:
        """Mean over point seeds of Rel minus the default's, each run against the default's run
        of the same training seed (linear interpolation against every run of the default)."""
        if base is None or v is base:
            return ""
        mine, theirs = runs(v), runs(base)
        pairs = (
            [(v["per_seed"], b) for b in theirs.values()]
            if mine is None
            else [(a, theirs[k]) for k, a in mine.items() if k in theirs]
        )
        points = [k for k in v["per_seed"] if pairs and all(k in a and k in b for a, b in pairs)]
        diff = [float(np.mean([a[k]["mean"]["rel"] - b[k]["mean"]["rel"] for a, b in pairs])) for k in points]
        worse = sum(d > 0 for d in diff)
        return f"{100 * float(np.mean(diff)):+.3f} ({worse}/{len(diff)})" if diff else ""

    def per_training_seed(name: str) -> str:
        """``seed k: change`` against the default trained with the same seed; for the default
        itself, each seed's Rel against the mean over its seeds."""
        if base is None or "train_seeds" not in summary["variants"].get(name, {}):
            return ""  # linear interpolation, or an entry written before training seeds existed
        rel = {k: _stats(r, "rel")["mean"] for k, r in runs(summary["variants"][name]).items()}
        if name == "default":
            return ", ".join(
                f"seed {k}: {100 * (r - base['rel']['mean']):+.3f} (vs mean)" for k, r in rel.items()
            )
        theirs = runs(base)
        return ", ".join(
            f"seed {k}: {100 * (r - _stats(theirs[k], 'rel')['mean']):+.3f}"
            for k, r in rel.items()
            if k in theirs
        )

    for name, v in list(summary["variants"].items()) + [("linear interpolation", lin)]:
        title = v.get("title", "the same points, no model")
        ratio = v["rel"]["mean"] / lin["rel"]["mean"]
        row = f"| {name} | {title} | {cell(v['rel'])} | {cell(v['delta_1025'])} | {ratio:.3f} | {paired(v)} |"
        lines.append(row + (f" {per_training_seed(name)} |" if several else ""))
    return "\n".join(lines) + "\n"


def plot(summary: dict, path: Path) -> Path:
    """Rel and delta<1.025 per variant: bars at the mean over seeds, a dot per point seed, linear
    interpolation as a dashed line; a variant trained with several training seeds also gets an
    orange diamond per training run (its mean over point seeds) and ``(N runs)`` in its label."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    names = list(summary["variants"])
    runs = {n: summary["variants"][n].get("train_seeds", {}) for n in names}
    labels = [f"{n} ({len(runs[n])} runs)" if len(runs[n]) > 1 else n for n in names]
    fig, axes = plt.subplots(1, 2, figsize=(4 + 1.1 * len(names), 3.8))
    for ax, key, label in zip(
        axes, ("rel", "delta_1025"), ("Rel % (lower is better)", "δ<1.025 % (higher is better)")
    ):
        values = [100 * summary["linear"][key]["min"], 100 * summary["linear"][key]["max"]]
        for i, name in enumerate(names):
            v = summary["variants"][name]
            ax.bar(i, 100 * v[key]["mean"], color="tab:blue" if name == "default" else "tab:grey", alpha=0.8)
            seeds = [100 * s["mean"][key] for s in v["per_seed"].values()]
            ax.plot([i] * len(seeds), seeds, "k.", ms=4)
            values += [100 * v[key]["min"], 100 * v[key]["max"]]
            if len(runs[name]) > 1:
                per_run = [100 * r[key]["mean"] for r in runs[name].values()]
                ax.plot([i + 0.25] * len(per_run), per_run, "D", color="tab:orange", ms=4, mfc="none")
                values += per_run
        ax.axhline(
            100 * summary["linear"][key]["mean"], color="tab:red", ls="--", label="linear interpolation"
        )
        if any(len(r) > 1 for r in runs.values()):
            ax.plot([], [], "D", color="tab:orange", ms=4, mfc="none", label="one training run")
        ax.set_xticks(range(len(names)), labels, rotation=30, ha="right")
        ax.set_ylabel(label)
        lo, hi = min(values), max(values)
        ax.set_ylim(lo - 0.15 * (hi - lo + 1e-3), hi + 0.15 * (hi - lo + 1e-3))
    axes[0].legend(fontsize=8)
    fig.suptitle("Transfer to real RGB-D frames, per variant of the synthetic look", fontsize=10)
    fig.tight_layout()
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


def main(argv: list[str] | None = None) -> int:
    d = Budget()
    p = argparse.ArgumentParser(
        description="transfer study: render variants of the look, train, score on real frames"
    )
    p.add_argument(
        "--out", default=str(REPO / "runs" / "transfer"), help="study folder (default runs/transfer)"
    )
    p.add_argument(
        "--variants",
        nargs="+",
        default=list(VARIANTS),
        choices=list(VARIANTS),
        metavar="NAME",
        help=f"variants, in order (default all: {', '.join(VARIANTS)})",
    )
    p.add_argument(
        "--recipes", nargs="+", default=list(RECIPES), metavar="NAME", help="scene recipes (default all five)"
    )
    p.add_argument("--frames", type=int, default=d.frames, help=f"frames per variant (default {d.frames})")
    p.add_argument(
        "--steps", type=int, default=d.steps, help=f"training steps per variant (default {d.steps})"
    )
    p.add_argument(
        "--seeds", type=int, nargs="+", default=list(d.seeds), help="seeds of the real frames' points"
    )
    p.add_argument(
        "--train-seeds",
        type=int,
        nargs="+",
        metavar="S",
        help="training seeds per variant, on the same renders (default: the recipe's seed, 0); "
        "variants of an earlier run in --out that are not listed stay in the table",
    )
    p.add_argument("--docs", metavar="DIR", help="also write DIR/transfer-results.md and .png")
    args = p.parse_args(argv)
    for flag, value in (("--frames", args.frames), ("--steps", args.steps)):
        if value < 1:
            p.error(f"{flag} {value}: must be >= 1")
    budget = dataclasses.replace(d, frames=args.frames, steps=args.steps, seeds=tuple(args.seeds))
    summary = run_transfer_study(args.out, args.variants, args.recipes, budget, train_seeds=args.train_seeds)
    command = "python -m trainer.transfer_study " + " ".join(argv if argv is not None else sys.argv[1:])
    table = markdown_table(summary, command.strip())
    print(table)
    if args.docs:
        from frameio import atomic_write_text

        docs = Path(args.docs)
        docs.mkdir(parents=True, exist_ok=True)
        atomic_write_text(
            docs / "transfer-results.md", table + "\n![Rel and δ<1.025 per variant](transfer-results.png)\n"
        )
        plot(summary, docs / "transfer-results.png")
        print(f"wrote {docs / 'transfer-results.md'} and {docs / 'transfer-results.png'}")
    return 0


def console() -> int:
    """``python -m trainer.transfer_study``: :func:`main` through the commands' one error path, so
    SIGTERM stops it like Ctrl-C (the render or simulate child is stopped too, finished work is
    kept) and exits 128 + signal."""
    from frameio.command import run_guarded

    return run_guarded("transfer_study", main)


if __name__ == "__main__":
    raise SystemExit(console())


__all__ = [
    "Budget",
    "RECIPES",
    "VARIANTS",
    "Variant",
    "markdown_table",
    "plot",
    "run_transfer_study",
    "write_variant_recipes",
]
