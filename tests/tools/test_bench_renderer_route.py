"""bench/renderer_route.py: the equal-noise fit, the summary of finished renders, table and plot (no
rendering: the renders are fake frame folders with manifests, which the bench reuses)."""

from __future__ import annotations

import json
import math
import types

import numpy as np
import pytest

from bench import renderer_route as rr
from frameio import write_rgb


@pytest.mark.core
def test_equal_noise_recovers_a_monte_carlo_law_with_a_floor():
    a, c = 4000.0, 0.5  # MSE(n) = a / n + c, time 2 s + 0.01 s per sample
    points = [
        {"spp": n, "psnr_db": rr.psnr_from_mse(a / n + c), "total_s": 2.0 + 0.01 * n} for n in (16, 64, 256)
    ]
    target = rr.psnr_from_mse(a / 1000.0 + c)  # what 1000 samples give
    fit = rr.equal_noise(points, target)
    assert fit["spp"] == pytest.approx(1000.0, rel=1e-3)
    assert fit["total_s"] == pytest.approx(12.0, abs=0.01)
    assert fit["floor_psnr_db"] == pytest.approx(rr.psnr_from_mse(c), abs=0.01)
    below_floor = rr.equal_noise(points, rr.psnr_from_mse(c) + 1.0)
    assert below_floor["spp"] is None and below_floor["total_s"] is None


@pytest.mark.core
def test_equal_noise_without_a_floor_uses_the_pure_inverse_law():
    points = [{"spp": n, "psnr_db": rr.psnr_from_mse(800.0 / n), "total_s": float(n)} for n in (16, 64)]
    fit = rr.equal_noise(points, rr.psnr_from_mse(800.0 / 400.0))
    assert fit["floor_mse"] == pytest.approx(0.0, abs=1e-9)
    assert fit["spp"] == pytest.approx(400.0, rel=1e-3)


def _fake_render(folder, rgb, total_s):
    (folder / "000000").mkdir(parents=True)
    write_rgb(folder / "000000" / "rgb.png", rgb)
    timings = {"render": total_s - 1.0, "sample": 0.1, "total": total_s}
    (folder / "manifest.jsonl").write_text(
        json.dumps({"frame": "000000", "status": "ok", "timings_s": timings}) + "\n"
    )


@pytest.mark.core
def test_measure_scores_each_renderer_against_its_own_reference(tmp_path):
    rng = np.random.default_rng(0)
    base = tmp_path / "street"
    refs = {}
    for renderer, offset in (("cycles", 0), ("mitsuba", 40)):  # the renderers converge to other images
        refs[renderer] = rng.integers(60, 190, (24, 32, 3)).astype(np.uint8) + offset
        _fake_render(base / f"{renderer}_reference_64spp", refs[renderer], 500.0)
    for route, counts in rr.SPP.items():
        ref = refs[rr.REFERENCE[route]]
        for n in counts:
            noise = rng.normal(0.0, 40.0 / math.sqrt(n), ref.shape)
            rgb = np.clip(ref + noise, 0, 255).astype(np.uint8)
            _fake_render(base / f"{route}_{n}spp", rgb, 1.0 + n / 8)
    args = types.SimpleNamespace(
        out=tmp_path, recipes=["street"], frame=0, reference_spp=64, width=32, height=24
    )
    results = rr.measure(args)
    cycles, mitsuba = results["street"]["cycles"], results["street"]["mitsuba"]
    assert [p["spp"] for p in mitsuba] == list(rr.SPP["mitsuba"])
    assert all(20.0 < p["psnr_db"] < 45.0 for p in cycles + mitsuba)  # a 40-level offset would read ~16 dB
    assert [p["total_s"] for p in mitsuba] == [1.0 + n / 8 - 0.1 for n in rr.SPP["mitsuba"]]
    assert mitsuba[0]["psnr_db"] < mitsuba[-1]["psnr_db"]
    eq = results["street"]["mitsuba_at_cycles_default_psnr"]
    assert eq["spp"] == pytest.approx(16.0, rel=0.35)  # same noise law as Cycles' 16 spp point
    assert [p["spp"] for p in results["street"]["mitsuba_oidn"]] == list(rr.SPP["mitsuba_oidn"])
    assert all(
        20.0 < p["psnr_db"] < 45.0 for p in results["street"]["mitsuba_oidn"]
    )  # vs Mitsuba's reference
    text = rr.table(results)
    assert text.count("\n") == 2 and "| street |" in text
    rr.plot(results, tmp_path / "route.png", 32, 24)
    assert (tmp_path / "route.png").stat().st_size > 10_000
