"""What Blender prints on standard output, filtered around a call (no bpy here).

Blender and Cycles report with C stdio on file descriptor 1, which Python's ``sys.stdout`` does not
see; :func:`filtered_stdout` points the descriptor at a temporary file for the block and passes on
the lines a filter keeps. Used for the studio's own scratch work, whose chatter is noise for a
user of ``dtof render``: the texture bake's "Baking map saved to internal image" notice, the sky
panorama's "Saved: ..." line, the frame renders' progress lines unless ``--verbose``.
"""

from __future__ import annotations

import contextlib
import ctypes
import os
import sys
import tempfile
from collections.abc import Callable, Iterator


def flush_c_stdout() -> None:
    """fflush(NULL): Blender writes its reports with C stdio, buffered when stdout is a pipe."""
    with contextlib.suppress(OSError, AttributeError, TypeError):
        ctypes.CDLL(None).fflush(None)


@contextlib.contextmanager
def filtered_stdout(keep: Callable[[str], bool]) -> Iterator[None]:
    """Inside the block, what is written to file descriptor 1 (C code and Python alike) is held
    back; afterwards the lines for which ``keep(line)`` is true are written to stdout, in order.
    A process without a usable descriptor 1 runs the block as is."""
    try:
        sys.stdout.flush()
        saved = os.dup(1)
    except (OSError, ValueError, AttributeError):
        saved = None
    if saved is None:
        yield
        return
    with tempfile.TemporaryFile() as captured:
        os.dup2(captured.fileno(), 1)
        try:
            yield
        finally:
            with contextlib.suppress(OSError, ValueError):
                sys.stdout.flush()
            flush_c_stdout()
            os.dup2(saved, 1)
            os.close(saved)
            captured.seek(0)
            text = captured.read().decode("utf-8", errors="replace")
            rest = "".join(line for line in text.splitlines(keepends=True) if keep(line))
            if rest:
                sys.stdout.write(rest)
                sys.stdout.flush()


def silenced_stdout() -> contextlib.AbstractContextManager:
    """:func:`filtered_stdout` that keeps nothing."""
    return filtered_stdout(lambda line: False)
