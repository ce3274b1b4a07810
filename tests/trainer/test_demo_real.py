"""The demo's training, evaluation, real-frame and report stages at toy size on synthetic frames
(issue 26: the demo trains with the linear residual base and its report carries the real RGB-D
dev-set table against linear interpolation)."""

from __future__ import annotations

import dataclasses
import json

import numpy as np
import pytest

from frameio.errors import ConfigError
from trainer.real_eval import REAL_ROOT

pytestmark = pytest.mark.trainer

needs_real = pytest.mark.skipif(not REAL_ROOT.is_dir(), reason="real samples not present")


def _toy(tmp_path, **changes):
    from trainer.demo import DemoConfig

    settings = dict(
        root=str(tmp_path / "renders"),
        run_dir=str(tmp_path / "run"),
        frames_per_recipe=5,
        held_out=2,
        width=64,
        height=48,
        sensors=(),
        iterations=2,
        batch_size=2,
        crop_pixels=(1200, 2000),
        sweep_points=(50, 200),
        real_frames=1,
        real_seeds=(0, 1),
        real_root=str(REAL_ROOT),
    )
    return dataclasses.replace(DemoConfig(), **{**settings, **changes})


def _dirs(tmp_path):
    from trainer.data import write_synthetic_dataset

    dirs = []
    for name in ("a", "b"):
        d = tmp_path / "renders" / name
        write_synthetic_dataset(d, 5, 64, 48, seed=len(dirs))
        dirs.append(d)
    return dirs


@needs_real
def test_demo_stages_train_on_the_linear_base_and_report_the_real_frames(tmp_path):
    from trainer import demo

    cfg = _toy(tmp_path)
    dirs = _dirs(tmp_path)
    assert demo.train_config(cfg, dirs).model_overrides["depth_fill"] == "linear"
    ckpt, losses = demo.stage_train(cfg, dirs)
    from trainer.checkpoint import load_checkpoint

    # the working size is inference-only: a finished run is restamped, not trained again
    cfg = dataclasses.replace(cfg, working_max_side=96)
    before = load_checkpoint(ckpt)
    assert demo.stage_train(cfg, dirs)[0] == ckpt
    after = load_checkpoint(ckpt)
    assert after["train_config"]["working_max_side"] == 96 and after["step"] == before["step"] == 2
    assert not (tmp_path / "run" / "checkpoint.stale.pt").exists()
    res, examples, _ = demo.stage_eval(cfg, dirs, ckpt)
    real = demo.stage_real(cfg, ckpt)

    assert real["seeds"] == [0, 1] and len(real["frames"]) == 1
    methods = real["methods"]
    assert set(methods) == {"dtof_tiny (demo)", "linear interpolation", "nearest fill"}
    for m, e in methods.items():
        rels = [real["per_seed"][s]["methods"][m]["mean"]["rel"] for s in ("0", "1")]
        assert e["mean"]["rel"] == pytest.approx(np.mean(rels)) and e["min"]["rel"] == min(rels), m
        assert 0 < e["mean"]["rel"] < 1 and 0 < e["mean"]["delta_1025"] < 1, m
    saved = json.loads((tmp_path / "run" / "eval" / "real.json").read_text())
    assert saved["methods"] == json.loads(json.dumps(methods))
    md = (tmp_path / "run" / "eval" / "real.md").read_text()
    assert "| linear interpolation |" in md and "seeds 0, 1" in md

    line = demo.real_headline(real)
    assert line.startswith("real RGB-D (1 frames, 2 point seeds): model Rel ")
    assert ("matches or beats it" in line) == (
        methods["dtof_tiny (demo)"]["mean"]["rel"] <= methods["linear interpolation"]["mean"]["rel"]
        and methods["dtof_tiny (demo)"]["mean"]["delta_1025"]
        >= methods["linear interpolation"]["mean"]["delta_1025"]
    )
    report = demo.stage_report(cfg, dirs, res, examples, losses, {"train": 1.0}, real)
    html = report.read_text()
    assert "Real RGB-D frames (never trained on" in html and "linear interpolation" in html
    assert (tmp_path / "renders" / "report_files" / "depth_error_maps.png").is_file()
    missing = dataclasses.replace(cfg, real_root=str(tmp_path / "nowhere"))
    sections = dict(demo._report_sections(missing, res, [], {}, None))
    assert any("No real RGB-D dev set at" in str(item) for item in sections["Summary"])
    assert not any(title.startswith("Real RGB-D") for title in sections)

    # a field training reads moves the finished run aside and trains afresh
    demo.stage_train(dataclasses.replace(cfg, lr=5e-4), dirs)
    assert (tmp_path / "run" / "checkpoint.stale.pt").is_file()
    assert load_checkpoint(ckpt)["train_config"]["lr_encoder"] == 5e-4


def test_demo_without_the_real_frames_says_so(tmp_path):
    from trainer import demo

    cfg = _toy(tmp_path, real_root=str(tmp_path / "nowhere"))
    assert demo.stage_real(cfg, tmp_path / "unused.pt") is None
    assert demo.real_headline(None) == ""


@pytest.mark.parametrize(
    "changes, named",
    [
        ({"depth_fill": "cubic"}, "depth_fill"),
        ({"real_seeds": ()}, "real_seeds"),
        ({"real_points": 0}, "real_points"),
        ({"working_max_side": 8}, "working_max_side"),
    ],
)
def test_demo_refuses_bad_real_settings_before_rendering(tmp_path, changes, named):
    from trainer import demo

    with pytest.raises(ConfigError, match=named):
        demo._split(_toy(tmp_path, **changes))
