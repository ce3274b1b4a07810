"""Independent blocks of zones on the process's CPU threads.

The sensor model works on ``(zones, bins)`` arrays in blocks that bound its memory (the ray-mode
signal binning, the target estimation). The blocks do not depend on one another and write nothing
shared, and numpy's array operations release the GIL, so they run on threads with results equal
bit for bit to a loop over them (each block's arithmetic is the same; only the order in which
blocks finish changes). A VLP-16 turn (28,800 beams) spends about 0.6 s of its 1.6 s in such
blocks on one core.

Random draws never go through here: a ``numpy.random.Generator`` gives one stream, in order.
"""

from __future__ import annotations

import os
from collections.abc import Callable, Iterable
from concurrent.futures import ThreadPoolExecutor
from typing import TypeVar

T = TypeVar("T")
R = TypeVar("R")


def cpu_threads() -> int:
    """Threads this process should use, >= 1: ``OMP_NUM_THREADS`` where it is set (a ``--workers``
    worker gets its share of the cores there: ``farm.engine.run_task``), else the cores it may run on."""
    value = os.environ.get("OMP_NUM_THREADS", "").strip()
    if value.isdigit() and int(value) > 0:
        return int(value)
    try:
        return max(1, len(os.sched_getaffinity(0)))
    except AttributeError:  # not on Linux
        return max(1, os.cpu_count() or 1)


def map_blocks(fn: Callable[[T], R], blocks: Iterable[T], threads: int | None = None) -> list[R]:
    """``[fn(b) for b in blocks]``, on up to ``threads`` threads (None: :func:`cpu_threads`); the
    results in the order of ``blocks``. ``fn`` must not share state between blocks. The first
    exception raised by a block is raised here once the running blocks have ended."""
    blocks = list(blocks)
    n = min(cpu_threads() if threads is None else int(threads), len(blocks))
    if n <= 1:
        return [fn(b) for b in blocks]
    with ThreadPoolExecutor(max_workers=n, thread_name_prefix="dtof-blocks") as pool:
        return list(pool.map(fn, blocks))


__all__ = ["cpu_threads", "map_blocks"]
