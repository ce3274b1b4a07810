"""Frames per hour of ``dtof render`` and ``dtof simulate`` on this machine with one worker, two
workers and a local two-worker Ray cluster, and what N such machines on Ray would give (issue 30).

    python -m bench.throughput --out renders/throughput \\
        [--recipes indoor_room,street,tabletop,office,kitchen] [--frames 4] \\
        [--width 640] [--height 480] [--sensor vl53l5cx_8x8] [--modes one,two,ray] \\
        [--before-tree ../before] [--render-args "--samples 4"] [--no-simulate]

Modes (the parallel defaults of ``farm``: a worker gets ``cores // workers`` threads):

- ``one``: ``--workers 1``, one process with every core;
- ``two``: ``--workers 2``, two worker processes with half the cores each;
- ``ray``: ``--engine ray --workers 2``, a local Ray cluster that the command starts and stops.

Each (recipe, mode) renders frames ``0..frames-1`` (seed 0, default quality, Mitsuba export on)
into ``OUT/<tree>/<mode>/<recipe>`` with ``dtof render``, then simulates them with ``dtof
simulate --sensor``, with the same mode. The figure is the wall-clock time of the whole command,
process start, Blender's and Mitsuba's import and the Ray cluster's start-up included: what a user
waits for. Simulate runs with an empty Dr.Jit kernel cache (``HOME`` pointed at a new folder),
because the modes render the same scenes and would otherwise reuse each other's kernels.
With ``--before-tree`` the two trees alternate per (recipe, mode), so that both see the same load.
Timings are kept in ``OUT/throughput.json`` as they are measured; running the command again
measures only what is missing and summarises. ``OUT/throughput.png`` draws this tree's frames per
hour per recipe and mode.

The Ray projection for N machines like this one is N times the frames per hour that the local
two-worker cluster reached (its start-up amortised over ``--frames`` frames only, so on a long run
it is conservative), assuming independent frames and a shared file system that keeps up: a
projection, not a measurement of N machines. The Ray overhead per frame against ``two`` (same
workers, same threads) is printed beside it.
"""

from __future__ import annotations

import argparse
import json
import os
import shlex
import shutil
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from bench.trees import ROOT as ROOT  # the tests compare trees with it
from bench.trees import compared_trees
from frameio import write_json

MODES: dict[str, tuple[str, ...]] = {
    "one": ("--workers", "1"),
    "two": ("--workers", "2"),
    "ray": ("--engine", "ray", "--workers", "2"),
}
"""mode -> the ``dtof render`` / ``dtof simulate`` arguments that choose it"""
RECIPES = ("indoor_room", "street", "tabletop", "office", "kitchen")
PROJECTION_MACHINES = (1, 4, 16, 64)


def run_timed(tree: Path, command: list[str], log: Path, env: dict | None = None) -> float:
    """Wall-clock seconds of ``python -m dtof.cli COMMAND`` run with ``tree``; output appended to
    ``log``. A failed command stops the benchmark, naming the log."""
    log.parent.mkdir(parents=True, exist_ok=True)
    full_env = {**os.environ, "PYTHONPATH": str(tree), "PYTHONUNBUFFERED": "1", **(env or {})}
    cmd = [sys.executable, "-m", "dtof.cli", *command]
    with open(log, "a") as out:
        out.write(f"$ {shlex.join(cmd)}\n")
        out.flush()
        t0 = time.perf_counter()
        proc = subprocess.run(cmd, cwd=tree, env=full_env, stdout=out, stderr=subprocess.STDOUT)
        seconds = time.perf_counter() - t0
    if proc.returncode != 0:
        raise SystemExit(
            f"{tree}: `dtof {shlex.join(command)}` failed with exit {proc.returncode} (log: {log})"
        )
    return seconds


