"""Planning an import: scanning the source, numbering its frames, recording the source in
``import.json`` (fingerprint, format version) and refusing to resume into a folder that holds
another source or another importer version's frames; finished frames are left out of the plan."""

from __future__ import annotations

import dataclasses
import os
import shutil
from collections.abc import Sequence
from pathlib import Path

from datasets.options import _OptionsRead, check_options
from datasets.records import DatasetFormat, SourceFrame, layout_error
from frameio import (
    FrameError,
    ensure_dir,
    frame_dir,
    is_finished_frame,
    read_json,
    write_json,
)
from frameio.errors import ConfigError
from frameio.locks import folder_mutex, pid_alive, read_owner


@dataclasses.dataclass
class ImportPlan:
    """What :func:`plan_import` found: the frames still to write, numbered, and where."""

    format: str
    out_dir: Path
    src_root: str
    """The resolved source folder (``spec.json`` names files relative to it)."""
    n_frames: int
    """Frames of the source split."""
    todo: list[tuple[int, SourceFrame]]
    """``(index, frame)`` of every selected frame not finished in ``out_dir``, in index order."""
    skipped: int
    """Selected frames already finished by an earlier run."""

    def task_records(self) -> dict[int, dict]:
        """index -> the JSON-able record of its source frame (what a farm task is handed, so a
        worker writes exactly these frames without scanning the dataset again)."""
        return {i: dataclasses.asdict(f) for i, f in self.todo}


_FINGERPRINT_BYTES = 1 << 20
"""Bytes read from the start and from the end of a sampled file for :func:`source_fingerprint`."""


def source_fingerprint(frames: Sequence[SourceFrame], src_root: str | os.PathLike) -> str:
    """SHA-256 (hex) of what identifies a source: every frame's id and its files (paths relative
    to the source, sizes), and the first and last MiB of the files of the first and last frame.
    Cheap (a container file of gigabytes is sampled, not read) and stable when the source is
    moved; a re-exported or regenerated dataset with the same ids changes it."""
    import hashlib

    root = Path(src_root)
    h = hashlib.sha256()

    def rel(p: str) -> str:
        try:
            return Path(p).relative_to(root).as_posix()
        except ValueError:
            return str(p)

    sizes: dict[str, int] = {}
    for f in frames:
        h.update(f.source_id.encode() + b"\0")
        for role, p in sorted(f.files.items()):
            if p not in sizes:
                sizes[p] = os.stat(p).st_size if os.path.isfile(p) else -1
            h.update(f"{role}={rel(p)}:{sizes[p]}\0".encode())
    sampled = {p for f in (frames[:1] + frames[-1:]) for p in f.files.values() if sizes.get(p, -1) >= 0}
    for p in sorted(sampled):
        with open(p, "rb") as fh:
            h.update(fh.read(_FINGERPRINT_BYTES))
            if sizes[p] > 2 * _FINGERPRINT_BYTES:
                fh.seek(-_FINGERPRINT_BYTES, os.SEEK_END)
                h.update(fh.read(_FINGERPRINT_BYTES))
    return h.hexdigest()


_SOURCE_KEYS = ("format", "split", "source", "source_fingerprint", "frame_ids")
"""What ``import.json`` records of the source, all of which a resumed import must match."""


def _check_resume(out: Path, record: dict) -> None:
    """Refuse to mix two sources in one output folder (``import.json`` records the first): once
    it holds finished frames, a run must have the same format, split, source folder, source
    fingerprint and frame ids (``import.json`` files written before the fingerprint was recorded
    are checked on the other keys). A folder without ``import.json`` that holds frame folders
    (rendered frames, another tool's) is refused too, rather than counting its frames as imported."""
    path = out / "import.json"
    frames = (
        sorted(p.name for p in out.iterdir() if p.is_dir() and is_finished_frame(p)) if out.is_dir() else []
    )
    frames += _frames_in_flight(out)  # another process is importing into this folder right now
    if not frames:
        return  # nothing to mix with: a failed or empty earlier run's record is replaced
    if not path.is_file():
        raise FrameError(
            f"{out}: holds {len(frames)} frame folder(s) (e.g. {frames[0]}) but no import.json, so not "
            "frames of a dtof import (rendered frames?); use another --out"
        )
    old = read_json(path)
    _check_version(path, old, record)
    for key in _SOURCE_KEYS:
        if key in old and old[key] != record[key]:
            raise FrameError(
                f"{path}: this folder holds an import of another source (a different {key}: "
                f"{str(old[key])[:80]!r}, this run {str(record[key])[:80]!r}); use another --out"
            )


def _frames_in_flight(out: Path) -> list[str]:
    """Frames of ``out`` whose lock (``.NNNNNN.lock``) a live process holds: being written now."""
    held = []
    for lock in sorted(out.glob(".[0-9][0-9][0-9][0-9][0-9][0-9].lock")) if out.is_dir() else []:
        owner = read_owner(lock)
        if owner is not None and owner.alive():
            held.append(f"{lock.name[1:7]} (being written by {owner.describe()})")
    return held


