"""Cooperative claiming of work items (frames) by several processes sharing one output folder.

A process that is about to produce an output first creates its lock file: its owner record is
written to a private file, which is then hard-linked to the lock name (``link`` fails when the name
exists, so, like ``O_CREAT | O_EXCL``, exactly one creator wins, and a lock is never seen empty).
The lock holds the owner's pid, host and process start time as JSON. Another process that finds
the lock skips the item and says who holds it. A lock whose owner is gone (same host, pid not
running, or the pid now belongs to a process started later) is stale: it is reclaimed under a
folder-wide ``flock`` mutex, so two reclaimers never both remove and re-create it. The lock is
removed when the item is finished or discarded.

Lock files are hidden (``.NNNNNN.lock`` beside the frame folders, ``dtof/.<preset>.lock`` inside a
frame), so :func:`frameio.list_frames` and the frame loaders never see them.
"""

from __future__ import annotations

import contextlib
import dataclasses
import fcntl
import json
import os
import socket
import time
from pathlib import Path

from frameio.errors import output_errors
from frameio.layout import SENSOR_DIR, frame_name

MUTEX = ".claims.lock"
"""Folder-wide ``flock`` file serialising stale-lock reclaims."""

UNREADABLE_GRACE_S = 10.0
"""A lock file without readable content is taken to be mid-write for this long, then stale."""


def _start_time(pid: int) -> int | None:
    """The process's start time in clock ticks since boot (Linux ``/proc``), None if unknown."""
    try:
        stat = Path(f"/proc/{pid}/stat").read_text()
    except OSError:
        return None
    # The command name (field 2) may hold spaces and parentheses: split after its closing ')'.
    fields = stat[stat.rindex(")") + 2 :].split()
    return int(fields[19])  # field 22 of stat(5): starttime


def pid_alive(pid: int) -> bool:
    """Whether a process ``pid`` runs on this host (also one owned by another user)."""
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:  # exists, owned by another user
        return True
    return True


@dataclasses.dataclass(frozen=True)
class Owner:
    """Who holds a lock."""

    pid: int
    host: str
    start_time: int | None
    """``/proc/<pid>/stat`` starttime (clock ticks since boot), or None off Linux."""
    since: float
    """Unix time the lock was taken."""

    def alive(self) -> bool:
        """False only when the owner is provably gone (same host; pid dead or reused)."""
        if self.pid == -1:
            return time.time() - self.since < UNREADABLE_GRACE_S
        if self.host != socket.gethostname():
            return True  # another machine sharing the folder: cannot tell, assume it works
        if not pid_alive(self.pid):
            return False
        now = _start_time(self.pid)
        return self.start_time is None or now is None or now == self.start_time

    def describe(self) -> str:
        since = time.strftime("%H:%M:%S", time.localtime(self.since))
        return f"pid {self.pid} on {self.host} (since {since})"


def _me() -> dict:
    return {
        "pid": os.getpid(),
        "host": socket.gethostname(),
        "start_time": _start_time(os.getpid()),
        "since": time.time(),
    }


def read_owner(lock: str | os.PathLike) -> Owner | None:
    """The owner recorded in a lock file; None when the file is gone. A lock whose content is
    unreadable (being written right now, or its writer died between create and write) is owned by
    pid -1, alive for :data:`UNREADABLE_GRACE_S` after its modification time."""
    try:
        data = json.loads(Path(lock).read_text(encoding="utf-8"))
        return Owner(int(data["pid"]), str(data["host"]), data.get("start_time"), float(data["since"]))
    except FileNotFoundError:
        return None
    except (OSError, ValueError, KeyError, TypeError):
        try:
            mtime = Path(lock).stat().st_mtime
        except OSError:
            return None
        return Owner(-1, socket.gethostname(), None, mtime)


