"""Atomic writes: every file appears under its final name only once it is complete.

A writer creates a hidden temporary file beside the target (``.NAME.tmp-XXXX.SUFFIX``, the real
suffix kept so that tools choosing a format by extension work), writes and fsyncs it, then renames
it over the target with :func:`os.replace`. On any failure (including ``KeyboardInterrupt`` and a
full disk) the temporary file is removed and the previous content of the target, if any, is left
untouched. A write that fails because the output cannot be written (disk full, read-only
file system, no permission) raises :class:`~frameio.errors.OutputError` naming the target.
"""

from __future__ import annotations

import contextlib
import errno
import io
import json
import os
import shutil
import tempfile
from collections.abc import Callable, Iterable, Iterator
from concurrent.futures import ThreadPoolExecutor, wait
from pathlib import Path

import numpy as np

from frameio.errors import ConfigError, FrameError, OutputError, output_error, output_errors
from frameio.layout import frame_dir, stale_temp_dirs, temp_frame_dir
from frameio.stop import deferred_signals


def atomic_write(path: str | os.PathLike, write: Callable[[str], None], suffix: str = "") -> Path:
    """Call ``write(tmp_path)`` and rename the result to ``path``; remove the temp file on failure."""
    path = Path(path)
    with output_errors(path):
        path.parent.mkdir(parents=True, exist_ok=True)
        fd, tmp = tempfile.mkstemp(prefix=f".{path.stem}.tmp-", suffix=suffix or path.suffix, dir=path.parent)
    os.close(fd)
    try:
        write(tmp)
        os.chmod(tmp, 0o644)  # mkstemp creates 0600; a finished file is as readable as any other
        os.replace(tmp, path)
    except BaseException as exc:
        if os.path.exists(tmp):
            os.unlink(tmp)
        translated = output_error(exc, path) if isinstance(exc, OSError) else exc
        if translated is not exc:
            raise translated from None
        raise
    return path


def atomic_write_bytes(path: str | os.PathLike, data: bytes) -> Path:
    """Write ``data`` to ``path`` atomically (fsynced before the rename)."""

    def write(tmp: str) -> None:
        with open(tmp, "wb") as f:
            f.write(data)
            f.flush()
            os.fsync(f.fileno())

    return atomic_write(path, write)


def atomic_write_encoded(path: str | os.PathLike, encode: Callable[[np.ndarray], bytes], array) -> Path:
    """Write ``encode(array)`` to ``path`` atomically (:func:`atomic_write_bytes`); the encoder's
    ``ValueError`` (an array the format cannot store) is raised again with ``path`` in front."""
    try:
        data = encode(array)
    except ValueError as exc:
        raise ValueError(f"{path}: {exc}") from None
    return atomic_write_bytes(path, data)


def atomic_write_text(path: str | os.PathLike, text: str) -> Path:
    """Write UTF-8 ``text`` to ``path`` atomically."""
    return atomic_write_bytes(path, text.encode("utf-8"))


def _json_default(value):
    if isinstance(value, np.ndarray):
        return value.tolist()
    if isinstance(value, np.generic):
        return value.item()
    if isinstance(value, Path):
        return str(value)
    raise TypeError(f"{type(value).__name__} is not JSON serialisable")


def write_json(path: str | os.PathLike, obj, sort_keys: bool = False) -> Path:
    """Write ``obj`` as indented JSON atomically (numpy arrays and scalars become lists/numbers)."""
    text = json.dumps(obj, indent=2, sort_keys=sort_keys, default=_json_default) + "\n"
    return atomic_write_text(path, text)


def decode_json(data: bytes | str, source: str | os.PathLike = "JSON") -> dict:
    """A JSON object from bytes or text; errors name ``source`` (the file the bytes came from)."""
    try:
        value = json.loads(data)
    except (json.JSONDecodeError, UnicodeDecodeError) as exc:
        raise FrameError(f"{source}: not valid JSON ({exc})") from None
    if not isinstance(value, dict):
        raise FrameError(f"{source}: expected a JSON object, got {type(value).__name__}")
    return value


def read_json(path: str | os.PathLike) -> dict:
    """Read a JSON object; errors name the file."""
    path = Path(path)
    try:
        data = path.read_bytes()
    except FileNotFoundError:
        raise FrameError(f"{path}: file not found") from None
    return decode_json(data, path)


def save_npz(path: str | os.PathLike, **arrays) -> Path:
    """``numpy.savez_compressed`` to ``path`` atomically (the name must end in ``.npz``)."""
    path = Path(path)
    if path.suffix != ".npz":
        raise ConfigError(f"{path}: an npz file name must end in .npz")

    # Compressed in memory first: numpy's ZipFile must never outlive a file that an interrupt closed
    # under it (its __del__ then complains about a closed file at exit).
    buf = io.BytesIO()
    np.savez_compressed(buf, **arrays)
    return atomic_write_bytes(path, buf.getvalue())


