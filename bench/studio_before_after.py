"""Seconds per frame of the studio before and after a change, on the same machine, interleaved.

    git worktree add ../before 85a7519          # the tree to compare with
    python -m bench.studio_before_after --before-tree ../before --out renders/speed \\
        [--recipes indoor_room,street,tabletop,office,kitchen] [--frames 20] [--step 5] \\
        [--width 640] [--height 480] [--threads 2] [--after-args "--samples 12"]

Renders the first ``--frames`` frames (seed 0, default quality, Mitsuba export on: what ``dtof
render`` does by default) of each recipe with this tree into ``OUT/after/<recipe>`` and with the
before tree (its own ``studio/render.py`` and ``scenes/<recipe>.toml``, this interpreter) into
``OUT/before/<recipe>``. Batches of ``--step`` frames alternate between the two trees, so that
both see the same machine load over the run (on a shared machine sequential timings drift by
10-20 %); batches resume, so running it again only summarises. A recipe the before tree does not
have is rendered after only. ``--after-args`` appends arguments to this tree's renders only (e.g.
``"--samples 12"``: what a changed default would measure against the before tree's default); give
each such study its own ``--out``, the folder's renders are resumed whatever the arguments.

Timings are the per-frame ``timings_s`` of each dataset's ``manifest.jsonl``: ``total`` (sampling,
build, both renders, writes, export), ``render`` (the Cycles RGB render, denoiser included),
``build``, ``export`` (Mitsuba export with texture bakes), ``ground_truth_render`` and ``write``.
The same seed gives other scenes before and after when the sampler changed, so a ratio compares
the recipes' scene distributions, not frame for frame. Writes ``OUT/speed.json`` and prints a
Markdown table (means over frames; ratio = after / before) and ``OUT/speed.png`` (stacked seconds per
stage, before and after, with the ``--target`` mark, default 1.5x).
"""

from __future__ import annotations

import argparse
import json
import os
import shlex
import statistics
import subprocess
import sys
import time
from collections.abc import Sequence
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
if str(ROOT) not in sys.path:
    sys.path.insert(0, str(ROOT))

from bench.trees import compared_trees  # noqa: E402
from frameio import read_manifest  # noqa: E402
from tests.helpers.studio_runs import batch_args  # noqa: E402

STAGES = ("total", "render", "beauty", "photo_lens", "build", "export", "ground_truth_render", "write")
"""Per-frame stages summarised; ``beauty`` = ``render`` minus ``photo_lens`` (the lens warp and photo
pipeline, part of ``render`` in the manifest and absent, 0, in trees before it was timed)."""
FIXED = ("photo_lens", "build", "export", "ground_truth_render", "write")
"""The stages that do not depend on the sample count: a frame's fixed costs."""
RECIPES = ("indoor_room", "street", "tabletop", "office", "kitchen")


def render_batch(tree: Path, recipe: str, out: Path, count: int, args, extra: Sequence[str] = ()) -> None:
    """Render frames ``0..count-1`` of ``recipe`` with ``tree`` into ``out`` (resuming), with the
    ``studio/render.py`` arguments ``extra`` appended."""
    out.parent.mkdir(parents=True, exist_ok=True)
    cmd = [
        sys.executable,
        str(tree / "studio" / "render.py"),
        *batch_args(tree / "scenes" / f"{recipe}.toml", out, count, 0, args.width, args.height),
        "--threads",
        str(args.threads),
        *extra,
    ]
    env = {**os.environ, "PYTHONPATH": str(tree), "PYTHONUNBUFFERED": "1"}
    with open(out.parent / f"{recipe}.log", "a") as log:
        proc = subprocess.run(cmd, cwd=tree, env=env, stdout=log, stderr=subprocess.STDOUT)
    if proc.returncode != 0:
        raise SystemExit(f"{tree}: {recipe} frames 0..{count - 1} failed (log: {out.parent / recipe}.log)")


class _AfterArgsParser(argparse.ArgumentParser):
    def error(self, message):
        raise SystemExit(f"--after-args: {message}")


