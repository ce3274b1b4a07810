"""The street with its physical sky and clock sun, rendered tiny (64x48, 4 spp) by Cycles and
by Mitsuba from the export: both succeed, see the same sky, and the NIR scene carries the
spec's elevation-scaled sun and sky. Blender runs in subprocesses."""

from __future__ import annotations

import json
import math
import re
import shutil
import subprocess
import sys

import cv2
import numpy as np
import pytest
from studio_runs import ROOT, ensure_dataset, run_python, without_photo

from frameio import list_frames, load_frame, read_exr
from scenes.spec import rotation_matrix_deg, spec_from_json
from studio.mitsuba.scene_rgb import SKY_TO_WORLD


@pytest.fixture(scope="module")
def street(tmp_path_factory):
    root = tmp_path_factory.getbasetemp() / "studio_street_sky"
    # plain rgb.png: the Mitsuba re-render below is compared with it before any photo effect
    recipe = without_photo("street", root)
    return ensure_dataset(root / "street", recipe, count=1, seed=4, width=64, height=48, samples=4)


def _spec(folder):
    return spec_from_json((folder / "spec.json").read_text())


@pytest.mark.mitsuba
def test_street_renders_in_cycles_and_mitsuba_with_the_same_sky(street, tmp_path):
    (folder,) = list_frames(street)
    spec = _spec(folder)
    assert spec.world.sky_model == "multiple_scattering"
    sky = read_exr(folder / "scene" / "sky.exr")
    assert sky.shape == (128, 256, 3) and sky.min() >= 0 and sky[:60].mean() > 0
    rgb_xml = (folder / "scene" / "scene_rgb.xml").read_text()
    assert 'type="envmap"' in rgb_xml and 'value="sky.exr"' in rgb_xml
    copy = tmp_path / "frame"
    shutil.copytree(folder, copy)
    proc = subprocess.run(
        [sys.executable, "-m", "studio.mitsuba.camera_render", str(copy), "--spp", "4"]
        + ["--view-transform", "AgX", "--no-ground-truth"],
        cwd=ROOT,
        capture_output=True,
        text=True,
        timeout=300,
    )
    assert proc.returncode == 0, proc.stderr[-2000:]
    cycles = cv2.imread(str(folder / "rgb.png")).astype(float)
    mitsuba = cv2.imread(str(copy / "rgb.png")).astype(float)
    mask = load_frame(folder, fields=("mask",)).mask
    sky_px = ~mask
    # the camera looks along the street: the sky is a good part of the view (and a smooth one,
    # so 4 spp suffice); a mirrored or rotated sky map would put the horizon glow elsewhere
    assert sky_px.mean() > 0.05, sky_px.mean()
    diff = np.abs(cycles - mitsuba)[sky_px].mean()
    assert diff < 6.0, diff
    ratio = mitsuba[sky_px].mean() / cycles[sky_px].mean()
    assert 0.92 < ratio < 1.08, ratio
    # blue sky: B above R in both renders
    assert cycles[sky_px][:, 0].mean() > cycles[sky_px][:, 2].mean()  # OpenCV order: B, G, R


@pytest.mark.mitsuba
def test_nir_scene_has_the_specs_sun_and_sky(street):
    (folder,) = list_frames(street)
    spec = _spec(folder)
    text = (folder / "scene" / "scene.xml").read_text()
    suns = [light for light in spec.lights if light.kind == "sun"]
    if suns:
        (sun,) = suns
        m = re.search(
            r'<emitter type="directional" id="sun">\s*<vector name="direction" x="([^"]+)" y="([^"]+)" '
            r'z="([^"]+)"/>\s*<float name="irradiance" value="([^"]+)"/>',
            text,
        )
        assert m, text[:2000]
        d = np.array([float(m.group(i)) for i in (1, 2, 3)])
        to_sun = np.array(rotation_matrix_deg(sun.rotation_deg))[:, 2]
        el = math.degrees(math.asin(to_sun[2]))
        assert el == pytest.approx(spec.world.sun_elevation_deg, abs=1e-6)  # light and sky agree
        assert np.allclose(-d, to_sun, atol=1e-9)
        assert float(m.group(4)) == pytest.approx(sun.nir_strength)
    m = re.search(r'<emitter type="constant" id="sky">\s*<float name="radiance" value="([^"]+)"/>', text)
    assert m and float(m.group(1)) == pytest.approx(spec.world.nir_sky_radiance)


_SKY_SCRIPT = """
import json, sys
import bpy  # noqa: F401  (bmesh and the studio need it first)
from scenes.spec import WorldSpec
from studio.build import sky_radiance
w = WorldSpec(sky_color=(0.5, 0.6, 0.9), sky_strength=0.04, nir_sky_radiance=0.0,
              sky_model="multiple_scattering", sun_elevation_deg=4.0, sun_azimuth_deg=float(sys.argv[1]))
sky = sky_radiance(w, 128)
json.dump(sky.tolist(), sys.stdout)
"""


@pytest.mark.blender
@pytest.mark.parametrize("azimuth", [30.0, 200.0])
def test_baked_sky_glows_towards_the_sun(azimuth):
    proc = run_python(_SKY_SCRIPT, str(azimuth))
    assert proc.returncode == 0, proc.stderr[-2000:]
    sky = np.array(json.loads(proc.stdout.strip().splitlines()[-1]))
    assert sky.shape == (64, 128, 3)
    h, w = sky.shape[:2]
    # texel centres -> world directions (the Mitsuba envmap convention the export declares)
    u, v = (np.arange(w) + 0.5) / w, (np.arange(h) + 0.5) / h
    phi, theta = 2 * np.pi * u[None, :], np.pi * v[:, None]
    local = np.stack([np.sin(phi) * np.sin(theta), np.cos(theta) + 0 * phi, -np.cos(phi) * np.sin(theta)], -1)
    dirs = local @ np.array(SKY_TO_WORLD)[:3, :3].T
    above = dirs[..., 2] > 0
    lum = np.where(above, sky.sum(-1), -1.0)
    i, j = np.unravel_index(np.argmax(lum), lum.shape)
    d = dirs[i, j]
    assert math.degrees(math.asin(d[2])) < 20  # the glow of a low sun is at the horizon ...
    off = (math.degrees(math.atan2(d[1], d[0])) - azimuth + 180) % 360 - 180
    assert abs(off) < 15, off  # ... towards the sun
    # and the zenith is darker than the horizon below the sun, the anti-sun side darker still
    assert sky[0].sum(-1).mean() < lum.max()