def render_command(tree: Path, recipe: str, out: Path, args, mode: str) -> list[str]:
    """``dtof render`` of frames ``0..args.frames-1`` of ``tree``'s own ``scenes/<recipe>.toml``."""
    return [
        "render",
        "--recipe",
        str(tree / "scenes" / f"{recipe}.toml"),
        "--count",
        str(args.frames),
        "--seed",
        "0",
        "--out",
        str(out),
        "--width",
        str(args.width),
        "--height",
        str(args.height),
        *MODES[mode],
        *shlex.split(args.render_args),
    ]


def simulate_command(dataset: Path, args, mode: str) -> list[str]:
    return ["simulate", str(dataset), "--sensor", args.sensor, "--overwrite", *MODES[mode]]


_RAY_START = """
import logging, os, time
t0 = time.perf_counter()
import ray
ray.init(num_cpus=os.cpu_count() or 1, include_dashboard=False, log_to_driver=False,
         logging_level=logging.WARNING)
ray.shutdown()
print(time.perf_counter() - t0)
"""
"""Start and stop a local Ray cluster as ``farm``'s Ray backend does; prints the seconds."""


def ray_start_s() -> float:
    """Seconds to import Ray and start and stop a local cluster (what ``--engine ray`` pays once
    per command, beside the per-task cost), in a fresh process."""
    proc = subprocess.run([sys.executable, "-c", _RAY_START], capture_output=True, text=True)
    if proc.returncode != 0:
        raise SystemExit(f"starting a local Ray cluster failed: {proc.stderr.strip()[-500:]}")
    return float(proc.stdout.strip().splitlines()[-1])


def frames_per_hour(frames: int, seconds: float) -> float:
    """Frames an hour at ``frames`` frames in ``seconds`` of wall-clock time."""
    if frames <= 0 or seconds <= 0:
        raise ValueError(f"frames_per_hour needs frames > 0 and seconds > 0, got {frames} and {seconds}")
    return 3600.0 * frames / seconds


def measure(tree_name: str, tree: Path, recipe: str, mode: str, args, store: dict, save) -> None:
    """Measure what ``store`` lacks of (tree, recipe, mode): render, then simulate."""
    key = f"{tree_name}/{mode}/{recipe}"
    entry = store.setdefault(key, {"frames": args.frames})
    dataset = args.out / tree_name / mode / recipe
    log = args.out / tree_name / mode / f"{recipe}.log"
    if "render_s" not in entry:
        if dataset.exists():
            shutil.rmtree(dataset)  # a half-rendered dataset from an interrupted run: its time is lost
        entry["render_s"] = round(run_timed(tree, render_command(tree, recipe, dataset, args, mode), log), 3)
        save()
        print(f"{key}: render {entry['render_s']:.1f} s for {args.frames} frames", flush=True)
    if args.simulate and "simulate_s" not in entry:
        with tempfile.TemporaryDirectory(prefix="drjit-home-") as home:
            seconds = run_timed(tree, simulate_command(dataset, args, mode), log, env={"HOME": home})
        entry["simulate_s"] = round(seconds, 3)
        save()
        print(f"{key}: simulate {entry['simulate_s']:.1f} s for {args.frames} frames", flush=True)


def summarise(store: dict) -> dict:
    """``{tree: {recipe: {mode: {"render_fph", "simulate_fph"}}}}`` from the measured entries."""
    out: dict = {}
    for key, entry in store.items():
        tree, mode, recipe = key.split("/")
        row = out.setdefault(tree, {}).setdefault(recipe, {}).setdefault(mode, {})
        for stage in ("render", "simulate"):
            if f"{stage}_s" in entry:
                row[f"{stage}_fph"] = round(frames_per_hour(entry["frames"], entry[f"{stage}_s"]), 1)
                row[f"{stage}_s_per_frame"] = round(entry[f"{stage}_s"] / entry["frames"], 2)
    return out


def _cell(tree_rows: dict, trees: list[str], recipe: str, mode: str, stage: str) -> str:
    values = [tree_rows.get(t, {}).get(recipe, {}).get(mode, {}).get(f"{stage}_fph") for t in trees]
    return " -> ".join("-" if v is None else f"{v:.0f}" for v in values)


