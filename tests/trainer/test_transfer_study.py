"""The transfer study of issue 26 (trainer/transfer_study.py): the variants' recipes switch off
what they say and nothing else, and a toy study renders, trains and scores each variant with the
same scenes."""

from __future__ import annotations

import numpy as np
import pytest

from frameio.errors import ConfigError
from scenes.recipe import load_recipe
from trainer.real_eval import REAL_ROOT
from trainer.transfer_study import (
    RECIPES,
    REPO,
    VARIANTS,
    Budget,
    markdown_table,
    set_photo_keys,
    write_variant_recipes,
)

pytestmark = pytest.mark.trainer


def _photo(path) -> dict:
    photo = load_recipe(path).sections["photo"]
    out = {}
    for key, value in photo.items():
        out[key] = value.sample(np.random.default_rng(0)) if hasattr(value, "sample") else value
    return out


@pytest.mark.parametrize("variant", [v for v in VARIANTS if v != "default"])
def test_each_variant_switches_off_its_feature_and_keeps_the_rest(tmp_path, variant):
    default = {
        r: _photo(p) for r, p in zip(RECIPES, write_variant_recipes("default", RECIPES, tmp_path / "d"))
    }
    paths = write_variant_recipes(variant, RECIPES, tmp_path / variant)
    for recipe, path in zip(RECIPES, paths):
        assert default[recipe]["auto_exposure"] and default[recipe]["jpeg"], recipe  # the shipped look
        photo = _photo(path)
        changed = {k for k in photo if photo[k] != default[recipe][k]}
        expected = {
            "no_photo": {
                "auto_exposure",
                "exposure_target",
                "exposure_compensation_ev",
                "white_balance_kelvin",
            }
            | {"noise_shot", "noise_read", "jpeg", "jpeg_quality", "vignetting"}
            | {"defocus_sigma_frac", "motion_blur_frac", "motion_blur_angle_deg"}
            | {"sharpen_amount", "sharpen_sigma_px"},
            "no_exposure": {"auto_exposure", "exposure_compensation_ev"},
            "no_white_balance": {"white_balance_kelvin"},
            "no_noise": {"noise_shot", "noise_read"},
            "no_jpeg": {"jpeg"},
            "no_vignetting": {"vignetting"},
            "no_blur": {"defocus_sigma_frac", "motion_blur_frac"},
            "no_sharpen": {"sharpen_amount"},
            "more_noise": {"noise_shot", "noise_read"},
        }[variant]
        assert changed <= expected and changed, (recipe, changed)
        off = {"auto_exposure": False, "jpeg": False, "noise_shot": 0.0, "noise_read": 0.0, "vignetting": 0.0}
        off.update(defocus_sigma_frac=0.0, motion_blur_frac=0.0, sharpen_amount=0.0)
        for key in changed & set(off):
            if variant == "more_noise":  # its own ranges, whatever the shipped ones are
                lo, hi = {"noise_shot": (0.01, 0.06), "noise_read": (0.001, 0.006)}[key]
                assert lo <= photo[key] <= hi and photo[key] != default[recipe][key], (recipe, key)
            else:
                assert photo[key] == off[key], (recipe, key)
        if "white_balance_kelvin" in changed:
            assert photo["white_balance_kelvin"] == 6504.0
        # everything before [photo] is the shipped text
        shipped = (REPO / "scenes" / f"{recipe}.toml").read_text(encoding="utf-8")
        before = path.read_text(encoding="utf-8").partition("\n[photo]\n")[0]
        assert before.rstrip("\n") == shipped.partition("\n[photo]\n")[0].rstrip("\n")


def test_an_edit_of_a_key_the_recipe_lacks_names_it():
    with pytest.raises(ConfigError, match="no key 'exposure_fancy'"):
        set_photo_keys(exposure_fancy="1")("[recipe]\nname = 'x'\n\n[photo]\njpeg = true\n")
    with pytest.raises(ConfigError, match=r"\[photo\]"):
        set_photo_keys(jpeg="false")("[recipe]\nname = 'x'\n")
    with pytest.raises(ConfigError, match="unknown variant 'sepia'"):
        write_variant_recipes("sepia", RECIPES, None)


