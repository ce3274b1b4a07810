"""`dtof simulate` on a real studio frame (tabletop recipe rendered by Blender in a subprocess):
sensor depth agrees with the frame's Cycles z-depth where the target is bright, single and diffuse.

Layer `blender`: the frame is rendered with bpy (in a subprocess, tests/helpers/studio_runs.py);
the sensor side runs Mitsuba in this process.
"""

from __future__ import annotations

import json

import numpy as np
import pytest

from frameio import read_exr, read_png16

pytestmark = [pytest.mark.blender, pytest.mark.slow]


@pytest.fixture(scope="module")
def studio_frame(tmp_path_factory):
    from studio_runs import ensure_dataset

    root = ensure_dataset(
        tmp_path_factory.getbasetemp() / "sensors_tabletop_96x72",
        recipe="tabletop",
        count=1,
        width=96,
        height=72,
        samples=2,
    )
    return root / "000000"


def _diffuse_mask(frame):
    mats = json.loads((frame / "scene" / "materials.json").read_text())["materials"]
    ids = [int(k) for k, v in mats.items() if v["mitsuba_bsdf"] == "diffuse"]
    return np.isin(read_png16(frame / "material_id.png"), ids)


@pytest.mark.parametrize(
    ("preset", "mode"), [("vl53l5cx_8x8", "transient"), ("vl53l5cx_8x8", "ray"), ("apple_lidar", "ray")]
)
def test_sensor_depth_matches_studio_ground_truth(studio_frame, preset, mode):
    from frameio import read_measurement
    from sensors.estimate import STATUS_VALID
    from sensors.mitsuba.settings import RenderSettings
    from sensors.simulate import SimulationOptions, simulate_frame

    opts = SimulationOptions(render=RenderSettings(mode=mode, spp=16), ambient_irradiance_w_m2=0.05)
    d = read_measurement(simulate_frame(studio_frame, preset, opts, overwrite=True))
    gt = read_exr(studio_frame / "z_depth.exr")
    good_zone = (
        (d["nb_target_detected"] == 1)
        & (d["target_status"][..., 0] == STATUS_VALID)
        & (d["target_signal_counts"][..., 0] > 200)
    )
    uv = d["target_pixel_uv"][..., 0, :][good_zone]
    uv = uv[np.all(np.isfinite(uv), axis=1)]
    u, v = np.floor(uv[:, 0] + 0.5).astype(int), np.floor(uv[:, 1] + 0.5).astype(int)
    inside = (u >= 0) & (u < gt.shape[1]) & (v >= 0) & (v < gt.shape[0])
    u, v = u[inside], v[inside]
    keep = _diffuse_mask(studio_frame)[v, u] & (gt[v, u] > 0) & (d["depth"][v, u] > 0)
    assert keep.sum() >= 20
    rel = np.abs(d["depth"][v, u][keep] - gt[v, u][keep]) / gt[v, u][keep]
    assert np.median(rel) < 0.03  # the calibrated unit errs by 1-3 % (Table 19 allows 5 %)


@pytest.fixture(scope="module")
def distorted_frame(tmp_path_factory):
    from studio_runs import ROOT, run_render

    root = tmp_path_factory.mktemp("sensors_distorted")
    text = (
        (ROOT / "scenes" / "tabletop.toml")
        .read_text()
        .replace("[camera]\n", "[camera]\nk1 = -0.2\nk2 = 0.03\n", 1)
    )
    (root / "lens.toml").write_text(text)
    args = ["--recipe", str(root / "lens.toml"), "--count", "1", "--out", str(root / "ds"), "--width", "96"]
    proc = run_render([*args, "--height", "72", "--samples", "2", "--no-denoise", "--threads", "2"])
    assert proc.returncode == 0, proc.stderr[-3000:]
    return root / "ds" / "000000"


def test_sensor_points_land_on_the_distorted_pixels(distorted_frame):
    """The projection into a lens-distorted camera uses camera.json's distortion: the sensor depth
    agrees with the distorted ground truth better than a pinhole projection of the same points."""
    from frameio import read_camera, read_measurement
    from frameio.lens import pixel_to_normalized, undistort_normalized
    from sensors.mitsuba.settings import RenderSettings
    from sensors.simulate import SimulationOptions, simulate_frame

    cam = read_camera(distorted_frame)
    assert cam.distortion[0] == -0.2
    opts = SimulationOptions(render=RenderSettings(mode="ray", spp=4), ambient_irradiance_w_m2=0.05)
    d = read_measurement(simulate_frame(distorted_frame, "apple_lidar", opts, overwrite=True))
    assert d["camera_distortion"].tolist() == cam.distortion.tolist()
    gt = read_exr(distorted_frame / "z_depth.exr")
    h, w = gt.shape
    v, u = np.nonzero(d["depth"] > 0)
    keep = gt[v, u] > 0
    u, v, z = u[keep], v[keep], d["depth"][v[keep], u[keep]]
    rel = np.abs(z - gt[v, u]) / gt[v, u]
    # where a pinhole projection would have put the same points (distortion ignored)
    x, y, _ = undistort_normalized(*pixel_to_normalized(u, v, cam.K), cam.distortion)
    up = np.rint(cam.K[0, 0] * x + cam.K[0, 2]).astype(int)
    vp = np.rint(cam.K[1, 1] * y + cam.K[1, 2]).astype(int)
    ok = (up >= 0) & (up < w) & (vp >= 0) & (vp < h)
    ok &= gt[np.clip(vp, 0, h - 1), np.clip(up, 0, w - 1)] > 0
    rel_pin = np.abs(z[ok] - gt[vp[ok], up[ok]]) / gt[vp[ok], up[ok]]
    assert len(rel) >= 100 and np.median(rel) < 0.03
    # off by more than 2 %: 2 % of the points against 16 % for the pinhole projection (tabletop on a
    # wood floor, k1 = -0.2; 4 % against 28 % on the earlier painted floor); a 5 % cut counted only
    # the few depth edges of the frame, and the median (0.33 % against 0.67 % here) mostly the
    # smooth table and floor, where a misplaced point changes depth little: both depend on the
    # framing more than on the projection
    assert np.median(rel) < np.median(rel_pin)
    assert (rel > 0.02).mean() < 0.5 * (rel_pin > 0.02).mean()
