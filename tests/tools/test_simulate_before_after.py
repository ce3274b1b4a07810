"""bench/simulate_before_after.py: its bookkeeping (frame copies, alternation, summary) with the
simulation replaced, and one real child process on a tiny frame."""

from __future__ import annotations

import json

import pytest

from bench import simulate_before_after as bs
from frameio.errors import FrameError


def _dataset(root, n=3, scene=True):
    for i in range(n):
        frame = root / f"{i:06d}"
        frame.mkdir(parents=True)
        (frame / "camera.json").write_text("{}")
        if scene:
            (frame / "scene").mkdir()
            (frame / "scene" / "scene.xml").write_text("<scene/>")
        (frame / "dtof").mkdir()  # an earlier simulation: not copied
    return root


@pytest.mark.core
def test_trees_alternate_frame_by_frame_on_copies_and_the_means_add_up(tmp_path, monkeypatch):
    data = _dataset(tmp_path / "data")
    calls = []

    def fake(tree, frame, sensor, threads, mode=None):
        calls.append((tree, frame.parent.name, frame.name))
        assert frame.is_relative_to(tmp_path / "out") and (frame / "scene" / "scene.xml").is_file()
        assert not (frame / "dtof").exists()
        slow = 2.0 if tree != bs.ROOT else 1.0
        return {
            "import_s": 0.1,
            "total_s": 3.0 * slow,
            "compile_s": 2.0 * slow,
            "execute_s": 0.5 * slow,
            "kernels": 9,
        }

    monkeypatch.setattr(bs, "simulate_once", fake)
    out = tmp_path / "out"
    assert bs.main([str(data), "--out", str(out), "--before-tree", str(bs.ROOT), "--frames", "0:2"]) == 0
    assert [(c[1], c[2]) for c in calls] == [
        ("before", "000000"),
        ("after", "000000"),
        ("before", "000001"),
        ("after", "000001"),
    ]
    summary = json.loads((out / "simulate_speed.json").read_text())
    after = summary["results"]["after"]
    assert after == {"frames": 2, "total_s": 3.0, "compile_s": 2.0, "execute_s": 0.5, "other_s": 0.5}
    assert "| after | 2 | 3.00 | 2.00 | 0.50 | 0.50 |" in bs.table(summary["results"])
    assert sorted(p.name for p in (data / "000000").iterdir()) == ["camera.json", "dtof", "scene"]


@pytest.mark.core
def test_one_process_runs_each_tree_over_all_frames_and_splits_off_the_first(tmp_path, monkeypatch):
    data = _dataset(tmp_path / "data")
    calls = []

    def fake(tree, frames, sensor, threads, mode=None):
        calls.append((tree, [f.parent.name + "/" + f.name for f in frames]))
        # the first frame compiles, the others find their kernels
        return [
            {
                "import_s": 0.1,
                "total_s": 3.0 if i == 0 else 1.0,
                "compile_s": 2.0 if i == 0 else 0.0,
                "execute_s": 0.5,
                "kernels": 9,
            }
            for i in range(len(frames))
        ]

    monkeypatch.setattr(bs, "simulate_frames", fake)
    out = tmp_path / "out"
    assert bs.main([str(data), "--out", str(out), "--before-tree", str(bs.ROOT), "--one-process"]) == 0
    frames = ["000000", "000001", "000002"]
    assert calls == [(bs.ROOT, [f"before/{f}" for f in frames]), (bs.ROOT, [f"after/{f}" for f in frames])]
    results = json.loads((out / "simulate_speed.json").read_text())["results"]
    assert results["after, frame 1"]["total_s"] == 3.0
    assert results["after, frames 2-3"] == {
        "frames": 2,
        "total_s": 1.0,
        "compile_s": 0.0,
        "execute_s": 0.5,
        "other_s": 0.5,
    }


@pytest.mark.core
def test_bad_input_names_what_is_missing(tmp_path):
    with pytest.raises(SystemExit, match="no rendered frames with a Mitsuba scene"):
        bs.main([str(_dataset(tmp_path / "noscene", scene=False)), "--out", str(tmp_path / "o")])
    with pytest.raises(SystemExit, match="no sensors/simulate.py"):
        bs.main([str(_dataset(tmp_path / "d")), "--out", str(tmp_path / "o"), "--before-tree", str(tmp_path)])
    with pytest.raises(FrameError, match="dataset folder not found"):
        bs.main([str(tmp_path / "missing"), "--out", str(tmp_path / "o")])


@pytest.mark.mitsuba
def test_the_child_simulates_a_frame_on_a_cold_cache_and_reports_its_split(tmp_path):
    from sensors_mitsuba_fixtures import HEIGHT, WIDTH, make_frame

    from frameio import read_measurement, sensor_path

    frame = make_frame(tmp_path / "data")
    r = bs.simulate_once(bs.ROOT, frame, "vl53l5cx_4x4", threads=2)
    assert r["kernels"] > 0 and r["compile_s"] > 0 and r["execute_s"] > 0  # an empty cache compiles
    assert r["total_s"] >= r["compile_s"] + r["execute_s"] - 0.05
    depth = read_measurement(sensor_path(frame, "vl53l5cx_4x4"))["depth"]  # the measurement was written
    assert depth.shape == (HEIGHT, WIDTH) and (depth > 0).any()
