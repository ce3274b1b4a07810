"""The recipe schema reference is the code's: ``docs/reference/recipe-schema.md`` equals what
``tools/recipe_schema.py`` generates from ``scenes.recipe.schema_markdown()``."""

from __future__ import annotations

import subprocess
import sys

import pytest
from studio_runs import ROOT

pytestmark = pytest.mark.core


def test_recipe_schema_reference_is_up_to_date():
    sys.path.insert(0, str(ROOT / "tools"))
    try:
        import recipe_schema
    finally:
        sys.path.remove(str(ROOT / "tools"))
    committed = recipe_schema.REFERENCE.read_text(encoding="utf-8")
    assert committed == recipe_schema.reference_text(), "run: python tools/recipe_schema.py"
    for table in ("#### `[recipe]`", "#### `[camera]`", "#### `[assets]`", "(layout street)"):
        assert table in committed


def test_check_mode_says_so_from_any_directory(tmp_path):
    proc = subprocess.run(
        [sys.executable, str(ROOT / "tools" / "recipe_schema.py"), "--check"],
        cwd=tmp_path,
        capture_output=True,
        text=True,
        timeout=60,
    )
    assert proc.returncode == 0 and "up to date" in proc.stdout, proc.stdout + proc.stderr
