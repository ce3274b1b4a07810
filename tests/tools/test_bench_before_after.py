"""bench/studio_before_after.py: its summary of manifest timings (no rendering here)."""

from __future__ import annotations

import json

import pytest

from bench import studio_before_after as sba


def _manifest(folder, totals, status="ok"):
    folder.mkdir(parents=True)
    lines = []
    for i, total in enumerate(totals):
        t = {
            "total": total,
            "render": total - 1.0,
            "build": 0.25,
            "export": 0.25,
            "ground_truth_render": 0.25,
        }
        t["write"] = 0.25
        lines.append(json.dumps({"index": i, "frame": f"{i:06d}", "status": status, "timings_s": t}))
    (folder / "manifest.jsonl").write_text("\n".join(lines) + "\n")


@pytest.mark.core
def test_summary_uses_the_last_record_per_frame_and_only_ok_frames(tmp_path):
    _manifest(tmp_path / "a", [10.0, 20.0, 30.0])
    with open(tmp_path / "a" / "manifest.jsonl", "a") as f:  # frame 1 re-rendered, frame 2 failed later
        f.write(
            json.dumps(
                {"index": 1, "frame": "000001", "status": "ok", "timings_s": {"total": 12.0, "render": 11.0}}
            )
            + "\n"
        )
        f.write(json.dumps({"index": 2, "frame": "000002", "status": "failed", "timings_s": {}}) + "\n")
    timings = sba.frame_timings(tmp_path / "a")
    assert [t["total"] for t in timings] == [10.0, 12.0]
    s = sba.summarise(timings, frames=20)
    assert s["frames"] == 2 and s["total_mean_s"] == 11.0 and s["build_mean_s"] == 0.125
    assert sba.summarise(timings, frames=1)["total_mean_s"] == 10.0
    assert sba.frame_timings(tmp_path / "missing") == [] and sba.summarise([], 5) is None


def _rows(tmp_path) -> dict:
    """A recipe with before (10, 10 s) and after (13, 15 s) frames, and a new one (after only)."""
    _manifest(tmp_path / "before", [10.0, 10.0])
    _manifest(tmp_path / "after", [13.0, 15.0])
    b = sba.summarise(sba.frame_timings(tmp_path / "before"), 20)
    a = sba.summarise(sba.frame_timings(tmp_path / "after"), 20)
    return {
        "old": {"before": b, "after": a, "ratio_total": 1.4, "ratio_render": 1.444},
        "new": {"before": None, "after": a},
    }


@pytest.mark.core
def test_table_gives_ratios_and_marks_new_recipes(tmp_path):
    text = sba.table(_rows(tmp_path))
    assert "| old | 2 | 10.00 | 14.00 | 1.40 | 9.00 / 13.00 (1.44) | 1.00 / 1.00 |" in text
    assert "| new | 2 | (new recipe) | 14.00 |" in text


@pytest.mark.core
def test_bad_arguments_name_the_value(tmp_path):
    with pytest.raises(SystemExit, match="no studio/render.py"):
        sba.main(["--before-tree", str(tmp_path), "--out", str(tmp_path / "o")])
    with pytest.raises(SystemExit, match="nosuch"):
        sba.main(["--before-tree", str(sba.ROOT), "--out", str(tmp_path / "o"), "--recipes", "nosuch"])


@pytest.mark.core
def test_a_relative_out_folder_is_the_same_for_both_trees(tmp_path, monkeypatch):
    """Each tree renders in its own working directory: a relative --out must still put both
    trees' frames where the summary reads them (it once sent the before tree's elsewhere)."""
    seen = []

    def fake_batch(tree, recipe, out, count, args, extra=()):
        seen.append(out)
        if not (out / "manifest.jsonl").is_file():
            _manifest(out, [12.0] * count)

    monkeypatch.setattr(sba, "render_batch", fake_batch)
    monkeypatch.chdir(tmp_path)
    argv = ["--before-tree", str(sba.ROOT), "--out", "speed", "--recipes", "tabletop", "--frames", "2"]
    assert sba.main(argv) == 0
    assert seen and all(p.is_absolute() and p.is_relative_to(tmp_path / "speed") for p in seen)
    summary = json.loads((tmp_path / "speed" / "speed.json").read_text())
    assert summary["recipes"]["tabletop"]["ratio_total"] == 1.0


