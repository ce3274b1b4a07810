"""bench/studio_quality_time.py: PSNR, the summary of finished renders, table and plot (no rendering:
the renders are fake frame folders with manifests, which the bench reuses)."""

from __future__ import annotations

import json
import types

import numpy as np
import pytest

from bench import studio_quality_time as sqt
from frameio import read_rgb, write_rgb


@pytest.mark.core
def test_psnr_of_known_errors():
    a = np.zeros((4, 4, 3), np.uint8)
    assert sqt.psnr(a, a) == float("inf")
    b = a.copy()
    b[...] = 1  # mse 1 -> 20 log10(255)
    assert sqt.psnr(a, b) == pytest.approx(48.1308, abs=1e-3)


def _fake_render(folder, frame, rgb, render_s):
    (folder / f"{frame:06d}").mkdir(parents=True)
    write_rgb(folder / f"{frame:06d}" / "rgb.png", rgb)
    record = {"frame": f"{frame:06d}", "status": "ok", "timings_s": {"render": render_s}}
    (folder / "manifest.jsonl").write_text(json.dumps(record) + "\n")


@pytest.mark.core
def test_measure_reuses_renders_and_reports_median_time_and_psnr(tmp_path):
    rng = np.random.default_rng(0)
    ref = rng.integers(0, 256, (12, 16, 3)).astype(np.uint8)
    base = tmp_path / "street"
    _fake_render(base / "reference_64spp", 2, ref, 100.0)
    for i, label in enumerate(sqt.CONFIGS):
        noisy = np.clip(ref.astype(int) + (i + 1), 0, 255).astype(np.uint8)  # error grows with i
        for rep, t in enumerate((1.0 + i, 3.0 + i)):
            _fake_render(base / f"{sqt._slug(label)}_r{rep}", 2, noisy, t)
    args = types.SimpleNamespace(recipes=["street"], out=tmp_path, frame=2, repeats=2, reference_spp=64)
    results = sqt.measure(args)
    rows = results["street"]
    assert list(rows) == list(sqt.CONFIGS)
    first = rows[next(iter(sqt.CONFIGS))]
    assert first["render_s"] == 2.0 and first["render_s_runs"] == [1.0, 3.0]
    expect = sqt.psnr(ref, read_rgb(base / f"{sqt._slug(next(iter(sqt.CONFIGS)))}_r0" / "000002" / "rgb.png"))
    assert first["psnr_db"] == pytest.approx(expect, abs=0.01)
    psnrs = [row["psnr_db"] for row in rows.values()]
    assert psnrs == sorted(psnrs, reverse=True)
    text = sqt.table(results)
    assert text.splitlines()[0].startswith("| configuration | street render s / PSNR dB")
    assert len(text.splitlines()) == 2 + len(sqt.CONFIGS)
    sqt.plot(results, tmp_path / "plot.png")
    assert read_rgb(tmp_path / "plot.png").shape[2] == 3


@pytest.mark.core
def test_configs_selects_a_subset_and_unknown_slugs_are_refused(tmp_path, capsys):
    rng = np.random.default_rng(1)
    ref = rng.integers(0, 256, (12, 16, 3)).astype(np.uint8)
    base = tmp_path / "street"
    _fake_render(base / "reference_64spp", 0, ref, 100.0)
    chosen = ["16 spp, blue noise", "12 spp"]
    for label in chosen:
        for rep in range(2):
            _fake_render(base / f"{sqt._slug(label)}_r{rep}", 0, ref, 1.0 + rep)
    args = types.SimpleNamespace(
        recipes=["street"], out=tmp_path, frame=0, repeats=2, reference_spp=64, configs=chosen
    )
    rows = sqt.measure(args)["street"]
    assert list(rows) == chosen  # only the chosen ones were looked for (no others exist)
    assert len(sqt.table({"street": rows}).splitlines()) == 2 + len(chosen)
    with pytest.raises(SystemExit) as info:
        sqt.main(["--out", str(tmp_path), "--configs", "16_spp__blue_noise,no_such_config"])
    assert info.value.code == 2 and "no_such_config" in capsys.readouterr().err


@pytest.mark.core
def test_error_maps_show_each_configuration_against_the_reference(tmp_path):
    rng = np.random.default_rng(2)
    ref = rng.integers(0, 256, (48, 64, 3)).astype(np.uint8)
    noisy = ref.copy()
    noisy[10:20, 30:40] = 255 - noisy[10:20, 30:40]  # one bad patch
    err = sqt.abs_error(noisy, ref)
    assert err[:10].max() == 0 and err[10:20, 30:40].min() > 0 and err.max() <= 1.0
    assert err[10:20, 30:40].mean() == pytest.approx(
        np.abs(255 - 2 * ref[10:20, 30:40].astype(float)).mean() / 255
    )
    labels = ["16 spp, blue noise", "12 spp"]
    sheets = []
    for name, second in (("clean", ref), ("noisy", noisy)):
        base = tmp_path / name / "street"
        _fake_render(base / "reference_64spp", 0, ref, 100.0)
        for label, image in zip(labels, (ref, second)):
            _fake_render(base / f"{sqt._slug(label)}_r0", 0, image, 1.0)
        results = {"street": {label: {"psnr_db": 40.0} for label in labels}}
        args = types.SimpleNamespace(out=tmp_path / name, reference_spp=64, frame=0)
        sqt.error_maps(args, results, tmp_path / f"{name}.png", crop=16)
        sheets.append(read_rgb(tmp_path / f"{name}.png"))
    assert (
        sheets[0].shape == sheets[1].shape and sheets[0].shape[0] > 0.4 * sheets[0].shape[1]
    )  # 2 x 3 panels
    assert (sheets[0] != sheets[1]).any(axis=2).mean() > 0.002  # the bad patch shows in the error panels
