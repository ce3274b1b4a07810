"""Seconds per ``dtof simulate`` frame, split into Dr.Jit kernel compilation, kernel execution and
the rest, before and after a change, interleaved (issue 30: at most 0.5 s per 8x8 flash frame).

    python -m bench.simulate_before_after renders/room --sensor vl53l5cx_8x8 --out renders/simspeed \\
        [--before-tree ../before] [--frames 0:6] [--threads 2]

Each frame is simulated in a fresh process with an empty Dr.Jit kernel cache (``HOME`` pointed
at a new folder: the LLVM backend keeps its cache in ``~/.drjit``; Mitsuba's import, once per
``dtof simulate`` process, is left out), which is what a user's first
pass over a new dataset costs: every frame's scene compiles its own kernels, because Dr.Jit bakes
the scene's layout (instance tables, the sensor's pose) into them. Frames are copied into
``OUT/<tree>/`` first, so the dataset is not written to. With ``--before-tree`` the two trees
alternate frame by frame, so both see the same machine load. Writes ``OUT/simulate_speed.json``
and prints a Markdown table (means over frames).

With ``--one-process`` each tree simulates all the selected frames in one fresh process (an empty
kernel cache at its start, as a user's ``dtof simulate`` of a new dataset), the trees one after
the other; the table then gives the first frame and the frames after it apart, since frames that
share their compiled kernels (``sensors.mitsuba.layout``) pay the compilation once.
"""

from __future__ import annotations

import argparse
import json
import os
import shutil
import statistics
import subprocess
import sys
import tempfile
from pathlib import Path

from bench.trees import ROOT as ROOT  # the tests compare trees with it
from bench.trees import compared_trees

_CHILD = r"""
import json, sys, time
sys.path.insert(0, sys.argv[1])
t0 = time.perf_counter()
import drjit as dr
from sensors.mitsuba import backend
from sensors.simulate import SimulationOptions, simulate_frame
backend.use_variant("auto")  # the process's one-time import, not a per-frame cost of dtof simulate
dr.set_flag(dr.JitFlag.KernelHistory, True)
if int(sys.argv[4]):
    dr.set_thread_count(int(sys.argv[4]))
from sensors.mitsuba.settings import RenderSettings
mode = sys.argv[5] if len(sys.argv) > 5 else None
options = SimulationOptions(render=RenderSettings(mode=mode)) if mode else SimulationOptions()
t_import = time.perf_counter() - t0
for frame in json.loads(sys.argv[2]):
    dr.kernel_history()  # drop the kernels of what came before
    t0 = time.perf_counter()
    simulate_frame(frame, sys.argv[3], options, overwrite=True)
    total = time.perf_counter() - t0
    history = dr.kernel_history()
    ms = lambda key: sum((k.get(key) or 0.0) for k in history) / 1000.0
    print("RESULT " + json.dumps({
        "import_s": t_import, "total_s": total, "compile_s": ms("codegen_time") + ms("backend_time"),
        "execute_s": ms("execution_time"), "kernels": len(history),
    }), flush=True)
"""


def simulate_frames(
    tree: Path, frames: list[Path], sensor: str, threads: int, mode: str | None = None
) -> list[dict]:
    """``frames`` one after the other in one fresh process of ``tree`` that starts with a cold
    kernel cache; the timings of each. ``mode``: ``transient`` or ``ray`` (default: the
    simulator's)."""
    with tempfile.TemporaryDirectory(prefix="dtof_drjit_home_") as home:
        env = {**os.environ, "HOME": home, "PYTHONPATH": str(tree)}
        done = subprocess.run(
            [
                sys.executable,
                "-c",
                _CHILD,
                str(tree),
                json.dumps([str(Path(f).resolve()) for f in frames]),
                sensor,
                str(threads),
                *([mode] if mode else []),
            ],
            env=env,
            cwd=tree,
            capture_output=True,
            text=True,
        )
    lines = [x for x in done.stdout.splitlines() if x.startswith("RESULT ")]
    if done.returncode != 0 or len(lines) != len(frames):
        names = ", ".join(f.name for f in frames)
        raise SystemExit(f"simulate of {names} with {tree} failed:\n{done.stderr[-3000:]}")
    return [json.loads(x[len("RESULT ") :]) for x in lines]


