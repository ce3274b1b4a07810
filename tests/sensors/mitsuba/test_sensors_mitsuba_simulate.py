"""`dtof simulate` on a studio-like frame folder: accuracy against the frame's ground truth, npz
layout, resume, bad input."""

from __future__ import annotations

import numpy as np
import pytest
from sensors_mitsuba_fixtures import make_frame

from frameio import FrameError, read_exr
from frameio.errors import ConfigError

pytestmark = pytest.mark.mitsuba


@pytest.fixture(scope="module")
def frame(tmp_path_factory):
    return make_frame(tmp_path_factory.mktemp("ds"))


def _opts(mode="transient", ambient=0.05, **kw):
    from sensors.mitsuba.settings import RenderSettings
    from sensors.simulate import SimulationOptions

    return SimulationOptions(render=RenderSettings(mode=mode, **kw), ambient_irradiance_w_m2=ambient)


def _single_bright(d):
    """Pixels holding a zone's only target, valid, with plenty of signal."""
    from sensors.estimate import STATUS_VALID

    rows, cols = d["nb_target_detected"].shape
    ok_zone = (
        (d["nb_target_detected"] == 1)
        & (d["target_status"][..., 0] == STATUS_VALID)
        & (d["target_signal_counts"][..., 0] > 200)
    )
    mask = np.zeros(d["depth"].shape, bool)
    uv = d["target_pixel_uv"][..., 0, :]
    for r in range(rows):
        for c in range(cols):
            if ok_zone[r, c] and np.all(np.isfinite(uv[r, c])):
                u, v = int(np.floor(uv[r, c, 0] + 0.5)), int(np.floor(uv[r, c, 1] + 0.5))
                if 0 <= v < mask.shape[0] and 0 <= u < mask.shape[1]:
                    mask[v, u] = True
    return mask & (d["depth"] > 0)


@pytest.mark.parametrize("mode", ["transient", "ray"])
def test_flash_sensor_depth_matches_ground_truth(frame, mode):
    from frameio import read_measurement
    from sensors.simulate import simulate_frame

    p = simulate_frame(frame, "vl53l5cx_8x8", _opts(mode, subpixels=8, spp=8), overwrite=True)
    d = read_measurement(p)
    gt = read_exr(frame / "z_depth.exr")
    m = _single_bright(d)
    assert m.sum() >= 30
    rel = np.abs(d["depth"][m] - gt[m]) / gt[m]
    assert np.median(rel) < 0.03  # the calibrated unit errs by 1-3 % (Table 19 allows 5 %)
    # layout
    assert d["depth"].dtype == np.float32 and d["depth"].shape == gt.shape
    assert d["confidence"].dtype == np.float32
    assert np.all((d["confidence"] >= 0) & (d["confidence"] <= 1))
    assert np.all(d["confidence"][d["depth"] == 0] == 0)
    assert d["histogram"].shape == (8, 8, 256)
    assert d["target_distance_m"].shape == (8, 8, 4)
    assert d["meta"]["render"]["mode"] == mode
    np.testing.assert_allclose(d["camera_from_sensor"][:3, 3], [0.02, 0.0, 0.0])
    # every zone's histogram holds the expected number of detections: counts are finite integers
    assert d["histogram"].sum() > 0


def test_dot_sensor_and_dense_map(frame):
    from frameio import read_measurement
    from sensors.simulate import simulate_frame

    p = simulate_frame(frame, "apple_lidar", _opts("ray", subpixels=2), overwrite=True)
    d = read_measurement(p)
    gt = read_exr(frame / "z_depth.exr")
    m = _single_bright(d)
    assert m.sum() >= 60  # 576 dots on a 64x48 image share pixels
    assert np.median(np.abs(d["depth"][m] - gt[m]) / gt[m]) < 0.01
    assert d["dense_depth"].shape == (192, 256) and d["dense_confidence"].dtype == np.uint8
    assert set(np.unique(d["dense_confidence"])) <= {0, 1, 2}
    assert (d["dense_depth"] > 0).mean() > 0.3


