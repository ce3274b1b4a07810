"""A stand-in worker module for the engine tests (``tests/cli/test_farm.py``): frames without
Blender, with faults on demand.

``run(args)`` writes frames ``args.start .. args.start + args.count - 1`` of ``args.out`` the way
the studio does (temporary folder, ``camera.json`` last, rename, one manifest line), each holding
``value.json`` = a pure function of ``(seed, index)``, and ``threads.json`` = the thread budget the
engine gave the worker (its ``threads`` argument and ``OMP_NUM_THREADS``). Faults, for the retry paths:

- ``fail``: indices that raise every time (recorded ``failed`` by the worker, like a bad spec);
- ``crash_once``: indices whose first attempt kills the worker process with SIGKILL mid-frame
  (a marker file in ``args.out`` remembers the attempt);
- ``sleep_s``: seconds spent per frame (so a test can kill a worker while it works).
"""

from __future__ import annotations

import os
import signal
import time
from pathlib import Path

import numpy as np

from frameio import (
    Camera,
    append_record,
    commit_frame_dir,
    frame_dir,
    frame_name,
    is_finished_frame,
    write_camera,
    write_json,
)


def frame_value(seed: int, index: int) -> dict:
    import hashlib

    h = hashlib.sha256(f"{seed}:{index}".encode()).hexdigest()
    return {"seed": seed, "index": index, "hash": h}


def run(args) -> int:
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    failed = 0
    i, n = args.shard
    start = int(args.start or 0)
    chosen = args.frames.indices() if args.frames is not None else range(start, start + int(args.count))
    for index in chosen:
        if index % n != i or is_finished_frame(frame_dir(out, index)):
            continue
        try:
            with commit_frame_dir(out, index) as tmp:
                write_json(tmp / "value.json", frame_value(int(args.seed), index))
                threads = {
                    "threads": getattr(args, "threads", None),
                    "omp": os.environ.get("OMP_NUM_THREADS"),
                }
                write_json(tmp / "threads.json", threads)  # what the engine gave this worker
                time.sleep(float(getattr(args, "sleep_s", 0.0) or 0.0))
                marker = out / f".crashed-{index}"
                if index in (getattr(args, "crash_once", None) or []) and not marker.exists():
                    marker.touch()
                    os.kill(os.getpid(), signal.SIGKILL)
                if index in (getattr(args, "fail", None) or []):
                    raise ValueError("injected failure")
                write_camera(tmp, Camera(K=np.eye(3), width=1, height=1, world_from_camera=np.eye(4)))
        except ValueError as exc:
            append_record(
                out,
                {
                    "frame": frame_name(index),
                    "index": index,
                    "status": "failed",
                    "error": f"ValueError: {exc}",
                },
            )
            failed += 1
            continue
        append_record(out, {"frame": frame_name(index), "index": index, "status": "ok", "pid": os.getpid()})
    return 1 if failed else 0
