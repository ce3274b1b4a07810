"""Output paths built from names in user files (recipes, presets, hand-edited specs) stay inside
their output folder: the joined path is resolved (``..`` and symlinks followed) and checked."""

from __future__ import annotations

import os
from pathlib import Path

from frameio.errors import FrameError


def confined(base: str | os.PathLike, relative: str | os.PathLike, what: str = "output") -> Path:
    """``base / relative``, refused with :class:`FrameError` when it resolves outside ``base``.

    ``what`` names the setting the name came from (e.g. ``"spec.objects[3].name"``), for the message.
    """
    base_path = Path(base)
    target = base_path / relative
    name = os.fspath(relative)
    if _plain_name(name) and not os.path.islink(target):
        return target  # one component, no "..", not a link: it cannot leave base (no resolve needed)
    root = base_path.resolve()
    resolved = target.resolve()
    if Path(relative).is_absolute() or not resolved.is_relative_to(root):
        raise FrameError(
            f"{what} {str(relative)!r}: resolves to {resolved}, outside the output folder {root}"
        )
    return target


def _plain_name(name: str) -> bool:
    """A single path component that names an entry of its folder (not ``.`` or ``..``): resolving
    it against its folder cannot lead anywhere else, unless the entry is a symbolic link. The
    scene export confines a name per object (1,300 on a street frame), where two ``resolve`` calls
    each cost 0.2 ms."""
    return bool(name) and name not in (".", "..") and os.sep not in name and (os.altsep or os.sep) not in name