@pytest.mark.core
def test_plot_draws_every_recipe_before_and_after(tmp_path):
    from frameio import read_rgb

    sba.plot(_rows(tmp_path), tmp_path / "speed.png")
    image = read_rgb(tmp_path / "speed.png")
    assert image.shape[2] == 3 and image.shape[0] > 200
    assert (image < 200).any(axis=2).mean() > 0.1  # bars, not a blank canvas (axes and text: < 0.05)


@pytest.mark.core
def test_after_args_reach_only_this_trees_renders_and_the_summary(tmp_path, monkeypatch):
    """``--after-args "--samples 12"``: what a changed default would measure against the before
    tree's default; the before tree must render with its own defaults."""
    calls = []

    def fake_batch(tree, recipe, out, count, args, extra=()):
        calls.append((out.parent.name, list(extra)))
        if not (out / "manifest.jsonl").is_file():
            _manifest(out, [12.0] * count)

    monkeypatch.setattr(sba, "render_batch", fake_batch)
    argv = ["--before-tree", str(sba.ROOT), "--out", str(tmp_path / "o"), "--recipes", "tabletop"]
    argv += ["--frames", "4", "--step", "2", "--after-args", "--samples 12 --denoise-quality BALANCED"]
    assert sba.main(argv) == 0
    extra = ["--samples", "12", "--denoise-quality", "BALANCED"]
    assert calls == [("before", []), ("after", extra)] * 2
    assert json.loads((tmp_path / "o" / "speed.json").read_text())["after_args"] == extra


@pytest.mark.core
def test_render_batch_appends_the_extra_arguments(tmp_path, monkeypatch):
    seen = {}

    class Done:
        returncode = 0

    def fake_run(cmd, **kw):
        seen["cmd"] = cmd
        return Done()

    monkeypatch.setattr(sba.subprocess, "run", fake_run)
    args = sba.argparse.Namespace(width=64, height=48, threads=1)
    sba.render_batch(sba.ROOT, "tabletop", tmp_path / "after" / "tabletop", 3, args, ["--samples", "12"])
    cmd = seen["cmd"]
    assert cmd[-2:] == ["--samples", "12"] and cmd[cmd.index("--threads") + 1] == "1"
    sba.render_batch(sba.ROOT, "tabletop", tmp_path / "after" / "tabletop", 3, args)
    assert seen["cmd"][-2:] == ["--threads", "1"]


@pytest.mark.core
@pytest.mark.parametrize(
    "text, named",
    [
        ("--samples", "--samples"),
        ("--nosuch 3", "--nosuch"),
        ("--samples 0", "0"),
        ('"--samples 12', "quotation"),
    ],
)
def test_bad_after_args_are_refused_before_anything_renders(tmp_path, monkeypatch, text, named):
    monkeypatch.setattr(sba, "render_batch", lambda *a, **k: pytest.fail("rendered despite bad --after-args"))
    argv = ["--before-tree", str(sba.ROOT), "--out", str(tmp_path / "o"), "--recipes", "tabletop"]
    with pytest.raises(SystemExit, match="--after-args") as err:
        sba.main([*argv, f"--after-args={text}"])
    assert named in str(err.value) and not (tmp_path / "o").exists()


@pytest.mark.core
def test_the_photo_pipeline_is_a_fixed_cost_split_out_of_the_render(tmp_path):
    """``photo_lens`` is part of the manifest's ``render``: the summary's ``beauty`` is the render
    without it, and the table's fixed costs include it (a tree that did not time it reads 0)."""
    _manifest(tmp_path / "a", [10.0, 10.0])
    lines = [json.loads(x) for x in (tmp_path / "a" / "manifest.jsonl").read_text().splitlines()]
    for record in lines:
        record["timings_s"]["photo_lens"] = 0.5
    (tmp_path / "a" / "manifest.jsonl").write_text("".join(json.dumps(x) + "\n" for x in lines))
    s = sba.summarise(sba.frame_timings(tmp_path / "a"), 20)
    assert s["render_mean_s"] == 9.0 and s["beauty_mean_s"] == 8.5 and s["photo_lens_mean_s"] == 0.5
    old = sba.summarise(sba.frame_timings(tmp_path / "missing") or [{"total": 10.0, "render": 9.0}], 20)
    assert old["beauty_mean_s"] == 9.0 and old["photo_lens_mean_s"] == 0.0
    text = sba.table({"r": {"before": old, "after": s, "ratio_total": 1.0, "ratio_render": 1.0}})
    assert text.splitlines()[-1].endswith("| 0.00 / 1.50 |")