def save_npy(path: str | os.PathLike, array: np.ndarray) -> Path:
    """``numpy.save`` to ``path`` atomically (no pickles)."""
    buf = io.BytesIO()
    np.save(buf, np.asarray(array), allow_pickle=False)
    return atomic_write_bytes(path, buf.getvalue())


def decode_npz(buf: bytes, source: str | os.PathLike = "npz") -> dict[str, np.ndarray]:
    """All arrays of ``.npz`` bytes (never unpickling: object arrays are refused); errors name ``source``."""
    try:
        with np.load(io.BytesIO(buf), allow_pickle=False) as z:
            return {k: z[k] for k in z.files}
    except Exception as exc:  # zipfile.BadZipFile, ValueError (pickled object arrays), OSError
        raise FrameError(f"{source}: not a readable .npz file ({exc})") from None


def load_npz(path: str | os.PathLike) -> dict[str, np.ndarray]:
    """All arrays of an ``.npz`` file (see :func:`decode_npz`); errors name the file."""
    path = Path(path)
    if not path.is_file():
        raise FrameError(f"{path}: file not found")
    return decode_npz(path.read_bytes(), path)


def load_npy(path: str | os.PathLike) -> np.ndarray:
    """An ``.npy`` array without unpickling; errors name the file."""
    path = Path(path)
    if not path.is_file():
        raise FrameError(f"{path}: file not found")
    try:
        return np.load(path, allow_pickle=False)
    except Exception as exc:
        raise FrameError(f"{path}: not a readable .npy file ({exc})") from None


def run_writes(writes: Iterable[Callable[[], object]], workers: int = 2) -> None:
    """Run independent writes (calls without arguments, e.g. ``functools.partial(write_exr, path,
    array)``) on up to ``workers`` threads: zlib, numpy and file I/O release the GIL, so the five
    EXR maps and three PNGs of a 640x480 frame take ~0.20 instead of ~0.34 s on 2 cores.

    Returns once every write has ended, also when one fails or the caller is interrupted: no write
    outlives the call (so a discarded frame folder is not recreated behind its removal). Then
    raises the first failure in the order given; the others' files are complete or absent (each
    writer is atomic)."""
    writes = list(writes)
    if workers <= 1 or len(writes) <= 1:
        for write in writes:
            write()
        return
    pool = ThreadPoolExecutor(max_workers=min(workers, len(writes)), thread_name_prefix="frameio-write")
    futures = []
    try:
        for write in writes:
            futures.append(pool.submit(write))
    finally:
        try:
            _wait_all(futures)
        finally:
            pool.shutdown(wait=True)  # the writers are done: only idle threads are left to end
    for future in futures:
        future.result()


def _wait_all(futures: list) -> None:
    """Wait until every future is done, through interrupts (a signal handler's exception,
    ``KeyboardInterrupt``), and re-raise the first interrupt then. (Waiting on the futures, not
    joining the threads: a ``Thread.join`` interrupted in Python 3.11 marks a running thread as
    ended, bpo-45274, so a second join would return early.)"""
    interrupted = None
    while True:
        try:
            wait(futures)
            break
        except BaseException as exc:  # noqa: BLE001 - re-raised below, once the writers ended
            interrupted = interrupted or exc
    if interrupted is not None:
        raise interrupted


def append_line(path: str | os.PathLike, line: str) -> None:
    """Append one line to a log-like file with a single ``O_APPEND`` write.

    POSIX appends of one ``write`` are not interleaved with other appenders, so several processes
    can share a manifest. The line must not contain a newline; one is added.
    """
    if "\n" in line:  # our own records (manifests, logs): a bug, not user input
        raise ValueError("append_line takes a single line")
    data = (line + "\n").encode("utf-8")
    with output_errors(path, "cannot append"):
        fd = os.open(path, os.O_WRONLY | os.O_APPEND | os.O_CREAT, 0o644)
        try:
            if os.write(fd, data) != len(data):  # a short append: the disk filled up mid-line
                raise OSError(errno.ENOSPC, os.strerror(errno.ENOSPC), str(path))
        finally:
            os.close(fd)


def probe_writable(folder: str | os.PathLike, nbytes: int = 65536) -> None:
    """Write, fsync and remove ``nbytes`` in ``folder``; :class:`~frameio.errors.OutputError` naming
    the folder when it cannot take them (disk full, quota, read-only, no permission)."""
    folder = Path(folder)
    with output_errors(folder):
        fd, tmp = tempfile.mkstemp(prefix=".probe-", dir=folder)
    try:
        with output_errors(folder), os.fdopen(fd, "wb") as f:
            f.write(b"\0" * nbytes)
            f.flush()
            os.fsync(f.fileno())
    finally:
        with contextlib.suppress(OSError):
            os.unlink(tmp)