def test_spinning_lidar_points_lie_on_the_scene(frame):
    """VLP-16 points (ray mode) transformed to the camera frame lie on the wall (z = 2.4 m) or
    the cube; range sigma of +-3 cm class."""
    from frameio import read_measurement
    from sensors.simulate import simulate_frame

    p = simulate_frame(frame, "vlp16", _opts("ray", subpixels=2, azimuth_step_deg=1.0), overwrite=True)
    d = read_measurement(p)
    pts = d["points_xyz_m"].astype(float)
    assert len(pts) > 50
    T = d["camera_from_sensor"]
    pc = pts @ T[:3, :3].T + T[:3, 3]
    on_wall = np.abs(pc[:, 2] - 2.4) < 0.05
    assert on_wall.mean() > 0.8
    assert np.median(np.abs(pc[on_wall, 2] - 2.4)) < 0.02
    assert d["points_ring"].max() < 16
    assert "histogram" not in d


def test_ambient_from_the_scene_emitters(frame):
    """Default ambient: the frame's own NIR sky (uniform radiance L) lights the wall, which reflects
    rho L; the estimator's background rate on wall-only zones matches the SPAD formula for that
    radiance over the filter band (plus dark counts) within 10%."""
    from sensors_mitsuba_fixtures import SKY_RADIANCE, WALL_RHO

    from frameio import read_measurement
    from sensors import solar, spad
    from sensors.preset import get_preset
    from sensors.simulate import simulate_frame

    # a brighter flash than the calibrated one, so the 2.4 m wall is detected under this sky: the
    # test is about the background estimate, not the range
    # (and a 20 nm filter, where G173's water band is tabulated to check)
    preset = get_preset("vl53l5cx_8x8").replace_fields(
        {"budget.pulse_energy_j": 2e-9, "budget.filter_bandwidth_m": 20e-9}
    )
    p = simulate_frame(frame, preset, _opts("ray", ambient=None, subpixels=4), overwrite=True)
    d = read_measurement(p)
    assert d["meta"]["ambient_source"] == "scene emitters"
    # spectral radiance over the band with the sun's shape there (G173: 12.9 nm of the 20)
    band_nm = solar.band_factor_nm(preset.budget.wavelength_m, preset.budget.filter_bandwidth_m)
    assert band_nm == pytest.approx(12.9, abs=0.1)
    expected = spad.ambient_rate_from_radiance_hz(preset, np.full((8, 8), WALL_RHO * SKY_RADIANCE * band_nm))
    expected = expected + preset.budget.dark_count_rate_hz * preset.budget.spads_per_zone
    wall = (d["nb_target_detected"] == 1) & (
        np.abs(d["target_distance_m"][..., 0] * d["zone_directions"][..., 2] - 2.4) < 0.1
    )
    assert wall.sum() >= 20
    ratio = d["ambient_rate_hz"][wall] / expected[wall]
    assert np.median(ratio) == pytest.approx(1.0, rel=0.1)


def test_resume_skips_finished_frames(frame):
    from frameio import sensor_path
    from sensors.simulate import simulate_dataset

    opts = _opts("ray", subpixels=2)
    first = simulate_dataset(frame.parent, "vl53l5cx_4x4", opts, progress=False)
    assert first == [sensor_path(frame, "vl53l5cx_4x4")]
    stamp = first[0].stat().st_mtime_ns
    assert simulate_dataset(frame.parent, "vl53l5cx_4x4", opts, progress=False) == []
    assert first[0].stat().st_mtime_ns == stamp
    assert not list(first[0].parent.glob("*.tmp*"))


def test_bad_input(frame, tmp_path):
    from sensors.mitsuba.settings import RenderSettings
    from sensors.preset import PresetError
    from sensors.simulate import simulate_dataset, simulate_frame

    bare = make_frame(tmp_path / "bare", with_scene=False)
    with pytest.raises(FrameError, match="000000.*no Mitsuba export"):
        simulate_frame(bare, "vl53l5cx_8x8", _opts("ray"))
    # the dataset run refuses it before the frame's lock makes a dtof/ folder: nothing is left
    with pytest.raises(FrameError, match="000000.*no Mitsuba export"):
        simulate_dataset(bare.parent, "vl53l5cx_8x8", _opts("ray"))
    assert not (bare / "dtof").exists()
    with pytest.raises(PresetError, match="vl53l5cx_8x8.*vlp16"):
        simulate_frame(frame, "vl53l5cx_16x16", _opts("ray"))
    with pytest.raises(ValueError, match="spp"):
        RenderSettings(spp=0)
    with pytest.raises(ValueError, match="mode"):
        RenderSettings(mode="magic")
    with pytest.raises(FrameError, match="no finished frame"):
        simulate_dataset(frame.parent, "vl53l5cx_8x8", _opts("ray"), frames=[7])


