"""Writing imported frames: each frame is claimed (``frameio.locks``, as ``dtof render`` does), decoded,
checked and committed atomically (assembled under ``.NNNNNN.tmp-<pid>/``, then renamed), and its
``manifest.jsonl`` line appended (one ``O_APPEND`` write, so two writers never interleave)."""

from __future__ import annotations

import os
import time
import zlib
from collections.abc import Callable, Iterable
from pathlib import Path
from typing import NamedTuple

from datasets.records import FrameData, LayoutError, SourceFrame, _check_frame, format_version
from datasets.resume import _finished_as
from frameio import (
    NATIVE_SENSOR,
    Camera,
    append_record,
    claim_frame,
    commit_frame_dir,
    frame_dir,
    frame_name,
    save_npz,
    sensor_path,
    write_camera,
    write_exr,
    write_json,
    write_mask,
    write_rgb,
)


def write_frame(
    out_dir: Path,
    index: int,
    fmt: str,
    src: SourceFrame,
    data: FrameData,
    src_root: str | None = None,
    on_commit: Callable[[], None] | None = None,
) -> Path:
    """Write one frame folder ``out_dir/NNNNNN`` atomically (:func:`frameio.commit_frame_dir`; a
    folder another process finished first is kept and ours dropped). The caller holds the claim.
    ``on_commit`` runs right after our folder is renamed into place, with no signal landing between
    the two (the frame's manifest line)."""
    with commit_frame_dir(out_dir, index, if_finished="keep", on_commit=on_commit) as tmp:
        h, w = data.z_depth.shape
        write_rgb(tmp / "rgb.png", data.rgb)
        write_exr(tmp / "z_depth.exr", data.z_depth)
        write_mask(tmp / "mask.png", data.valid)
        camera = Camera(
            K=data.K,
            width=int(w),
            height=int(h),
            world_from_camera=data.world_from_camera,
            extra={
                "convention": "OpenCV (x right, y down, z forward); pixel centres at integer (u, v)",
                "versions": {"importer": f"datasets.{fmt}", "importer_version": format_version(fmt)},
            },
        )
        write_camera(tmp, camera)
        root = Path(src_root).resolve() if src_root else None

        def rel(p: str) -> str:
            """The source file relative to the dataset root, however SRC was given (absolute,
            relative, through ``..``); a file outside the root keeps its path as given."""
            try:
                return str(Path(p).resolve().relative_to(root)) if root else p
            except ValueError:
                return p

        spec = {
            "source": {
                "format": fmt,
                "frame_id": src.source_id,
                "files": {k: rel(v) for k, v in src.files.items()},
                "split": src.meta.get("split"),
            },
            "index": index,
            "importer_version": format_version(fmt),
            "has_native": data.native is not None,
            **data.spec_facts(),
        }
        write_json(tmp / "spec.json", spec)
        if data.native is not None:
            save_npz(sensor_path(tmp, NATIVE_SENSOR), **data.native)
    return frame_dir(out_dir, index)


def _import_one(fmt_name: str, src: SourceFrame, out_dir: str, index: int, src_root: str) -> dict | None:
    """Decode, check and write one frame, appending its manifest line the moment its folder is
    renamed into place (so a finished frame is always recorded, whenever a signal comes); returns
    the record, or None when another process finished the frame first (its line is its own)."""
    from datasets.registry import get_format

    fmt = get_format(fmt_name)
    out = Path(out_dir)
    t0 = time.perf_counter()
    try:
        loaded = fmt.load(src)
    except (OSError, EOFError, zlib.error) as exc:  # a decoder reading corrupt bytes, not our bug
        files = ", ".join(sorted(set(src.files.values())))
        raise LayoutError(f"{fmt_name}: frame {src.source_id}: cannot decode {files} ({exc})") from None
    data = _check_frame(fmt_name, src, loaded)
    t1 = time.perf_counter()
    record = {
        "frame": frame_name(index),
        "index": index,
        "status": "ok",
        "format": fmt_name,
        "source_id": src.source_id,
        "width": int(data.rgb.shape[1]),
        "height": int(data.rgb.shape[0]),
        "has_native": data.native is not None,
    }

    def record_frame() -> None:
        t2 = time.perf_counter()
        seconds = {"load": t1 - t0, "write": t2 - t1, "total": t2 - t0}
        record["timings_s"] = {k: round(v, 4) for k, v in seconds.items()}
        append_record(out, record)

    write_frame(out, index, fmt_name, src, data, src_root, on_commit=record_frame)
    return record if "timings_s" in record else None  # timed and appended only when ours committed


class FramesWritten(NamedTuple):
    """What :func:`import_frames` did."""

    written: int
    failed: dict[int, str]
    """index -> message of each frame that failed (``keep_going``)."""
    left: list[int]
    """Indices another live process holds the lock of: left to it."""


def import_frames(
    fmt_name: str,
    out_dir: str | os.PathLike,
    frames: Iterable[tuple[int, SourceFrame | dict]],
    src_root: str,
    progress: bool = False,
    keep_going: bool = False,
) -> FramesWritten:
    """Decode, check and write ``frames`` (``(index, source frame or its record)``) in this
    process, in order. Each written frame gets its ``manifest.jsonl`` line as its folder is renamed
    into place, so the manifest lists exactly the finished frames whenever an error or a signal
    stops the run. The first error is raised unless ``keep_going``; then
    ``failed`` maps each failed index to its message and the other frames are still written (a
    farm task: the engine retries and records the failed ones).

    Each frame is claimed first (``frameio.claim_frame``, the lock ``dtof render`` takes): a frame
    another live process holds is left to it (:attr:`FramesWritten.left`), one finished by another
    process since the plan is not written again, and the lock of a dead process is reclaimed.
    """
    frames = [(i, f if isinstance(f, SourceFrame) else SourceFrame(**f)) for i, f in frames]
    out = Path(out_dir)
    bar = None
    if progress:
        from tqdm import tqdm

        bar = tqdm(total=len(frames), desc=f"import {fmt_name}", unit="frame", dynamic_ncols=True)
    written = 0
    failed: dict[int, str] = {}
    left: list[int] = []
    try:
        for i, f in frames:
            claim = claim_frame(out, i)
            if not claim.held:
                left.append(i)
                if bar:
                    bar.write(
                        f"frame {frame_name(i)} is being imported by {claim.owner.describe()}; left to it"
                    )
            else:
                try:
                    if bar and claim.reclaimed_from is not None:
                        bar.write(
                            f"frame {frame_name(i)}: took over the lock of "
                            f"{claim.reclaimed_from.describe()}, which is gone"
                        )
                    # A frame another process finished (since the plan, or first) has its own line.
                    if not _finished_as(out, i, fmt_name, f):
                        written += _import_one(fmt_name, f, str(out), i, src_root) is not None
                except Exception as exc:
                    if not keep_going:
                        raise
                    failed[i] = f"{type(exc).__name__}: {exc}"
                finally:
                    claim.release()
            if bar:
                bar.update()
        return FramesWritten(written, failed, left)
    finally:
        if bar:
            bar.close()