def test_a_recipe_file_that_frames_were_rendered_from_is_kept(tmp_path, capsys):
    """A later study call (after ``scenes/`` changed) must not rewrite the recipe files of a
    dataset already rendered: the frames were made from them, and a resumed render must go on
    with them. Without finished frames the file follows today's recipe."""
    folder, renders = tmp_path / "recipes", tmp_path / "renders"
    (path,) = write_variant_recipes("no_jpeg", ["tabletop"], folder, renders)
    today = path.read_text(encoding="utf-8")
    older = today.replace("[photo]", "# an older recipe\n[photo]", 1)
    path.write_text(older, encoding="utf-8")
    write_variant_recipes("no_jpeg", ["tabletop"], folder, renders)  # nothing rendered: rewritten
    assert path.read_text(encoding="utf-8") == today
    path.write_text(older, encoding="utf-8")
    frame = renders / "tabletop" / "000000"
    frame.mkdir(parents=True)
    (frame / "camera.json").write_text("{}", encoding="utf-8")
    write_variant_recipes("no_jpeg", ["tabletop"], folder, renders)
    assert path.read_text(encoding="utf-8") == older
    assert "kept, the frames in" in capsys.readouterr().out
    write_variant_recipes("no_jpeg", ["tabletop"], folder)  # no render folder named: today's recipe
    assert path.read_text(encoding="utf-8") == today


@pytest.mark.skipif(not REAL_ROOT.is_dir(), reason="real samples not present")
def test_a_toy_study_trains_and_scores_each_variant_on_the_same_scenes(tmp_path):
    from frameio import read_exr, read_image, read_json
    from trainer.transfer_study import plot, run_transfer_study

    toy = dict(
        recipes=["tabletop"],
        budget=Budget(frames=2, steps=2, width=64, height=48, samples=2, seeds=(0, 1)),
        real_frames=1,
        train_changes={"batch_size": 2, "num_workers": 0, "checkpoint_every": 10**6, "image_every": 10**6},
        data_changes={"crop_pixels": (1500, 2500)},
        progress=False,
    )
    summary = run_transfer_study(tmp_path, ["default", "no_photo"], **toy)
    assert read_json(tmp_path / "transfer.json") == summary
    assert list(summary["variants"]) == ["default", "no_photo"]
    for name, v in summary["variants"].items():
        assert set(v["per_seed"]) == {"0", "1"} and 0 < v["rel"]["mean"] < 1, name
        assert v["rel"]["min"] <= v["rel"]["mean"] <= v["rel"]["max"]
    assert 0 < summary["linear"]["rel"]["mean"] < 0.2
    # same scenes and poses, another look: equal depth, different colours
    a, b = (tmp_path / v / "renders" / "tabletop" / "000000" for v in ("default", "no_photo"))
    np.testing.assert_array_equal(read_exr(a / "z_depth.exr"), read_exr(b / "z_depth.exr"))
    assert np.abs(read_image(a / "rgb.png").astype(int) - read_image(b / "rgb.png").astype(int)).mean() > 1.0
    table = markdown_table(summary, "python -m trainer.transfer_study --frames 2")
    assert table.count("\n| ") == 4 and "| no_photo | previous look" in table
    # paired with the default seed by seed: the mean change of Rel and how many seeds were worse
    diff = np.mean(
        [
            summary["variants"]["no_photo"]["per_seed"][k]["mean"]["rel"] - v
            for k, v in (
                (k, summary["variants"]["default"]["per_seed"][k]["mean"]["rel"]) for k in ("0", "1")
            )
        ]
    )
    assert f"| {100 * diff:+.3f} (" in table.split("| no_photo |")[1].splitlines()[0]
    assert plot(summary, tmp_path / "plot.png").stat().st_size > 10_000
    # finished work is reused: nothing rendered or trained again, the scores kept
    kept = [a / "rgb.png", tmp_path / "default" / "run" / "checkpoint.pt", tmp_path / "default" / "real.json"]
    kept.append(tmp_path / "linear.json")
    stamps = [p.stat().st_mtime_ns for p in kept]
    again = run_transfer_study(tmp_path, ["default"], **toy)
    assert again["variants"]["default"]["per_seed"] == summary["variants"]["default"]["per_seed"]
    assert [p.stat().st_mtime_ns for p in kept] == stamps
    # a second training seed for the default only: seed 0 reused, seed 1 trained on the same
    # renders in run-seed1/, the variant's scores the mean of the two; no_photo kept from before
    two = run_transfer_study(tmp_path, ["default"], train_seeds=(0, 1), **toy)
    assert [p.stat().st_mtime_ns for p in kept] == stamps
    assert list(two["variants"]) == ["default", "no_photo"]
    assert two["variants"]["no_photo"] == summary["variants"]["no_photo"]
    d = two["variants"]["default"]
    assert set(d["train_seeds"]) == {"0", "1"}
    assert d["train_seeds"]["0"]["per_seed"] == summary["variants"]["default"]["per_seed"]
    assert (tmp_path / "default" / "run-seed1" / "model.pt").is_file()
    assert read_json(tmp_path / "default" / "real-seed1.json")["stamp"]["train_seed"] == 1
    one, other = (d["train_seeds"][k]["per_seed"]["0"]["mean"]["rel"] for k in ("0", "1"))
    assert one != other  # another initialisation and batch order: another model
    assert d["per_seed"]["0"]["mean"]["rel"] == pytest.approx((one + other) / 2)
    table = markdown_table(two)
    assert "per training seed" in table
    # no_photo has only training seed 0: still paired with the default's seed-0 run, not the mean
    assert f"| {100 * diff:+.3f} (" in table.split("| no_photo |")[1].splitlines()[0]
    shift = 100 * (d["train_seeds"]["1"]["rel"]["mean"] - d["rel"]["mean"])
    assert f"seed 1: {shift:+.3f} (vs mean)" in table.split("| default |")[1].splitlines()[0]
    with pytest.raises(ConfigError, match="train_seeds"):
        run_transfer_study(tmp_path, ["default"], train_seeds=(1, 1), **toy)