def _check_version(path: Path, old: dict, record: dict) -> None:
    """Refuse to resume frames another version of the format's importer wrote (``import.json``
    files without ``importer_version`` are version 1): its output for the same source differs, so
    the folder would mix two kinds of frames. Names both versions, what changed, what to do."""
    was, now = old.get("importer_version", 1), record["importer_version"]
    if old.get("format") != record["format"] or was == now:
        return  # another format is refused by the source check, with its own message
    from datasets.registry import get_format

    changes = get_format(record["format"]).changes
    what = "; ".join(changes[max(0, int(was) - 1) : int(now) - 1]) if isinstance(was, int) else ""
    raise FrameError(
        f"{path}: these frames were written by version {was} of the {record['format']} importer, this is "
        f"version {now}" + (f" ({what})" if what else "") + "; their ground truth, mask or camera differ, "
        f"so they are not resumed: import into another --out, or delete {path.parent} to re-import"
    )


def _finished_as(out: Path, index: int, fmt: str, src: SourceFrame) -> bool:
    """True when frame ``index`` of ``out`` is finished and is ``src`` (its ``spec.json`` says so);
    a finished folder holding anything else is a :class:`FrameError`, never counted as done."""
    folder = frame_dir(out, index)
    if not is_finished_frame(folder):
        return False
    try:
        source = read_json(folder / "spec.json").get("source")
    except (FrameError, AttributeError):
        source = None
    if not isinstance(source, dict):
        found = "not an imported frame (its spec.json has no source)"
    elif (source.get("format"), source.get("frame_id")) != (fmt, src.source_id):
        found = f"{source.get('format')} frame {source.get('frame_id')!r}"
    else:
        return True
    raise FrameError(
        f"{folder}: expected {fmt} frame {src.source_id!r} (or no folder), found a finished frame, "
        f"{found}; use another --out"
    )


def plan_import(
    fmt: DatasetFormat | str,
    src: str | os.PathLike,
    out_dir: str | os.PathLike,
    split: str | None = None,
    options: dict | None = None,
    limit: int | None = None,
) -> ImportPlan:
    """Scan dataset ``src`` (layout ``fmt``: a format or its registry name) and prepare
    ``out_dir``; writes no frame.

    Frames are numbered in the sorted order of their source ids; ``import.json`` records the
    source (a folder holding another source, or frames another version of this format's importer
    wrote, is refused), stale temporary folders are removed and
    finished frames left out of :attr:`ImportPlan.todo` (resume). ``limit`` selects the first N
    frames (the numbering stays that of the whole split). Raises :class:`LayoutError` naming the
    file on a wrong layout or a missing intrinsics file.
    """
    if isinstance(fmt, str):
        from datasets.registry import get_format

        fmt = get_format(fmt)
    src = Path(src)
    if not src.exists():
        raise layout_error(fmt, src, "source folder not found")
    if fmt.splits:
        split = split or fmt.splits[0]
        if split not in fmt.splits:
            raise ConfigError(f"{fmt.name}: unknown split {split!r}; choose one of {', '.join(fmt.splits)}")
    elif split:
        raise ConfigError(f"--split {split}: {fmt.name} has no splits (leave --split out)")
    if limit is not None and (isinstance(limit, bool) or not isinstance(limit, int) or limit < 1):
        raise ConfigError(f"--limit {limit}: expected a whole number >= 1 (leave it out for every frame)")
    read = _OptionsRead(options or {})
    if fmt.options is not None:
        check_options(fmt.name, read, fmt.options)
    frames = fmt.scan(src, split, read)
    unread = sorted(set(read) - read.keys_read)
    if unread:
        flags = ", ".join(
            "--intrinsics"
            if k == "intrinsics"
            else f"--option {k}={str(read[k]).lower() if isinstance(read[k], bool) else read[k]}"
            for k in unread
        )
        raise ConfigError(
            f"{flags}: {fmt.name} does not read {'this option' if len(unread) == 1 else 'these options'} "
            f"(docs/datasets.md lists each format's options); nothing was imported"
        )
    if not frames:
        raise layout_error(fmt, src, f"no frame found for split {split!r}" if split else "no frame found")
    frames = sorted(frames, key=lambda f: f.source_id)
    ids = [f.source_id for f in frames]
    if len(set(ids)) != len(ids):
        dup = next(i for i in ids if ids.count(i) > 1)
        raise layout_error(fmt, src, f"two frames share the source id {dup!r}")
    for f in frames:
        f.meta.setdefault("split", split)
    out = Path(out_dir)
    ensure_dir(out)
    record = {
        "format": fmt.name,
        "split": split,
        "source": str(src.resolve()),
        "source_fingerprint": source_fingerprint(frames, src),
        "n_frames": len(frames),
        "importer_version": fmt.version,
        "frame_ids": ids,
    }
    # Check and record the source under the folder-wide mutex, so that two imports starting at once
    # into one folder never both find it empty and write their own import.json over the other's.
    with folder_mutex(out):
        _check_resume(out, record)
        if not (out / "import.json").is_file() or read_json(out / "import.json") != record:
            write_json(out / "import.json", record)
    for stale in out.glob(".*.tmp-*"):  # a frame folder a killed run left (a live one's is its own)
        pid = stale.name.rsplit("-", 1)[-1]
        if stale.is_dir() and pid.isdigit() and not pid_alive(int(pid)):
            shutil.rmtree(stale, ignore_errors=True)
    selected = frames[:limit] if limit else frames
    todo = [(i, f) for i, f in enumerate(selected) if not _finished_as(out, i, fmt.name, f)]
    return ImportPlan(fmt.name, out, str(src.resolve()), len(frames), todo, len(selected) - len(todo))