def after_arguments(text: str) -> list[str]:
    """``--after-args`` as a list, checked by this tree's ``studio/render.py`` parser before anything
    renders (a bad flag would otherwise fail the first after batch, after a before batch)."""
    try:
        extra = shlex.split(text)
    except ValueError as exc:
        raise SystemExit(f"--after-args {text!r}: {exc}") from None
    from studio import options

    parser = _AfterArgsParser(prog="studio/render.py")
    options.add_arguments(parser)
    parser.parse_args(["--out", "out", *extra])  # --out: the one flag the parser requires
    return extra


def frame_timings(dataset: Path) -> list[dict]:
    """The ``timings_s`` of every frame rendered ok in ``dataset`` (last record per frame)."""
    last = read_manifest(dataset, strict=True)  # {} when there is no manifest yet
    return [last[name]["timings_s"] for name in sorted(last) if last[name].get("status") == "ok"]


def summarise(timings: list[dict], frames: int) -> dict | None:
    timings = timings[:frames]
    if not timings:
        return None
    out = {"frames": len(timings)}
    for stage in STAGES:
        if stage == "beauty":
            values = [t.get("render", 0.0) - t.get("photo_lens", 0.0) for t in timings]
        else:
            values = [t.get(stage, 0.0) for t in timings]
        out[f"{stage}_mean_s"] = round(statistics.mean(values), 3)
        out[f"{stage}_median_s"] = round(statistics.median(values), 3)
    return out


def table(results: dict) -> str:
    lines = [
        "| recipe | frames | s/frame before | s/frame after | ratio | render before / after (ratio) "
        "| fixed costs (photo + build + export + GT + write) before / after |",
        "|---|---|---|---|---|---|---|",
    ]
    for recipe, r in results.items():
        a, b = r["after"], r["before"]

        def fixed(s):
            return sum(s.get(f"{k}_mean_s", 0.0) for k in FIXED)

        if b is None:
            lines.append(
                f"| {recipe} | {a['frames']} | (new recipe) | {a['total_mean_s']:.2f} | | "
                f"- / {a['render_mean_s']:.2f} | - / {fixed(a):.2f} |"
            )
            continue
        lines.append(
            f"| {recipe} | {a['frames']} | {b['total_mean_s']:.2f} | {a['total_mean_s']:.2f} | "
            f"{r['ratio_total']:.2f} | {b['render_mean_s']:.2f} / {a['render_mean_s']:.2f} "
            f"({r['ratio_render']:.2f}) | {fixed(b):.2f} / {fixed(a):.2f} |"
        )
    return "\n".join(lines)


PHASES = (
    ("beauty", "RGB render (Cycles + denoiser)"),
    ("photo_lens", "lens + photo pipeline"),
    ("ground_truth_render", "ground-truth render"),
    ("export", "Mitsuba export + bakes"),
    ("build", "build"),
    ("write", "writes"),
)
"""Stages of a frame drawn by :func:`plot`, in bar order; ``total`` minus their sum is "other"."""


