"""What every command line of the project shares: the ``dtof`` console script and the entry scripts
the library ships (``studio/render.py``, run by ``blender -b -P``). Standard library only: Blender's
bundled Python imports this.

- :class:`OneLineParser`: argparse usage errors as one line.
- :func:`positive_int`, :func:`non_negative_int`, :func:`frames_type` (:mod:`frameio.selection`),
  :data:`FRAMES_HELP`: argparse types and help shared by the flags.
- :func:`run_guarded`: the one error path of a command: a user mistake
  (:class:`frameio.errors.UserError`) is one line ``<prog>: error: <message>`` and exit status 2,
  an interrupt (Ctrl-C, or SIGTERM, delivered like Ctrl-C) exits 128 + signal.
"""

from __future__ import annotations

import argparse
import signal
import sys
import traceback
from collections.abc import Callable


class OneLineParser(argparse.ArgumentParser):
    """argparse usage errors as one line ``<prog>: error: <message>`` (exit 2), without the usage
    block (``<prog> --help`` shows it)."""

    def error(self, message: str):
        self.exit(2, f"{self.prog}: error: {message} (see {self.prog} --help)\n")


def frames_type(text: str):
    """argparse ``type=``: a :class:`frameio.selection.FrameSelection`; errors are reported by
    argparse with the parser's own message (which names the text)."""
    from frameio.selection import parse_frame_selection

    try:
        return parse_frame_selection(text)
    except ValueError as exc:
        raise argparse.ArgumentTypeError(str(exc)) from None


def _int_at_least(text: str, lo: int) -> int:
    """``text`` as a whole number >= ``lo``; argparse reports the ``ArgumentTypeError`` it raises
    otherwise (naming the text)."""
    try:
        value = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r}: expected a whole number") from None
    if value < lo:
        raise argparse.ArgumentTypeError(f"{text}: must be >= {lo}")
    return value


def positive_int(text: str) -> int:
    """argparse ``type=``: an integer >= 1."""
    return _int_at_least(text, 1)


def non_negative_int(text: str) -> int:
    """argparse ``type=``: an integer >= 0."""
    return _int_at_least(text, 0)


FRAMES_HELP = (
    "frame indices: '0,3,5-9' (5-9 includes 9), 'START:STOP' (STOP excluded), 'START:' (to the end) "
    "or combinations such as '0:4,7'"
)


def _one_line(exc: BaseException) -> str:
    return " ".join(str(exc).split()) or type(exc).__name__


def run_guarded(prog: str, run: Callable[[], int | None], show_traceback: bool = False) -> int:
    """``run()`` through the one error path of a command; returns the exit status: ``run()``'s,
    2 for a :class:`frameio.errors.UserError` (one line ``<prog>: error: <message>`` on stderr;
    ``show_traceback`` adds the traceback), 128 + signal for an interrupt. SIGTERM is delivered like
    Ctrl-C (a ``KeyboardInterrupt`` with ``signum``, so every clean-up runs); SIGINT keeps Python's
    own handler. ``run`` may install handlers of its own inside (``dtof train`` ignores signals once
    its run is checkpointed); only ours is taken back."""
    from frameio.errors import UserError
    from frameio.stop import GracefulStop

    with GracefulStop(signals=(signal.SIGTERM,)):
        try:
            return int(run() or 0)
        except UserError as exc:
            if show_traceback:
                traceback.print_exc()
            print(f"{prog}: error: {_one_line(exc)}", file=sys.stderr)
            return 2
        except KeyboardInterrupt as exc:
            signum = int(getattr(exc, "signum", signal.SIGINT))
            if show_traceback:
                traceback.print_exc()
            print(
                f"{prog}: interrupted by signal {signum}; the work in flight was discarded, finished "
                "outputs are kept: rerun the same command to resume",
                file=sys.stderr,
            )
            return 128 + signum