def ensure_dir(path: str | os.PathLike, what: str = "output folder") -> Path:
    """``mkdir -p path``; :class:`~frameio.errors.OutputError` naming ``what`` and the path when a
    file is in the way or the file system refuses (read-only, no permission, full)."""
    path = Path(path)
    if path.exists() and not path.is_dir():
        raise OutputError(f"{what} {path}: is a file, expected a folder (or a path that does not exist)")
    with output_errors(path, f"cannot create the {what}"):
        path.mkdir(parents=True, exist_ok=True)
    return path


def remove_stale_temps(folder: str | os.PathLike, stem_glob: str) -> list[Path]:
    """Remove the temporary files :func:`atomic_write` leaves when its process is killed outright
    (``.<stem>.tmp-*``; ``stem_glob`` may hold glob characters). Call it only where no other live
    writer can be writing these names (e.g. while holding the item's claim). Returns what was removed."""
    removed = []
    for tmp in Path(folder).glob(f".{stem_glob}.tmp-*"):
        if tmp.is_file():
            with contextlib.suppress(FileNotFoundError):
                tmp.unlink()
                removed.append(tmp)
    return removed


IF_FINISHED = ("error", "keep", "replace")
"""What :func:`commit_frame_dir` does when the finished frame folder already exists."""


def remove_stale_frame_dirs(dataset_dir: str | os.PathLike, index: int) -> list[Path]:
    """Remove the temporary folders of frame ``index`` (``.NNNNNN.tmp-<pid>``) that runs killed
    outright left behind. Call it only while no live writer can be assembling this frame (e.g.
    while holding its claim, :func:`frameio.claim_frame`). Returns what was removed."""
    stale = stale_temp_dirs(dataset_dir, index)
    for folder in stale:
        shutil.rmtree(folder, ignore_errors=True)
    return stale


@contextlib.contextmanager
def commit_frame_dir(
    dataset_dir: str | os.PathLike,
    index: int,
    if_finished: str = "error",
    on_commit: Callable[[], None] | None = None,
) -> Iterator[Path]:
    """Assemble frame ``index`` of ``dataset_dir`` in a hidden temporary folder and rename it whole.

    ``with commit_frame_dir(out, 7) as tmp:`` yields ``out/.000007.tmp-<pid>`` (created empty; the
    temporary folders of earlier, killed writers of this frame are removed first, so hold the
    frame's claim when other processes may write it). When the block ends normally the folder is
    renamed to ``out/000007``, so a folder under a frame name is always complete (``docs/format.md``);
    when it raises (an error, ``KeyboardInterrupt``, a graceful stop), the temporary folder is
    removed and the exception goes on, leaving any finished frame of that name untouched.

    ``if_finished``: what to do when ``out/000007`` exists at the rename: ``"error"`` (raise
    :class:`FrameError`, keeping both), ``"keep"`` (another writer finished first: drop ours) or
    ``"replace"`` (remove the old folder, then rename). A folder that cannot be created raises
    :class:`OutputError` naming it.

    ``on_commit``: called right after our rename (not when ``"keep"`` dropped ours), typically to
    append the frame's manifest line. The rename and the call run under
    :func:`frameio.stop.deferred_signals`, so a Ctrl-C or SIGTERM lands before the rename (the frame
    is discarded) or after the call (the frame is finished and recorded), never between them.
    """
    if if_finished not in IF_FINISHED:
        raise ValueError(f"if_finished={if_finished!r}: expected one of {IF_FINISHED}")  # our call, not input
    final = frame_dir(dataset_dir, index)
    remove_stale_frame_dirs(dataset_dir, index)
    tmp = temp_frame_dir(dataset_dir, index)
    try:
        # Inside the try: an interrupt right after the mkdir still removes the folder.
        try:
            tmp.mkdir(parents=True)
        except OSError as exc:
            raise output_error(exc, tmp, "cannot create the frame folder") from None
        yield tmp
        with deferred_signals():
            if final.exists():
                if if_finished == "keep":
                    shutil.rmtree(tmp)
                    return
                if if_finished == "error":
                    raise FrameError(f"{final}: a finished frame folder is already there (not replaced)")
                shutil.rmtree(final)
            try:
                os.rename(tmp, final)
            except OSError as exc:
                raise output_error(exc, final, "cannot commit the frame folder") from None
            if on_commit is not None:
                on_commit()
    except BaseException:
        shutil.rmtree(tmp, ignore_errors=True)
        raise