def table(summary: dict, modes: list[str]) -> str:
    """Markdown: frames per hour per recipe and mode (``before -> after`` with two trees)."""
    trees = [t for t in ("before", "after") if t in summary]
    recipes = list(dict.fromkeys(r for t in trees for r in summary[t]))
    head = [f"render {m}" for m in modes] + [f"simulate {m}" for m in modes]
    lines = ["| recipe | " + " | ".join(head) + " |", "|---" * (len(head) + 1) + "|"]
    for recipe in recipes:
        cells = [_cell(summary, trees, recipe, m, "render") for m in modes]
        cells += [_cell(summary, trees, recipe, m, "simulate") for m in modes]
        lines.append(f"| {recipe} | " + " | ".join(cells) + " |")
    return "\n".join(lines)


def projection(summary: dict, store: dict, start_s: float | None, tree: str = "after") -> dict:
    """Frames per hour of N machines like this one on Ray: N x the local two-worker cluster's
    rate (mean over recipes), as measured (``machines``) and with the cluster's one-time start
    ``start_s`` taken out of each command (``machines_steady``: a long run, where it is amortised);
    and Ray's overhead per frame against two local workers, seconds."""
    rows = summary.get(tree, {})
    out: dict = {}
    for stage in ("render", "simulate"):
        ray = [r["ray"][f"{stage}_fph"] for r in rows.values() if f"{stage}_fph" in r.get("ray", {})]
        if not ray:
            continue
        rate = statistics.mean(ray)
        steady = None
        if start_s is not None:
            runs = [e for k, e in store.items() if k.startswith(f"{tree}/ray/") and f"{stage}_s" in e]
            steady = statistics.mean(
                frames_per_hour(e["frames"], max(e[f"{stage}_s"] - start_s, 1e-3)) for e in runs
            )
        overhead = [
            r["ray"][f"{stage}_s_per_frame"] - r["two"][f"{stage}_s_per_frame"]
            for r in rows.values()
            if f"{stage}_s_per_frame" in r.get("ray", {}) and f"{stage}_s_per_frame" in r.get("two", {})
        ]
        out[stage] = {
            "per_machine_fph": round(rate, 1),
            "machines": {n: round(n * rate) for n in PROJECTION_MACHINES},
            "steady_per_machine_fph": None if steady is None else round(steady, 1),
            "machines_steady": {} if steady is None else {n: round(n * steady) for n in PROJECTION_MACHINES},
            "ray_overhead_s_per_frame": round(statistics.mean(overhead), 2) if overhead else None,
        }
    return out


def projection_table(proj: dict) -> str:
    """Markdown: projected frames per hour by machine count, as measured / start-up amortised."""
    head = [f"{s} frames/h (measured / start-up amortised)" for s in proj]
    lines = ["| machines like this one | " + " | ".join(head) + " |", "|---" * (len(proj) + 1) + "|"]
    for n in PROJECTION_MACHINES:
        cells = []
        for p in proj.values():
            steady = p["machines_steady"].get(n)
            cells.append(f"{p['machines'][n]:,} / " + ("-" if steady is None else f"{steady:,}"))
        lines.append(f"| {n} | " + " | ".join(cells) + " |")
    return "\n".join(lines)