def plot(results: dict, path: Path, target: float = 1.5, after_label: str = "after") -> None:
    """One row per recipe: stacked mean seconds per stage, before and after (named ``after_label``
    on the axis), the after bar labelled with its ratio, and a tick at ``target`` times the before
    total."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    recipes = list(results)
    fig, ax = plt.subplots(figsize=(9.0, 1.6 + 0.85 * len(recipes)))
    colours = [f"C{i}" for i in range(len(PHASES) + 1)]
    labels, y = [], 0.0
    ticks = []
    for recipe in reversed(recipes):
        r = results[recipe]
        limit = target * r["before"]["total_mean_s"] if r["before"] is not None else None
        for which in ("after", "before"):
            s = r[which]
            ticks.append((y, f"{recipe} {after_label if which == 'after' else which}"))
            if s is not None:
                left = 0.0
                parts = [s.get(f"{k}_mean_s", 0.0) for k, _ in PHASES]
                parts.append(max(0.0, s["total_mean_s"] - sum(parts)))
                for i, width in enumerate(parts):
                    name = PHASES[i][1] if i < len(PHASES) else "other (sampling, checks)"
                    ax.barh(
                        y,
                        width,
                        left=left,
                        color=colours[i],
                        height=0.8,
                        label=name if name not in labels else None,
                    )
                    labels.append(name)
                    left += width
                text = f"{s['total_mean_s']:.2f} s"
                if which == "after" and r.get("ratio_total"):
                    text += f"  ({r['ratio_total']:.2f}x)"
                x_text = max(left, limit) if which == "after" and limit is not None else left
                ax.text(x_text + (0.3 if x_text > left else 0.1), y, text, va="center", fontsize=8)
            y += 1.0
        if limit is not None:  # on the after bar, drawn two rows up
            ax.plot([limit, limit], [y - 2.4, y - 1.6], color="k", lw=1.5)
        y += 0.6
    ax.set_yticks([t for t, _ in ticks], [name for _, name in ticks], fontsize=8)
    ax.set_xlabel(f"seconds per frame (mean); black tick: {target:g}x the before total")
    ax.legend(fontsize=7, loc="lower center", bbox_to_anchor=(0.5, 1.0), ncol=3, frameon=False)
    ax.grid(axis="x", alpha=0.3)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--before-tree", type=Path, required=True, help="checkout of the tree to compare with")
    ap.add_argument("--out", type=Path, required=True, help="folder of the renders and speed.json")
    ap.add_argument("--recipes", default=",".join(RECIPES))
    ap.add_argument("--frames", type=int, default=20)
    ap.add_argument("--step", type=int, default=5, help="frames per batch before switching trees")
    ap.add_argument("--width", type=int, default=640)
    ap.add_argument("--height", type=int, default=480)
    ap.add_argument("--threads", type=int, default=2)
    ap.add_argument("--target", type=float, default=1.5, help="ratio marked on the plot (issue 26: 1.5x)")
    ap.add_argument(
        "--after-args",
        default="",
        help='extra studio/render.py arguments for this tree only, one string (e.g. "--samples 12")',
    )
    args = ap.parse_args(argv)
    after_extra = after_arguments(args.after_args)
    args.out = args.out.resolve()  # each tree renders with its own working directory
    before_tree = compared_trees(args.before_tree, "studio/render.py")["before"]
    if args.frames < 1 or args.step < 1:
        raise SystemExit("--frames and --step must be >= 1")
    recipes = [r for r in args.recipes.split(",") if r]
    for recipe in recipes:
        if not (ROOT / "scenes" / f"{recipe}.toml").is_file():
            raise SystemExit(f"--recipes: {ROOT / 'scenes' / recipe}.toml does not exist")
    results = {}
    for recipe in recipes:
        has_before = (before_tree / "scenes" / f"{recipe}.toml").is_file()
        t0 = time.perf_counter()
        for count in [*range(args.step, args.frames, args.step), args.frames]:
            if has_before:
                render_batch(before_tree, recipe, args.out / "before" / recipe, count, args)
            render_batch(ROOT, recipe, args.out / "after" / recipe, count, args, after_extra)
            print(f"{recipe}: {count}/{args.frames} frames ({time.perf_counter() - t0:.0f} s)", flush=True)
        after = summarise(frame_timings(args.out / "after" / recipe), args.frames)
        before = summarise(frame_timings(args.out / "before" / recipe), args.frames) if has_before else None
        entry = {"before": before, "after": after}
        if before:
            entry["ratio_total"] = round(after["total_mean_s"] / before["total_mean_s"], 3)
            entry["ratio_render"] = round(after["render_mean_s"] / before["render_mean_s"], 3)
        results[recipe] = entry
    summary = {
        "before_tree": str(before_tree),
        "after_tree": str(ROOT),
        "size": [args.width, args.height],
        "threads": args.threads,
        "after_args": after_extra,
        "recipes": results,
    }
    (args.out / "speed.json").write_text(json.dumps(summary, indent=1) + "\n")
    plot(results, args.out / "speed.png", target=args.target, after_label=" ".join(["after", *after_extra]))
    print(table(results))
    print(f"\n{args.out / 'speed.json'}\n{args.out / 'speed.png'}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
