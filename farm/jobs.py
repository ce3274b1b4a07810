"""The per-frame jobs the engines run: rendering a dataset, simulating a sensor on it, importing a
published dataset and exporting ours to a published layout.

Each takes the parsed command-line arguments of the single-process command (as a dict) and
narrows them per task; a worker runs ``MODULE.run(args)`` of the library function behind a local
``dtof render`` / ``dtof simulate`` / ``dtof import`` / ``dtof export`` (``studio.options``,
``sensors.options``, ``datasets.worker``, ``datasets.export_worker``), never the command line.
Nothing here imports bpy, mitsuba or the importers; which frames are finished is read from the
folders.
"""

from __future__ import annotations

import os
import time
from collections.abc import Callable
from pathlib import Path

from farm.engine import Job
from frameio import (
    FrameError,
    append_record,
    frame_dir,
    frame_name,
    is_finished_frame,
    list_frames,
    remove_stale_frame_dirs,
    sensor_path,
)
from scenes.spec import read_spec

FRAME_SELECTION = "__frame_selection__"
"""Key of the JSON stand-in ``{FRAME_SELECTION: "0,3,7"}`` for an ``argparse`` frame selection
(``frameio.selection.FrameSelection``); :mod:`farm.worker` turns it back into one."""


def selection(frames: list[int]) -> dict:
    return {FRAME_SELECTION: ",".join(str(k) for k in sorted(frames))}


def _failure_writer(folder: Path, engine: str, extra) -> Callable[[int, str, int], None]:
    """A job's ``on_failed``: the ``failed`` line of ``folder``'s manifest for a frame given up on
    (frame, index, engine, attempts, the last error), plus ``extra(index)``'s fields."""

    def on_failed(index: int, error: str, attempts: int) -> None:
        record = {
            "frame": frame_name(index),
            "index": index,
            "status": "failed",
            "engine": engine,
            "attempts": attempts,
            "error": f"gave up after {attempts} attempt(s): {error}",
        }
        append_record(folder, {**record, **extra(index)})

    return on_failed


def render_job(
    args: dict, indices: list[int] | None = None, module: str = "studio.options", engine: str = "local"
) -> Job:
    """``dtof render`` arguments (``vars(args)``) and the frame indices they select (this shard's)
    -> a job over the frames not yet finished.

    Each task runs :func:`studio.options.run` (the render of one process) with ``--frames``
    narrowed to its own frames (``--start`` dropped), so each worker samples the same specs
    (``sample(recipe, seed, index)``) a single process would. Replays (``spec``) hand each task
    its own spec files; ``indices`` is then ignored (the specs' own indices count).
    """
    out = Path(args["out"])
    if args.get("spec"):
        by_index: dict[int, str] = {}
        for p in args["spec"]:
            index = read_spec(p).index
            if index in by_index:
                raise FrameError(f"{p}: frame index {index} is also the index of {by_index[index]}")
            by_index[index] = str(p)
        indices = sorted(by_index)

        def split(frames: list[int]) -> list[tuple[list[int], dict]]:
            return [(frames, {**args, "frames": None, "spec": [by_index[i] for i in frames]})]
    else:
        if indices is None:
            raise ValueError("render_job needs the selected frame indices (or spec files)")

        def split(frames: list[int]) -> list[tuple[list[int], dict]]:
            return [(frames, {**args, "start": None, "frames": selection(frames)})]

    todo = [k for k in indices if not is_finished_frame(frame_dir(out, k))]

    on_failed = _failure_writer(
        out, engine, lambda k: {"recipe_path": str(args.get("recipe")), "seed": args.get("seed")}
    )

    return Job(
        label=f"render {out}",
        module=module,
        threads_arg="threads",
        frames=todo,
        split=split,
        is_done=lambda k: is_finished_frame(frame_dir(out, k)),
        on_failed=on_failed,
        cleanup=lambda k: remove_stale_frame_dirs(out, k),
        skipped=len(indices) - len(todo),
    )