def plot(summary: dict, modes: list[str], path: Path, tree: str = "after") -> None:
    """Bars of frames per hour per recipe, one per mode, render and simulate side by side."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    import numpy as np

    rows = summary.get(tree, {})
    recipes = list(rows)
    fig, axes = plt.subplots(1, 2, figsize=(11, 3.8), dpi=110)
    width = 0.8 / max(1, len(modes))
    for ax, stage in zip(axes, ("render", "simulate")):
        for k, mode in enumerate(modes):
            values = [rows[r].get(mode, {}).get(f"{stage}_fph", 0.0) for r in recipes]
            x = np.arange(len(recipes)) + (k - (len(modes) - 1) / 2) * width
            bars = ax.bar(x, values, width, label=mode)
            ax.bar_label(bars, fmt="%.0f", fontsize=7)
        ax.set_xticks(np.arange(len(recipes)), recipes, fontsize=8)
        ax.set_ylabel("frames per hour")
        ax.set_title(f"dtof {stage}")
        ax.legend(fontsize=8, title="mode", title_fontsize=8)
    fig.tight_layout()
    fig.savefig(path)
    plt.close(fig)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument(
        "--out", type=Path, required=True, help="folder for the datasets, logs and throughput.json"
    )
    ap.add_argument("--recipes", default=",".join(RECIPES), help="comma-separated recipe names")
    ap.add_argument("--frames", type=int, default=4, help="frames per (recipe, mode), >= 1")
    ap.add_argument("--width", type=int, default=640)
    ap.add_argument("--height", type=int, default=480)
    ap.add_argument("--sensor", default="vl53l5cx_8x8", help="the preset dtof simulate runs")
    ap.add_argument("--modes", default=",".join(MODES), help=f"comma-separated, of {', '.join(MODES)}")
    ap.add_argument("--before-tree", type=Path, help="checkout of the tree to compare with")
    ap.add_argument("--render-args", default="", help='more dtof render arguments, e.g. "--samples 4"')
    ap.add_argument("--no-simulate", dest="simulate", action="store_false", help="render only")
    args = ap.parse_args(argv)
    if args.frames < 1:
        raise SystemExit(f"--frames {args.frames}: must be >= 1")
    modes = [m for m in args.modes.split(",") if m]
    unknown = [m for m in modes if m not in MODES]
    if unknown or not modes:
        bad = ", ".join(unknown) or "(none given)"
        raise SystemExit(f"--modes {args.modes!r}: unknown {bad}; known: {', '.join(MODES)}")
    recipes = [r for r in args.recipes.split(",") if r]
    trees = compared_trees(args.before_tree, "dtof/cli.py")
    args.out.mkdir(parents=True, exist_ok=True)
    path = args.out / "throughput.json"
    saved = json.loads(path.read_text()) if path.is_file() else {}
    settings = {k: getattr(args, k) for k in ("frames", "width", "height", "sensor", "render_args")}
    if saved and saved.get("settings") != settings:
        raise SystemExit(f"{path}: measured with {saved.get('settings')}, not {settings}; use another --out")
    store: dict = saved.get("runs", {})

    def save(**summary) -> None:
        doc = {"settings": settings, "trees": {k: str(v) for k, v in trees.items()}, "runs": store}
        if "ray_start_s" in saved:
            doc["ray_start_s"] = saved["ray_start_s"]
        write_json(path, doc | summary)  # atomic: an interrupted run keeps what it measured

    for recipe in recipes:
        for mode in modes:
            for name, tree in trees.items():
                measure(name, tree, recipe, mode, args, store, save)
    if "ray" in modes and "ray_start_s" not in saved:
        saved["ray_start_s"] = round(statistics.median(ray_start_s() for _ in range(3)), 3)
        print(f"local Ray cluster start + stop: {saved['ray_start_s']:.1f} s (median of 3)", flush=True)
    summary = summarise(store)
    proj = projection(summary, store, saved.get("ray_start_s")) if "ray" in modes and "two" in modes else {}
    save(summary=summary, projection=proj)
    if summary.get("after"):
        plot(summary, modes, args.out / "throughput.png")
    print(f"frames per hour, {args.width}x{args.height}, {args.frames} frames per recipe and mode:")
    print(table(summary, modes))
    if proj:
        print("Ray projection (N x the local two-worker cluster):")
        print(projection_table(proj))
        for stage, p in proj.items():
            print(f"{stage}: Ray overhead against two local workers {p['ray_overhead_s_per_frame']} s/frame")
    return 0


if __name__ == "__main__":
    sys.exit(main())
