"""The user-error types of dtof-studio, defined once (stdlib only, importable from every package).

``dtof``'s dispatcher turns any :class:`UserError` into one line ``dtof <cmd>: error: <message>`` and
exit status 2; every other exception is an internal error and keeps its traceback. Library code
raises a subclass for mistakes the user can fix (a missing or malformed file, an unknown name, an
out-of-range value, a checkpoint for another model, an output folder that cannot be written), with a
message that names the file, key or value at fault and what was expected.

- :class:`FrameError`: bad or missing input data (frame folders, JSON, images, shards).
- :class:`ConfigError`: an unknown name or an out-of-range setting (flags, config keys).
- :class:`OutputError`: an output cannot be written (disk full, read-only folder, no permission).
- Elsewhere: ``scenes.schema.RecipeError``, ``sensors.preset.PresetError``,
  ``trainer.checkpoint.CheckpointError`` (a :class:`FrameError`), all subclasses of :class:`UserError`.
"""

from __future__ import annotations

import contextlib
import errno
import os
import re


class UserError(ValueError):
    """A mistake in what the user gave (files, names, values); the message names the culprit.

    A ``ValueError`` so that code written before this class (``except ValueError``) still catches it.
    Raised inside a torch ``DataLoader`` worker, it reaches the main process re-created from
    torch's "Caught X in DataLoader worker process N. Original Traceback ..." text; the constructor
    keeps only the original message, so the user still reads one line.
    """

    def __init__(self, *args):
        if args and isinstance(args[0], str):
            args = (unwrap_worker_message(args[0]), *args[1:])
        super().__init__(*args)


class FrameError(UserError):
    """Bad or missing input data. The message names the file, key or value at fault."""


class ConfigError(UserError):
    """A setting (command-line flag, config key, registry name) has a value that is not allowed;
    the message names the setting, the value and what is allowed."""


class OutputError(UserError, OSError):
    """An output file or folder cannot be written: disk full, read-only file system, no permission.

    Raised before anything under its final name is touched, so finished outputs stay intact. Also an
    ``OSError`` (with the original ``errno``), for code that catches those.
    """


_WORKER_TEXT = re.compile(
    r"^Caught (\w+) in DataLoader worker process \d+\.\nOriginal Traceback \(most recent call last\):\n"
)


def unwrap_worker_message(text: str) -> str:
    """The original message of an exception text that torch's ``ExceptionWrapper`` built in a
    DataLoader worker (the traceback, then ``module.Name: message``); any other text unchanged."""
    m = _WORKER_TEXT.match(text)
    if not m:
        return text
    lines = text[m.end() :].splitlines()
    last_frame = max((i for i, line in enumerate(lines) if line.startswith(" ")), default=-1)
    name, sep, message = "\n".join(lines[last_frame + 1 :]).partition(": ")
    return message if sep and name.rsplit(".", 1)[-1] == m.group(1) else text


OUTPUT_ERRNOS = {
    errno.ENOSPC: "no space left on the device",
    errno.EDQUOT: "disk quota exceeded",
    errno.EROFS: "read-only file system",
    errno.EACCES: "permission denied",
    errno.EPERM: "operation not permitted",
    errno.ENOTDIR: "a part of the path is a file, not a folder",
    errno.EEXIST: "a file is in the way of a folder",
    errno.EISDIR: "it is a folder",
}
"""errno -> what it means for an output write (everything else stays an internal ``OSError``)."""


def output_error(exc: OSError, path: str | os.PathLike, what: str = "cannot write") -> OutputError | OSError:
    """An :class:`OutputError` naming ``path`` for the errnos of :data:`OUTPUT_ERRNOS`, else ``exc``."""
    if isinstance(exc, OutputError) or exc.errno not in OUTPUT_ERRNOS:
        return exc
    err = OutputError(f"{path}: {what} ({OUTPUT_ERRNOS[exc.errno]}); finished outputs are left as they were")
    err.errno = exc.errno
    return err


@contextlib.contextmanager
def output_errors(path: str | os.PathLike, what: str = "cannot write"):
    """Inside the block, an ``OSError`` that :func:`output_error` translates is raised as its
    :class:`OutputError` naming ``path`` (without the OS error chained); any other goes on as it is."""
    try:
        yield
    except OSError as exc:
        translated = output_error(exc, path, what)
        if translated is exc:
            raise
        raise translated from None
