"""bench/gt_render_cost.py: the ground-truth render timed in its four set-ups on a real (small)
frame, and its refusal of a folder without a spec."""

from __future__ import annotations

import dataclasses
import json
import subprocess
import sys

import pytest

from bench import gt_render_cost
from scenes.sample import sample
from scenes.spec import write_spec

ROOT = gt_render_cost.ROOT


@pytest.mark.core
def test_a_folder_without_a_spec_is_refused_naming_it(tmp_path, capsys):
    with pytest.raises(SystemExit) as exc:
        gt_render_cost.main([str(tmp_path), "--out", str(tmp_path / "out")])
    assert exc.value.code == 2
    assert f"{tmp_path}: no spec.json" in capsys.readouterr().err
    assert not (tmp_path / "out").exists()


@pytest.mark.blender
def test_times_every_set_up_of_a_tabletop_frame(tmp_path):
    spec = sample(ROOT / "scenes" / "tabletop.toml", 0, 1)
    spec = dataclasses.replace(spec, camera=dataclasses.replace(spec.camera, width=96, height=72))
    frame = tmp_path / "000001"
    frame.mkdir()
    write_spec(frame, spec)
    out = tmp_path / "out"
    proc = subprocess.run(
        [sys.executable, "-m", "bench.gt_render_cost", str(frame), "--out", str(out), "--repeats", "2"],
        cwd=ROOT,
        capture_output=True,
        text=True,
        timeout=600,
    )
    assert proc.returncode == 0, proc.stderr[-2000:]
    (row,) = json.loads((out / "gt_render_cost.json").read_text())
    assert (
        row["size"] == [96, 72]
        and row["small_film_percent"] == 23
        and row["meshes"] > 0
        and row["materials"] > 0
    )
    assert list(row["seconds"]) == list(gt_render_cost.SETUPS)
    assert all(len(v) == 2 and min(v) > 0 for v in row["seconds"].values())
    assert (out / "ground_truth.exr").is_file()
    lines = proc.stdout.strip().splitlines()
    assert lines[0] == "| frame | " + " | ".join(gt_render_cost.SETUPS) + " |"
    assert lines[2].startswith(f"| {tmp_path.name}/000001 | ")
