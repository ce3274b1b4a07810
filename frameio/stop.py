"""Graceful stop on SIGINT / SIGTERM (Ctrl-C, ``kill``, a cluster's pre-emption): the one place that
installs signal handlers.

:class:`GracefulStop` is a context manager that installs a handler for ``signals`` on entry and
puts the previous handlers back on exit. What a signal does is chosen by ``raise_at``:

- ``1``: every signal raises :class:`Stopped` at once (the work in flight is discarded; a render
  batch). The signal is also recorded, so :meth:`GracefulStop.check` raises again where a C call
  swallowed the exception (Cycles' render operator does).
- ``2``: the first signal is only recorded (:attr:`GracefulStop.signum`); the loop finishes the
  item in flight and stops at the next boundary. The second one raises :class:`Stopped` at once
  (a training step, a Mitsuba frame: they must not be unwound from inside a JIT call).
- ``None``: signals are recorded and otherwise ignored (work that is already safe on disk).

:func:`deferred_signals` holds signals back for a few statements that must not be split (a frame
folder renamed into place and its manifest line written), then lets them act.

:class:`Stopped` is a ``KeyboardInterrupt`` (every ``except KeyboardInterrupt`` clean-up runs) that
carries the signal number; the command line exits with 128 + signal.

Handlers are installed only in the main thread (Python allows them nowhere else); elsewhere the
context manager does nothing and no signal is ever recorded. On exit a handler is taken back only
if it is still ours: one that the code inside installed and left in place stays.
"""

from __future__ import annotations

import contextlib
import signal
import threading
from collections.abc import Iterable, Iterator

SIGNALS = (signal.SIGINT, signal.SIGTERM)
"""The signals a graceful stop handles by default."""


class Stopped(KeyboardInterrupt):
    """SIGINT/SIGTERM arrived; ``signum`` says which (a command's exit status is 128 + signum)."""

    def __init__(self, signum: int, message: str | None = None):
        super().__init__(message if message is not None else f"signal {signum}")
        self.signum = signum

    def __reduce__(self):  # pickles with its signal (e.g. back from a worker process)
        return type(self), (self.signum, str(self))


class GracefulStop:
    """Context manager installing SIGINT/SIGTERM handlers (main thread only) and restoring the
    previous ones on exit.

    ``raise_at``: raise :class:`Stopped` at the first signal (1), at the second (2; the first only
    sets :attr:`signum`) or never (None). ``message``: text of the exception, ``{signum}`` filled
    in (default ``"signal N"``).
    """

    def __init__(
        self,
        raise_at: int | None = 1,
        *,
        signals: Iterable[int] = SIGNALS,
        message: str | None = None,
    ) -> None:
        if raise_at not in (1, 2, None):
            raise ValueError(f"raise_at must be 1, 2 or None, got {raise_at!r}")
        self.raise_at = raise_at
        self.signals = tuple(signals)
        self.message = message
        self.signum: int | None = None
        """The first signal received, or None."""
        self.received = 0
        """How many signals arrived."""
        self._handler = self._handle  # one bound method, so that "is it still ours" is `is`
        self._old: dict = {}

    def _handle(self, signum, _frame) -> None:
        self.received += 1
        if self.signum is None:
            self.signum = signum
        if self.raise_at is not None and self.received >= self.raise_at:
            raise self._stopped(signum)

    def _stopped(self, signum: int) -> Stopped:
        return Stopped(signum, None if self.message is None else self.message.format(signum=signum))

    def __enter__(self) -> GracefulStop:
        if threading.current_thread() is threading.main_thread():
            for s in self.signals:
                self._old[s] = signal.signal(s, self._handler)
        return self

    def __exit__(self, *exc) -> None:
        for s, handler in self._old.items():
            if signal.getsignal(s) is self._handler:
                signal.signal(s, handler)
        self._old = {}

    @property
    def requested(self) -> bool:
        """Whether a signal arrived."""
        return self.signum is not None

    def check(self) -> None:
        """Raise :class:`Stopped` if a signal arrived (where the exception of the handler may have
        been swallowed, e.g. by a C call that catches Python exceptions)."""
        if self.signum is not None:
            raise self._stopped(self.signum)


@contextlib.contextmanager
def deferred_signals(signals: Iterable[int] = SIGNALS) -> Iterator[list[int]]:
    """Hold ``signals`` back for the few statements that must happen together or not at all (a frame
    folder's rename and its manifest line): inside the block a signal is only recorded; on exit the
    previous handlers are put back and each recorded signal is handed to the handler that was in
    place, so it acts (raises :class:`Stopped` or ``KeyboardInterrupt``, kills, is ignored) right
    after the block instead of in its middle. Yields the list of signals recorded so far.

    The recorder is a Python handler, and Python runs every handler in the main thread whichever
    thread the kernel picked (a tqdm monitor, OpenCV or numpy workers), so this holds where blocking
    the main thread's signal mask would not. A signal that arrived before the block but whose
    handler had not run yet acts on entry (``signal.signal`` runs pending handlers first), before
    anything of the block was done. Outside the main thread this does nothing. Keep the block
    short: a Ctrl-C waits for it.
    """
    if threading.current_thread() is not threading.main_thread():
        yield []
        return
    held: list[int] = []
    old: dict[int, object] = {}

    def record(signum, _frame) -> None:
        held.append(signum)

    try:
        for s in signals:
            old[s] = signal.signal(s, record)
        yield held
    finally:
        for s, handler in old.items():
            if signal.getsignal(s) is record:
                signal.signal(s, handler)
        for signum in dict.fromkeys(held):  # each signal once, in the order they came
            handler = old.get(signum)
            if callable(handler):
                handler(signum, None)
            elif handler == signal.SIG_DFL:
                signal.raise_signal(signum)
