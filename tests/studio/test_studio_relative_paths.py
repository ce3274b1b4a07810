"""``dtof render`` from another directory with relative paths: the Mitsuba renderer's subprocess runs
in the repository, so the frame folder it is given must be absolute (it used to fail unless the
command ran from the repository root)."""

from __future__ import annotations

import os
import shutil
import subprocess
import sys

import pytest
from studio_runs import ROOT

from frameio import list_frames, load_frame

pytestmark = [pytest.mark.blender, pytest.mark.slow]


@pytest.mark.parametrize("renderer", ["mitsuba"])
def test_render_with_a_relative_out_from_another_directory(tmp_path, renderer):
    pytest.importorskip("mitsuba")
    work = tmp_path / "elsewhere"
    (work / "recipes").mkdir(parents=True)
    shutil.copy(ROOT / "tests" / "data" / "tabletop_diffuse.toml", work / "recipes" / "diffuse.toml")
    cmd = [sys.executable, "-m", "dtof.cli", "render", "--recipe", "recipes/diffuse.toml", "--count", "1"]
    cmd += ["--out", "rel/path", "--width", "32", "--height", "24"]
    cmd += ["--renderer", renderer, "--mitsuba-spp", "4", "--view-transform", "Standard"]
    env = {**os.environ, "PYTHONPATH": str(ROOT), "PYTHONUNBUFFERED": "1"}
    proc = subprocess.run(cmd, cwd=work, env=env, capture_output=True, text=True, timeout=600)
    assert proc.returncode == 0, proc.stderr[-3000:]
    frames = list_frames(work / "rel" / "path")
    assert len(frames) == 1
    frame = load_frame(frames[0], fields=("rgb", "z_depth"))
    assert frame.rgb.shape == (24, 32, 3) and (frame.z_depth > 0).any()
    assert not (ROOT / "rel").exists(), "the relative --out was resolved against the repository"