def simulate_once(tree: Path, frame: Path, sensor: str, threads: int, mode: str | None = None) -> dict:
    """One frame in a fresh process of ``tree`` with a cold kernel cache; its timings."""
    return simulate_frames(tree, [frame], sensor, threads, mode)[0]


def summarise(runs: list[dict]) -> dict:
    out = {"frames": len(runs)}
    for key in ("total_s", "compile_s", "execute_s"):
        out[key] = round(statistics.mean(r[key] for r in runs), 3)
    out["other_s"] = round(out["total_s"] - out["compile_s"] - out["execute_s"], 3)
    return out


def table(results: dict) -> str:
    lines = ["| tree | frames | s/frame | kernel compile | kernel execution | other (load, SPAD, writes) |"]
    lines.append("|---|---|---|---|---|---|")
    for name, s in results.items():
        lines.append(
            f"| {name} | {s['frames']} | {s['total_s']:.2f} | {s['compile_s']:.2f} | {s['execute_s']:.2f} "
            f"| {s['other_s']:.2f} |"
        )
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    from frameio import select_frames
    from frameio.selection import parse_frame_selection

    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument(
        "dataset", type=Path, help="dataset folder of rendered frames (with their Mitsuba scenes)"
    )
    ap.add_argument("--sensor", default="vl53l5cx_8x8")
    ap.add_argument("--out", type=Path, required=True, help="folder for the frame copies and the summary")
    ap.add_argument("--before-tree", type=Path, help="checkout of the tree to compare with")
    ap.add_argument("--frames", default=None, help="frame selection, e.g. 0:6 (default: all)")
    ap.add_argument("--mode", choices=("transient", "ray"), help="render mode (default: the simulator's)")
    ap.add_argument(
        "--one-process",
        action="store_true",
        help="all frames in one process per tree (cold kernel cache at its start), not one each",
    )
    ap.add_argument(
        "--threads",
        type=int,
        default=2,
        help="Dr.Jit threads (dr.set_thread_count; 0 = the default: the process's cores, or OMP_NUM_THREADS)",
    )
    args = ap.parse_args(argv)
    selection = parse_frame_selection(args.frames) if args.frames else None
    frames = [f for f in select_frames(args.dataset, selection) if (f / "scene").is_dir()]
    if not frames:
        raise SystemExit(f"{args.dataset}: no rendered frames with a Mitsuba scene (scene/) selected")
    trees = compared_trees(args.before_tree, "sensors/simulate.py")
    runs: dict[str, list[dict]] = {name: [] for name in trees}

    def copy_of(name: str, frame: Path) -> Path:
        copy = args.out / name / frame.name
        if not copy.is_dir():
            shutil.copytree(frame, copy, ignore=shutil.ignore_patterns("dtof"))
        return copy

    def report(i: int, name: str, frame: Path, r: dict) -> None:
        print(
            f"[{i + 1}/{len(frames)}] {name} {frame.name}: {r['total_s']:.2f} s "
            f"(compile {r['compile_s']:.2f}, execute {r['execute_s']:.2f})",
            flush=True,
        )

    if args.one_process:
        for name, tree in trees.items():
            runs[name] = simulate_frames(
                tree, [copy_of(name, f) for f in frames], args.sensor, args.threads, args.mode
            )
            for i, (frame, r) in enumerate(zip(frames, runs[name])):
                report(i, name, frame, r)
    else:
        for i, frame in enumerate(frames):
            for name, tree in trees.items():
                r = simulate_once(tree, copy_of(name, frame), args.sensor, args.threads, args.mode)
                runs[name].append(r)
                report(i, name, frame, r)
    results = {name: summarise(r) for name, r in runs.items()}
    if args.one_process and len(frames) > 1:
        results = {
            **{f"{name}, frame 1": summarise(r[:1]) for name, r in runs.items()},
            **{f"{name}, frames 2-{len(frames)}": summarise(r[1:]) for name, r in runs.items()},
        }
    summary = {
        "dataset": str(args.dataset),
        "sensor": args.sensor,
        "threads": args.threads,
        "one_process": args.one_process,
        "mode": args.mode,
        "trees": {k: str(v) for k, v in trees.items()},
        "results": results,
        "runs": runs,
    }
    args.out.mkdir(parents=True, exist_ok=True)
    (args.out / "simulate_speed.json").write_text(json.dumps(summary, indent=1) + "\n")
    print(table(results))
    return 0


if __name__ == "__main__":
    sys.exit(main())
