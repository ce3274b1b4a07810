"""Mitsuba ground truth honours the camera's near clip (``clip_start_m``) the way Cycles does:
nothing nearer than the plane z = clip_start is seen, the ray goes on to what lies behind it."""

from __future__ import annotations

import numpy as np
import pytest

from frameio import write_json

pytestmark = pytest.mark.mitsuba

W, H = 24, 16


def _scene(folder, near_z: float, far_z: float) -> None:
    """Two camera-facing squares covering the view: a small one near and a large one far."""

    def rect(name, z, half):
        return (
            f'  <shape type="rectangle" id="{name}">\n'
            f'    <transform name="to_world"><scale value="{half}"/><rotate x="1" angle="180"/>'
            f'<translate value="0 0 {z}"/></transform>\n'
            '    <bsdf type="diffuse"/>\n  </shape>\n'
        )

    (folder / "scene").mkdir(parents=True)
    (folder / "scene" / "scene.xml").write_text(
        '<scene version="3.0.0">\n' + rect("near", near_z, 5.0) + rect("far", far_z, 50.0) + "</scene>\n"
    )
    write_json(
        folder / "scene" / "materials.json",
        {
            "objects": {
                "near": {"instance_id": 1, "material_id": 1},
                "far": {"instance_id": 2, "material_id": 2},
            },
            "materials": {
                "1": {"base_color": [0.2, 0.2, 0.2], "nir_reflectance": 0.2},
                "2": {"base_color": [0.8, 0.8, 0.8], "nir_reflectance": 0.8},
            },
        },
    )


def _cam(clip_start_m: float) -> dict:
    f = 20.0
    return {
        "K": [[f, 0, W / 2 - 0.5], [0, f, H / 2 - 0.5], [0, 0, 1]],
        "width": W,
        "height": H,
        "world_from_camera": np.eye(4).tolist(),
        "clip_start_m": clip_start_m,
        "clip_end_m": 100.0,
    }


@pytest.mark.parametrize("clip_start, z_expected, instance", [(0.01, 0.5, 1), (1.0, 2.0, 2), (0.49, 0.5, 1)])
def test_ground_truth_starts_at_the_near_clip_plane(tmp_path, clip_start, z_expected, instance):
    from sensors.mitsuba.backend import use_variant
    from studio.mitsuba.camera_render import ground_truth_maps, resolve_rgb_variant

    use_variant(resolve_rgb_variant(None))
    import mitsuba as mi

    _scene(tmp_path, 0.5, 2.0)
    maps = ground_truth_maps(mi, tmp_path, _cam(clip_start))
    assert maps["mask"].all()
    np.testing.assert_allclose(maps["z_depth"], z_expected, rtol=1e-5)
    assert (maps["instance"] == instance).all()
    # ray distance stays the full distance from the camera centre, not from the clip plane
    K = np.array(_cam(clip_start)["K"])
    u, v = np.meshgrid(np.arange(W), np.arange(H))
    scale = np.sqrt(((u - K[0, 2]) / K[0, 0]) ** 2 + ((v - K[1, 2]) / K[1, 1]) ** 2 + 1)
    np.testing.assert_allclose(maps["ray_distance"], z_expected * scale, rtol=1e-5)
