"""`dtof render` does not print Blender's "Baking map saved to internal image" after every
frame's texture bake (issue 32), nor the sky panorama's "Saved: .../sky.exr" of every street
frame, and the filter around the bake passes every other line on."""

from __future__ import annotations

from pathlib import Path

import pytest
from studio_runs import ROOT, run_python, run_render

pytestmark = pytest.mark.blender

NOTICE = "Baking map saved to internal image"


def test_render_bakes_without_printing_the_bake_notice(tmp_path):
    out = tmp_path / "frames"
    args = ["--recipe", str(ROOT / "scenes" / "indoor_room.toml"), "--count", "1", "--out", str(out)]
    args += ["--width", "64", "--height", "48", "--samples", "1", "--no-denoise", "--threads", "2"]
    proc = run_render(args)
    assert proc.returncode == 0, proc.stderr
    assert list((out / "000000" / "scene" / "textures").glob("*_rgb.png"))  # the bake ran
    assert NOTICE not in proc.stdout + proc.stderr, proc.stdout


def test_bake_filter_drops_only_the_notice():
    code = (
        "import os\n"
        "from studio.bake import _without_bake_notice\n"
        "with _without_bake_notice():\n"
        "    os.write(1, b'Info: Baking map saved to internal image, save it externally or pack it\\n')\n"
        "    os.write(1, b'kept from C\\n')\n"
        "    print('kept from Python')\n"
        "print('after')\n"
    )
    proc = run_python(code)
    assert proc.returncode == 0, proc.stderr
    assert proc.stdout == "kept from C\nkept from Python\nafter\n"


def test_street_render_does_not_print_the_sky_panorama_save():
    import tempfile

    with tempfile.TemporaryDirectory() as tmp:
        out = f"{tmp}/frames"
        args = ["--recipe", str(ROOT / "scenes" / "street.toml"), "--count", "1", "--out", out]
        args += ["--width", "64", "--height", "48", "--samples", "1", "--no-denoise", "--threads", "2"]
        proc = run_render(args)
        assert proc.returncode == 0, proc.stderr
        assert (Path(out) / "000000" / "scene" / "sky.exr").is_file()  # the panorama was rendered
    assert "sky.exr" not in proc.stdout + proc.stderr, proc.stdout
    assert "Saved:" not in proc.stdout, proc.stdout