def _create(lock: Path) -> bool:
    """Create ``lock`` with our owner record, atomically: the record is written to a private file
    first (``O_EXCL``), then hard-linked to the lock name, which fails if the lock exists. So a lock
    never exists without its content, even when its writer is killed mid-way."""
    tmp = lock.with_name(f"{lock.name}.tmp-{os.getpid()}")
    try:
        with output_errors(lock, "cannot create lock file"):
            fd = os.open(tmp, os.O_CREAT | os.O_EXCL | os.O_WRONLY, 0o644)
            try:
                os.write(fd, json.dumps(_me()).encode("utf-8"))
            finally:
                os.close(fd)
            try:
                os.link(tmp, lock)
            except FileExistsError:
                return False
            return True
    finally:
        with contextlib.suppress(OSError):  # absent, or a read-only folder that refused it anyway
            tmp.unlink()


@contextlib.contextmanager
def folder_mutex(folder: str | os.PathLike):
    """Hold ``<folder>/.claims.lock`` exclusively (``flock``; blocks while another process holds
    it): stale-lock reclaims, and dataset-level records that a check-then-write must not race
    (``dtof import``'s ``import.json``), are serialised by it."""
    folder = Path(folder)
    with output_errors(folder / MUTEX, "cannot create lock file"):
        fd = os.open(folder / MUTEX, os.O_CREAT | os.O_RDWR, 0o644)
    try:
        fcntl.flock(fd, fcntl.LOCK_EX)
        yield
    finally:
        os.close(fd)  # closing releases the flock


@dataclasses.dataclass
class Claim:
    """The result of :func:`claim`: ``held`` (ours, release when done) or the other ``owner``."""

    lock: Path
    held: bool
    owner: Owner | None = None
    """The live owner when not held."""
    reclaimed_from: Owner | None = None
    """The dead owner whose stale lock was taken over, if any."""

    def release(self) -> None:
        """Remove the lock if it is still ours (idempotent)."""
        if not self.held:
            return
        owner = read_owner(self.lock)
        if owner is not None and owner.pid == os.getpid():
            with contextlib.suppress(FileNotFoundError):
                self.lock.unlink()
        self.held = False

    def __enter__(self) -> Claim:
        return self

    def __exit__(self, *exc) -> None:
        self.release()


def claim(lock: str | os.PathLike) -> Claim:
    """Try to take ``lock`` (a file path); a stale lock of a dead owner is reclaimed.

    Never blocks on a live owner: returns ``Claim(held=False, owner=...)`` at once.
    """
    from frameio.atomic import ensure_dir

    lock = Path(lock)
    ensure_dir(lock.parent, "folder")
    for tmp in lock.parent.glob(f"{lock.name}.tmp-*"):  # a creator killed between write and link
        pid = tmp.name.rsplit("-", 1)[-1]
        if pid.isdigit() and not pid_alive(int(pid)):
            with contextlib.suppress(OSError):
                tmp.unlink()
    if _create(lock):
        return Claim(lock, True)
    owner = read_owner(lock)
    if owner is not None and owner.alive():
        return Claim(lock, False, owner)
    with folder_mutex(lock.parent):
        owner = read_owner(lock)  # re-read under the mutex: another reclaimer may have been first
        if owner is not None and owner.alive():
            return Claim(lock, False, owner)
        if owner is not None:
            with contextlib.suppress(FileNotFoundError):
                lock.unlink()
        if _create(lock):
            return Claim(lock, True, reclaimed_from=owner)
    return Claim(lock, False, read_owner(lock))


def frame_lock_path(dataset_dir: str | os.PathLike, index: int) -> Path:
    """``<dataset>/.NNNNNN.lock``: held while frame ``index`` is being rendered or imported."""
    return Path(dataset_dir) / f".{frame_name(index)}.lock"


def sensor_lock_path(frame_dir: str | os.PathLike, preset: str) -> Path:
    """``<frame>/dtof/.<preset>.lock``: held while a sensor simulates this frame."""
    return Path(frame_dir) / SENSOR_DIR / f".{preset}.lock"


def claim_frame(dataset_dir: str | os.PathLike, index: int) -> Claim:
    """:func:`claim` of :func:`frame_lock_path`."""
    return claim(frame_lock_path(dataset_dir, index))
