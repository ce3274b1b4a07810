"""Cross-renderer check: ray casting the exported Mitsuba scene through camera.json at pixel
centres reproduces Blender's z_depth. Frames are rendered by Blender in a subprocess."""

from __future__ import annotations

import numpy as np
import pytest
from studio_runs import ROOT, ensure_dataset

from frameio import list_frames, load_frame

pytestmark = pytest.mark.mitsuba

RECIPES = sorted(p.stem for p in (ROOT / "scenes").glob("*.toml"))
"""Every shipped recipe (scenes/*.toml), new ones included."""
CASES = [(name, 2 if name == "indoor_room" else 1, 3, 80, 60) for name in RECIPES]


@pytest.fixture(scope="module")
def datasets(tmp_path_factory):
    root = tmp_path_factory.getbasetemp() / "studio_crossrender"
    return {name: ensure_dataset(root / name, name, count, seed, w, h) for name, count, seed, w, h in CASES}


@pytest.fixture(scope="module")
def mi():
    import mitsuba

    mitsuba.set_variant("scalar_rgb" if "llvm_ad_rgb" not in mitsuba.variants() else "llvm_ad_rgb")
    return mitsuba


def _raycast_z_depth(mi, frame):
    scene = mi.load_file(str(frame.path / "scene" / "scene.xml"))
    H, W = frame.height, frame.width
    u, v = np.meshgrid(np.arange(W, dtype=np.float64), np.arange(H, dtype=np.float64))
    K, M = frame.K, frame.world_from_camera
    d_cam = np.stack([(u - K[0, 2]) / K[0, 0], (v - K[1, 2]) / K[1, 1], np.ones_like(u)], -1).reshape(-1, 3)
    d_world = d_cam @ M[:3, :3].T
    scale = np.linalg.norm(d_world, axis=1)
    d_unit = (d_world / scale[:, None]).astype(np.float32)
    o = np.broadcast_to(M[:3, 3], d_unit.shape).astype(np.float32)
    ray = mi.Ray3f(
        mi.Point3f(*(mi.Float(o[:, i]) for i in range(3))),
        mi.Vector3f(*(mi.Float(d_unit[:, i]) for i in range(3))),
    )
    si = scene.ray_intersect(ray)
    t = np.array(si.t, dtype=np.float64)
    hit = np.array(si.is_valid()) & np.isfinite(t) & (t < frame.camera["clip_end_m"] * scale)
    return np.where(hit, t / scale, 0.0).reshape(H, W)  # t along a unit ray / |d| with d_z = 1 -> z


@pytest.mark.slow
@pytest.mark.parametrize("recipe", [c[0] for c in CASES])
def test_mitsuba_ray_cast_reproduces_blender_z_depth(datasets, mi, recipe):
    for folder in list_frames(datasets[recipe]):
        frame = load_frame(folder, fields=("z_depth", "mask"))
        z_mi = _raycast_z_depth(mi, frame)
        both = frame.mask & (z_mi > 0)
        assert (frame.mask == (z_mi > 0)).mean() > 0.99, "hit/no-hit disagree"
        rel = np.abs(z_mi[both] - frame.z_depth[both]) / frame.z_depth[both]
        assert np.median(rel) < 0.005, np.median(rel)
        assert (rel < 0.01).mean() >= 0.99, (rel < 0.01).mean()


def test_exported_scene_loads_with_camera_and_nir_bsdfs(datasets, mi):
    folder = list_frames(datasets["street"])[0]
    frame = load_frame(folder, fields=("z_depth", "mask"))
    scene = mi.load_file(str(folder / "scene" / "scene.xml"))
    sensor = scene.sensors()[0]
    assert tuple(sensor.film().size()) == (frame.width, frame.height)
    # the embedded sensor looks the same way as camera.json: its depth AOV matches ray distances
    integrator = mi.load_dict({"type": "aov", "aovs": "dd.y:depth"})
    img = np.array(mi.render(scene, integrator=integrator, spp=16))[..., 0]
    ray = load_frame(folder, fields=("ray_distance", "mask"))
    m = ray.mask & (img > 0)
    assert np.median(np.abs(img[m] - ray.ray_distance[m]) / ray.ray_distance[m]) < 0.02
    text = (folder / "scene" / "scene.xml").read_text()
    assert 'type="directional"' in text or 'type="constant"' in text  # the sun/sky in NIR units
    assert 'type="dielectric"' in text  # windows
