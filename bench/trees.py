"""The trees a before/after benchmark compares: this checkout and, optionally, another one."""

from __future__ import annotations

from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
"""This checkout (the "after" tree)."""


def compared_trees(before_tree: Path | None, needs: str) -> dict[str, Path]:
    """``{"after": ROOT}``, or ``{"before": <before_tree resolved>, "after": ROOT}`` in that order
    (the order the trees alternate in). ``needs``: a file the before tree must have, relative to
    it (e.g. ``"dtof/cli.py"``); a checkout without it stops the benchmark with a message naming
    ``--before-tree``."""
    if before_tree is None:
        return {"after": ROOT}
    before = Path(before_tree).resolve()
    if not (before / needs).is_file():
        raise SystemExit(f"--before-tree {before_tree}: no {needs} there")
    return {"before": before, "after": ROOT}