def simulate_job(
    args: dict, frames: list[int] | None, module: str = "sensors.options", engine: str = "local"
) -> Job:
    """``dtof simulate`` arguments -> a job over the finished frames (or ``frames``) whose
    ``dtof/<preset>.npz`` is missing (or all of them with ``overwrite``).

    Each frame's outcome is a line of ``manifest-simulate-<preset>.jsonl`` in the dataset folder
    (status ``ok`` or ``failed``; the render manifest is left alone).
    """
    from sensors.preset import resolve_preset  # numpy only: the preset's name for the file

    dataset = Path(args["dataset"])
    preset = resolve_preset(args["sensor"]).name
    folders = {int(f.name): f for f in list_frames(dataset)}
    if frames is not None:
        missing = [k for k in frames if k not in folders]
        if missing:
            raise FrameError(f"{dataset}: no finished frame(s) {', '.join(map(str, missing[:10]))}")
        chosen = sorted(set(frames))
    else:
        chosen = sorted(folders)
    overwrite = bool(args.get("overwrite"))
    t_start = time.time()

    def done(k: int) -> bool:
        p = sensor_path(folders[k], preset)
        try:
            return not overwrite or os.stat(p).st_mtime >= t_start - 1.0
        except FileNotFoundError:
            return False

    todo = [k for k in chosen if overwrite or not sensor_path(folders[k], preset).exists()]
    stage = f"simulate-{preset}"

    def record(index: int, status: str, **extra) -> None:
        append_record(
            dataset,
            {
                "frame": frame_name(index),
                "index": index,
                "status": status,
                "sensor": preset,
                "engine": engine,
                **extra,
            },
            stage=stage,
        )

    return Job(
        label=f"simulate {preset} {dataset}",
        module=module,
        frames=todo,
        split=lambda fr: [(fr, {**args, "frames": selection(fr)})],
        is_done=done,
        on_failed=lambda k, err, n: record(
            k, "failed", attempts=n, error=f"gave up after {n} attempt(s): {err}"
        ),
        on_ok=lambda k, s: record(k, "ok", task_seconds=round(s, 3)),
        skipped=len(chosen) - len(todo),
    )


def import_job(
    args: dict,
    frames: dict[int, dict],
    skipped: int = 0,
    module: str = "datasets.worker",
    engine: str = "local",
) -> Job:
    """``dtof import`` arguments and the planned frames (index -> JSON record of its source frame,
    ``datasets.ImportPlan.task_records``) -> a job over them.

    The driver scanned the dataset once (``datasets.plan_import``); each task hands its frames'
    records to the worker as ``source_frames`` (:mod:`datasets.worker` then writes exactly those,
    without scanning again, and goes on past a frame that fails). A frame given up on is a
    ``failed`` line of the dataset's ``manifest.jsonl``.
    """
    out = Path(args["out"])

    def split(fr: list[int]) -> list[tuple[list[int], dict]]:
        return [(fr, {**args, "source_frames": {str(k): frames[k] for k in fr}})]

    on_failed = _failure_writer(
        out, engine, lambda k: {"format": args.get("format"), "source_id": frames[k].get("source_id")}
    )

    return Job(
        label=f"import {args.get('format')} {out}",
        module=module,
        frames=sorted(frames),
        split=split,
        is_done=lambda k: is_finished_frame(frame_dir(out, k)),
        on_failed=on_failed,
        cleanup=lambda k: remove_stale_frame_dirs(out, k),
        skipped=skipped,
    )


def export_job(
    args: dict,
    frames: dict[int, dict],
    state_dir: str | os.PathLike,
    skipped: int = 0,
    module: str = "datasets.export_worker",
    engine: str = "local",
) -> Job:
    """``dtof export`` arguments and the planned frames (index -> the frame's target,
    ``datasets.ExportPlan.task_records``) -> a job over them.

    The driver planned the export once (``datasets.plan_export``: checks, ``dtof_export.json``);
    each task hands its frames' targets to the worker as ``export_frames``
    (:mod:`datasets.export_worker` then writes exactly those and goes on past a frame that fails).
    A frame is done when its record ``state_dir/NNNNNN.json`` exists; one given up on is a
    ``failed`` line of ``state_dir/manifest.jsonl``. The per-dataset files (split lists) are the
    driver's to write once every frame is done (``datasets.finish_export``).
    """
    state = Path(state_dir)

    def split(fr: list[int]) -> list[tuple[list[int], dict]]:
        return [(fr, {**args, "export_frames": {str(k): frames[k] for k in fr}})]

    on_failed = _failure_writer(state, engine, lambda k: {"format": args.get("format")})

    return Job(
        label=f"export {args.get('format')} {args.get('out')}",
        module=module,
        frames=sorted(frames),
        split=split,
        is_done=lambda k: (state / f"{frame_name(k)}.json").is_file(),
        on_failed=on_failed,
        skipped=skipped,
    )
