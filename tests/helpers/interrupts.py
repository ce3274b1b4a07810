"""Signals sent at an exact point of a write, for the tests of ``frameio.stop.deferred_signals``."""

from __future__ import annotations

import contextlib
import os
import signal
import time
from collections.abc import Iterator


@contextlib.contextmanager
def sigint_after_rename(monkeypatch, nth: int = 1) -> Iterator[list[str]]:
    """Inside the block, the ``nth`` frame folder renamed into place (``frameio.atomic``'s
    ``os.rename``) is followed at once by a SIGINT to this process, handled by Python's own handler
    (``KeyboardInterrupt``) whatever handler the session had; the one before is put back after.
    Yields the renamed targets. Without a deferral the interrupt lands between the rename and
    whatever the writer does next."""
    rename, renamed = os.rename, []

    def rename_then_interrupt(src, dst):
        rename(src, dst)
        renamed.append(str(dst))
        if len(renamed) == nth:
            os.kill(os.getpid(), signal.SIGINT)
            time.sleep(0.05)  # Python runs the handler between bytecodes: here, if nothing holds it

    monkeypatch.setattr("frameio.atomic.os.rename", rename_then_interrupt)
    previous = signal.signal(signal.SIGINT, signal.default_int_handler)
    try:
        yield renamed
    finally:
        signal.signal(signal.SIGINT, previous)
