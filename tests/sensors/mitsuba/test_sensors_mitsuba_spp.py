"""Transient samples per sub-pixel (issue 30): left unset, a footprint gets 8192 paths (8-64 a
sub-pixel), the number the run records is the one it rendered, and at that budget two renderer
seeds agree far inside the SPAD's own shot noise."""

from __future__ import annotations

import numpy as np
import pytest

pytestmark = pytest.mark.mitsuba


def test_the_default_spp_follows_the_footprints_sub_pixels():
    from sensors.mitsuba.settings import PATHS_PER_FOOTPRINT, RenderSettings
    from sensors.preset import resolve_preset

    auto = RenderSettings()
    got = {name: auto.spp_for(resolve_preset(name).geometry.subpixels) for name in
           ("vl53l5cx_8x8", "vl53l5cx_4x4", "apple_lidar", "subvga_flash", "vlp16")}  # fmt: skip
    assert got == {"vl53l5cx_8x8": 32, "vl53l5cx_4x4": 8, "apple_lidar": 64, "subvga_flash": 64, "vlp16": 64}
    assert PATHS_PER_FOOTPRINT == 16 * 16 * 32
    assert RenderSettings(spp=64).spp_for(16) == 64 and RenderSettings(spp=3).spp_for(2) == 3  # given wins


def test_two_renderer_seeds_agree_at_the_default_budget(mi, tmp_path):
    from test_sensors_mitsuba_kernel_reuse import studio_like_frame

    from frameio import load_frame
    from sensors.mitsuba import rig
    from sensors.mitsuba.returns import render_returns
    from sensors.mitsuba.settings import RenderSettings
    from sensors.preset import resolve_preset

    preset = resolve_preset("vl53l5cx_8x8")
    frame = studio_like_frame(tmp_path, 0, parts=5, lamps=2, seed=3)
    b = preset.budget
    shapes, ambient = rig.load_frame_scene(rig.frame_scene_path(frame), b.wavelength_m, b.filter_bandwidth_m)
    world_from_camera = load_frame(frame, fields=()).world_from_camera
    settings = [RenderSettings(seed=seed) for seed in (0, 9)]
    runs = [render_returns(shapes, preset, world_from_camera, r, ambient_scene=ambient) for r in settings]
    assert [r.settings.spp for r in runs] == [32, 32]  # what was rendered, not None
    signal = np.stack([r.transient.sum(axis=-1).ravel() for r in runs])
    seen = signal.min(axis=0) > 0
    assert seen.sum() >= 32  # most zones see the room
    spread = np.abs(signal[0, seen] - signal[1, seen]) / signal[:, seen].mean(axis=0)
    # measured on six exported rooms: 0.15 % (median) between seeds; the SPAD's shot noise on the
    # same zones is about 6 %
    assert np.median(spread) < 0.01, np.median(spread)


def test_the_spp_benchmark_measures_both_spreads(mi, tmp_path):
    """`python -m bench.transient_spp` on one small exported frame (a dot LiDAR: the room is beyond
    the VL53L5CX's range): every spp row and the SPAD row come back with zones and finite spreads,
    and fewer samples spread more."""
    import json

    from test_sensors_mitsuba_kernel_reuse import studio_like_frame

    from bench import transient_spp

    data = tmp_path / "data"
    studio_like_frame(data, 0, parts=5, lamps=2, seed=3)
    code = transient_spp.main(
        [str(data), "--sensor", "apple_lidar", "--spp", "1,16", "--frames", "1", "--seeds", "3",
         "--reference-spp", "32", "--out", str(tmp_path / "out")]
    )  # fmt: skip
    assert code == 0
    result = json.loads((tmp_path / "out" / "transient_spp.json").read_text())
    low, high = result["render"]["1"], result["render"]["16"]
    assert low["zones"] == high["zones"] >= 32 and result["spad"]["zones"] > 0
    assert low["signal_std_pct_median"] > high["signal_std_pct_median"] > 0
    assert np.isfinite(result["spad"]["range_std_mm_median"])
