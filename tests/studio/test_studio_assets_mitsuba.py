"""The environment map of ``[assets] hdris`` in the Mitsuba export: the background of an
azimuth/elevation-coded HDRI, rotated by 30 deg, looks the same in Cycles and in Mitsuba's render
of ``scene/scene_rgb.xml`` (``studio.mitsuba.scene_rgb.envmap_to_world``)."""

from __future__ import annotations

import json
import shutil
import subprocess
import sys

import numpy as np
import pytest
from asset_library import render_recipe, write_recipe
from studio_runs import ROOT

from frameio import load_frame, read_rgb, write_exr

pytestmark = pytest.mark.mitsuba


@pytest.mark.slow
def test_envmap_orientation_matches_cycles(tmp_path):
    """The background of an azimuth/elevation-coded HDRI, rotated by 30 deg, looks the same in
    Cycles and in Mitsuba's render of scene_rgb.xml (envmap_to_world)."""
    pytest.importorskip("mitsuba")
    u = (np.arange(64) + 0.5) / 64
    img = np.zeros((32, 64, 3), np.float32)
    img[..., 0] = (2 * u[None, :]) % 1.0
    img[..., 1] = ((np.arange(32) + 0.5) / 32)[:, None]
    img[..., 2] = u[None, :] > 0.5
    (tmp_path / "hd").mkdir()
    write_exr(tmp_path / "hd" / "uv.exr", img)
    recipe = write_recipe(tmp_path, "orient", 'hdris = "hd"\nhdri_rotation_deg = 30.0', 120.0, 5.0, "false")
    proc = render_recipe(recipe, tmp_path / "out", "--view-transform", "Standard")
    assert proc.returncode == 0, proc.stderr
    frame, mi_dir = tmp_path / "out" / "000000", tmp_path / "mi"
    shutil.copytree(frame, mi_dir)
    cmd = [sys.executable, "-m", "studio.mitsuba.camera_render", str(mi_dir), "--spp", "16"]
    cmd += ["--view-transform", "Standard", "--no-ground-truth"]
    done = subprocess.run(cmd, cwd=ROOT, capture_output=True, text=True, timeout=300)
    assert done.returncode == 0, done.stderr
    background = load_frame(frame).mask == 0
    a, b = (read_rgb(f / "rgb.png").astype(float)[background] for f in (frame, mi_dir))
    assert background.sum() > 500 and np.abs(a - b).mean() < 4.0
    assert json.loads((frame / "spec.json").read_text())["world"]["hdri_rotation_deg"] == 30.0