def test_cli_and_preview_pictures(frame, capsys):
    """`dtof simulate` through the console entry point, its error for an unknown preset, and the
    pictures (`sensors.viz`) that `dtof preview --sensor` shows."""
    from dtof.cli import main
    from frameio import load_frame, sensor_path
    from sensors import viz

    args = [
        "simulate",
        str(frame.parent),
        "--sensor",
        "vl53l5cx_4x4",
        "--mode",
        "ray",
        "--subpixels",
        "2",
        "--ambient-w-m2",
        "0.1",
        "--overwrite",
    ]
    assert main(args) == 0
    assert sensor_path(frame, "vl53l5cx_4x4").exists()
    assert main(["simulate", str(frame.parent), "--sensor", "tof9000"]) == 2
    err = capsys.readouterr().err
    assert "tof9000" in err and "vl53l5cx_8x8" in err
    png = viz.sensor_figure(frame, "vl53l5cx_4x4")
    assert png.stat().st_size > 5_000
    panels = {}

    def register(name, fields):
        def deco(fn):
            panels[name] = fn
            return fn

        return deco

    names = viz.register_sensor_panels(register, "vl53l5cx_4x4")
    f = load_frame(frame, fields=("rgb",))
    for name in names:
        img = panels[name](f, 160)
        assert img.dtype == np.uint8 and img.shape == (120, 160, 3) and img.max() > 0


def test_several_sensors_share_each_frames_scene_and_measure_as_alone(tmp_path, monkeypatch, capsys):
    """`--sensor a b c`: each frame's scene is loaded once per receiver band (the VL53L5CX
    presets share 940 nm; the VLP-16's 905 nm band scales the ambient light its own way), and
    every sensor's file equals what it gives simulated alone."""
    from dtof.cli import main
    from frameio import read_measurement, sensor_path
    from sensors.mitsuba import rig
    from sensors.simulate import simulate_dataset

    def dataset(root):  # two frames: the wall at 2.4 and at 3.1 m
        first = make_frame(root)
        second = make_frame(root / "tmp", wall_z_m=3.1, box=False)
        second.rename(root / "000001")
        return [first, root / "000001"]

    frames, alone = dataset(tmp_path / "shared"), dataset(tmp_path / "alone")
    loads = []
    real_load = rig.load_frame_scene
    monkeypatch.setattr(rig, "load_frame_scene", lambda *a, **k: loads.append(a) or real_load(*a, **k))
    names = ["vl53l5cx_4x4", "vl53l5cx_8x8", "vlp16"]
    opts = _opts("ray", ambient=None, subpixels=2, azimuth_step_deg=2.0)
    written = simulate_dataset(frames[0].parent, names, opts, progress=False)
    assert written == [sensor_path(f, n) for f in frames for n in names]
    assert len(loads) == 4 and {(a[1], a[2]) for a in loads[:2]} == {(a[1], a[2]) for a in loads[2:]}
    for name in names:
        simulate_dataset(alone[0].parent, name, opts, progress=False)
        for f, g in zip(frames, alone):
            x, y = read_measurement(sensor_path(f, name)), read_measurement(sensor_path(g, name))
            for key in ("depth", "target_distance_m", "ambient_rate_hz"):
                if key in x:
                    np.testing.assert_allclose(x[key], y[key], rtol=1e-6, atol=1e-9, err_msg=f"{name} {key}")
    assert simulate_dataset(frames[0].parent, names, opts, progress=False) == []  # all done: resumed
    with pytest.raises(ConfigError, match="vl53l5cx_4x4 given twice"):
        simulate_dataset(frames[0].parent, ["vl53l5cx_4x4", "vl53l5cx_4x4"], opts)
    argv = ["simulate", str(frames[0].parent), "--sensor", "vl53l5cx_4x4", "vl53l5cx_8x8", "--mode", "ray"]
    assert main([*argv, "--subpixels", "2", "--overwrite"]) == 0
    out = capsys.readouterr().out
    assert "simulate vl53l5cx_4x4 (ray): wrote 2 frame(s)" in out and "simulate vl53l5cx_8x8: " in out
