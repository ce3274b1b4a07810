"""Entry point for batch rendering inside Blender or with pip ``bpy``.

    blender -b -P studio/render.py -- --recipe scenes/indoor_room.toml --count 10 --seed 0 --out renders/NAME
    python studio/render.py --recipe scenes/indoor_room.toml --count 10 --seed 0 --out renders/NAME

Arguments after ``--`` are used when present (Blender's own options come before it); they are
``dtof render``'s (the flags of :mod:`studio.options`, which needs only the standard library),
without the engine flags: this script renders in one process (``dtof render --workers N`` or
``--engine ray`` runs several of it through ``farm``).
Exit status: 0 all frames ok, 1 some failed, 2 a user mistake (one line naming it), 128 + signal
when interrupted (the frame in flight is discarded; rerun to resume).
"""

from __future__ import annotations

import sys
from pathlib import Path

# Blender's bundled Python does not know this repository: make `import scenes, studio` work. And
# `python studio/render.py` puts this script's folder first on sys.path, where the subpackage
# `studio/mitsuba` would shadow the real `mitsuba` module: take that folder off.
_HERE = Path(__file__).resolve().parent
sys.path[:] = [p for p in sys.path if Path(p or ".").resolve() != _HERE]
_ROOT = str(_HERE.parent)
if _ROOT not in sys.path:
    sys.path.insert(0, _ROOT)


def script_argv(argv: list[str]) -> list[str]:
    """The script's own arguments: everything after the first ``--``, else everything after argv[0]."""
    return argv[argv.index("--") + 1 :] if "--" in argv else argv[1:]


def main(argv: list[str] | None = None) -> int:
    from frameio.command import OneLineParser, run_guarded
    from studio import options

    parser = OneLineParser(prog="studio/render.py", description=__doc__.split("\n\n")[0])
    options.add_arguments(parser)
    args = parser.parse_args(script_argv(sys.argv if argv is None else argv))
    return run_guarded("dtof render", lambda: options.run(args))  # the one error path of `dtof render`


if __name__ == "__main__":
    # Inside `blender -b -P`, sys.exit ends Blender with this status too.
    sys.exit(main())
