"""bench/throughput.py: the frames-per-hour arithmetic, the Ray projection and its bookkeeping with
the commands replaced, and one real render of a tiny frame per mode."""

from __future__ import annotations

import json

import pytest

from bench import throughput as tp


@pytest.mark.core
def test_frames_per_hour_and_its_bad_input():
    assert tp.frames_per_hour(4, 120.0) == pytest.approx(120.0)
    assert tp.frames_per_hour(1, 3600.0) == pytest.approx(1.0)
    for frames, seconds in ((0, 10.0), (3, 0.0), (3, -1.0)):
        with pytest.raises(ValueError, match="frames_per_hour"):
            tp.frames_per_hour(frames, seconds)


def _store():
    # 4 frames each; ray pays a 10 s cluster start on top of two's time and 1 s more per frame
    return {
        "after/one/room": {"frames": 4, "render_s": 160.0, "simulate_s": 20.0},
        "after/two/room": {"frames": 4, "render_s": 144.0, "simulate_s": 16.0},
        "after/ray/room": {"frames": 4, "render_s": 158.0, "simulate_s": 30.0},
        "after/one/street": {"frames": 4, "render_s": 120.0},
        "after/two/street": {"frames": 4, "render_s": 96.0},
        "after/ray/street": {"frames": 4, "render_s": 110.0},
        "before/two/room": {"frames": 4, "render_s": 288.0},
    }


@pytest.mark.core
def test_summary_table_and_projection_from_measured_times():
    summary = tp.summarise(_store())
    assert summary["after"]["room"]["one"]["render_fph"] == pytest.approx(90.0)
    assert summary["after"]["room"]["two"]["render_s_per_frame"] == pytest.approx(36.0)
    assert "simulate_fph" not in summary["after"]["street"]["two"]
    text = tp.table(summary, ["one", "two", "ray"])
    assert text.splitlines()[0].startswith("| recipe | render one | render two | render ray | simulate one")
    room = next(line for line in text.splitlines() if line.startswith("| room"))
    assert "| 50 -> 100 |" in room  # before -> after, frames per hour of the two-worker render
    assert "| - -> 90 |" in room  # the before tree measured no one-worker render

    proj = tp.projection(summary, _store(), start_s=10.0)
    rates = [3600 * 4 / 158.0, 3600 * 4 / 110.0]
    assert proj["render"]["per_machine_fph"] == pytest.approx(sum(rates) / 2, abs=0.1)
    assert proj["render"]["machines"][16] == round(16 * proj["render"]["per_machine_fph"])
    steady = [3600 * 4 / 148.0, 3600 * 4 / 100.0]  # the cluster start taken out of each command
    assert proj["render"]["steady_per_machine_fph"] == pytest.approx(sum(steady) / 2, abs=0.1)
    # Ray against two local workers, s/frame: room (39.5 - 36), street (27.5 - 24)
    assert proj["render"]["ray_overhead_s_per_frame"] == pytest.approx(3.5)
    assert proj["simulate"]["per_machine_fph"] == pytest.approx(480.0)
    assert "| 64 |" in tp.projection_table(proj)
    assert tp.projection(summary, _store(), start_s=None)["render"]["machines_steady"] == {}


@pytest.mark.core
def test_modes_alternate_trees_resume_and_refuse_other_settings(tmp_path, monkeypatch):
    before = tmp_path / "before"
    (before / "dtof").mkdir(parents=True)
    (before / "dtof" / "cli.py").write_text("")
    calls = []

    def fake_run(tree, command, log, env=None):
        calls.append((tree.name, command[0], command[command.index("--workers") + 1]))
        if command[0] == "simulate":
            assert env and env["HOME"] != str(tmp_path)  # a fresh Dr.Jit cache per command
            assert "--sensor" in command and "--overwrite" in command
        else:
            assert command[command.index("--recipe") + 1] == str(tree / "scenes" / "room.toml")
        return 36.0

    monkeypatch.setattr(tp, "run_timed", fake_run)
    monkeypatch.setattr(tp, "ray_start_s", lambda: 10.0)
    out = tmp_path / "out"
    argv = ["--out", str(out), "--recipes", "room", "--frames", "2", "--before-tree", str(before)]
    assert tp.main(argv + ["--modes", "one,ray"]) == 0
    trees = [c[0] for c in calls if c[1] == "render"]
    assert trees == ["before", tp.ROOT.name, "before", tp.ROOT.name]  # alternating per mode
    assert len([c for c in calls if c[1] == "simulate"]) == 4
    doc = json.loads((out / "throughput.json").read_text())
    assert doc["runs"]["after/one/room"] == {"frames": 2, "render_s": 36.0, "simulate_s": 36.0}
    assert doc["ray_start_s"] == 10.0
    assert doc["summary"]["after"]["room"]["ray"]["render_fph"] == pytest.approx(200.0)
    assert (out / "throughput.png").stat().st_size > 0

    calls.clear()
    assert tp.main(argv + ["--modes", "one,ray"]) == 0
    assert calls == []  # everything was measured: only the summary again
    with pytest.raises(SystemExit, match="throughput.json: measured with"):
        tp.main(["--out", str(out), "--recipes", "room", "--frames", "3"])
    with pytest.raises(SystemExit, match="--modes 'one,three': unknown three"):
        tp.main(["--out", str(tmp_path / "o2"), "--modes", "one,three"])
    with pytest.raises(SystemExit, match="--frames 0"):
        tp.main(["--out", str(tmp_path / "o3"), "--frames", "0"])
    with pytest.raises(SystemExit, match="no dtof/cli.py there"):
        tp.main(["--out", str(tmp_path / "o4"), "--before-tree", str(tmp_path)])


@pytest.mark.blender
@pytest.mark.slow
def test_one_and_two_workers_render_for_real(tmp_path):
    out = tmp_path / "tp"
    argv = ["--out", str(out), "--recipes", "tabletop", "--frames", "2", "--width", "32", "--height", "24"]
    assert tp.main(argv + ["--modes", "one,two", "--no-simulate", "--render-args", "--samples 1"]) == 0
    doc = json.loads((out / "throughput.json").read_text())
    for mode in ("one", "two"):
        frames = sorted((out / "after" / mode / "tabletop").glob("*/rgb.png"))
        assert len(frames) == 2
        assert doc["runs"][f"after/{mode}/tabletop"]["render_s"] > 0
        assert "simulate_s" not in doc["runs"][f"after/{mode}/tabletop"]
    assert "--workers 2" in (out / "after" / "two" / "tabletop.log").read_text()