def test_a_training_stopped_by_a_signal_stops_the_study_unscored(tmp_path, monkeypatch):
    """Ctrl-C or SIGTERM in a variant's training checkpoints it (``stopped_by``); the study must
    stop there (exit 128 + signal through the commands' error path), not score the half-trained
    model and go on to the next variant."""
    import importlib
    import types

    from frameio.command import run_guarded
    from frameio.stop import Stopped
    from trainer import transfer_study

    train_module, recipes, checkpoint = (
        importlib.import_module(f"trainer.{m}") for m in ("train", "recipes", "checkpoint")
    )  # modules: the package exports functions of the same names
    scored, trained = [], []
    monkeypatch.setattr(
        transfer_study, "render_variant", lambda variant, recipes, budget, out: [out / variant]
    )
    monkeypatch.setattr(recipes, "train_config", lambda recipe, dirs, run, steps: run)
    monkeypatch.setattr(
        transfer_study,
        "score_real",
        lambda model, frames, budget, side: (
            scored.append(model) or {"0": {"mean": {"rel": 0.05, "delta_1025": 0.6}}}
        ),
    )

    def stopped_train(cfg, progress=True):
        trained.append(cfg)
        return types.SimpleNamespace(stopped_by=15, steps=3, checkpoint=cfg / "checkpoint.pt", seconds=1.0)

    monkeypatch.setattr(train_module, "train", stopped_train)
    monkeypatch.setattr(checkpoint, "export_weights", lambda *a: pytest.fail("exported"))
    budget = Budget(frames=2, steps=10, width=64, height=48, samples=2, seeds=(0,))
    with pytest.raises(Stopped, match="default: training stopped by signal 15 at step 3") as info:
        transfer_study.run_transfer_study(
            tmp_path, ["default", "no_photo"], ["tabletop"], budget, real_frames=1
        )
    assert info.value.signum == 15
    assert scored == [None] and len(trained) == 1  # linear interpolation only; no_photo never started
    assert not (tmp_path / "default" / "real.json").exists()

    def main():
        transfer_study.run_transfer_study(tmp_path, ["default"], ["tabletop"], budget, real_frames=1)

    assert run_guarded("transfer_study", main) == 128 + 15
