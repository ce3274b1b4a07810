"""Capture models and framing (scenes/camera_pose.py): poses stay in their model's ranges, views
that one surface fills are rare (by the ray grid, no Blender), bad ranges are refused by key."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest

from scenes.camera_pose import CAPTURE_MODELS, _object_boxes, surface_share
from scenes.recipe import load_recipe
from scenes.sample import sample
from scenes.schema import RecipeError
from scenes.spec import spec_to_json

pytestmark = pytest.mark.core

ROOT = Path(__file__).resolve().parents[2]
SEEDS = range(200)
CAPTURE = {"indoor_room": "phone", "office": "phone", "kitchen": "phone", "street": "car"}


def _pose(spec):
    M = np.array(spec.camera.world_from_camera)
    R, f = M[:3, :3], M[:3, 2]
    pitch = math.degrees(math.asin(f[2]))
    right = np.cross(f, [0.0, 0.0, 1.0])
    right /= np.linalg.norm(right)
    roll = math.degrees(math.atan2(float(R[:, 0] @ np.cross(f, right)), float(R[:, 0] @ right)))
    c = spec.camera
    vfov = 2 * math.degrees(math.atan(math.tan(math.radians(c.hfov_deg) / 2) * c.height / c.width))
    share = surface_share(M[:3, 3], R, c.hfov_deg, vfov, _object_boxes(spec.objects))
    return M[2, 3], pitch, roll, share


@pytest.mark.parametrize("name", sorted(CAPTURE))
def test_capture_model_poses_stay_in_range_and_one_surface_views_are_rare(name):
    recipe = load_recipe(ROOT / "scenes" / f"{name}.toml")
    model = CAPTURE_MODELS[CAPTURE[name]]
    assert recipe.get("camera", "capture") == CAPTURE[name]
    poses = np.array([_pose(sample(recipe, 0, i)) for i in SEEDS])
    z, pitch, roll, share = poses.T
    assert z.min() >= model["height_m"][0] - 1e-9 and z.max() <= model["height_m"][1] + 1e-9
    lo, hi = model["pitch_deg"]
    assert pitch.min() >= lo - 1e-6 and pitch.max() <= hi + 1e-6
    assert np.abs(roll).max() <= model["roll_deg"][1] + 1e-6
    if CAPTURE[name] == "phone":
        # "mostly -30..+10 deg" (aimed cameras are clipped to that range: 1e-6 for the rounding)
        assert np.mean((pitch >= -30 - 1e-6) & (pitch <= 10 + 1e-6)) >= 0.85
    assert np.mean(share > 0.6) <= 0.05


def test_tabletop_views_are_not_one_surface_either():
    recipe = load_recipe(ROOT / "scenes" / "tabletop.toml")
    share = np.array([_pose(sample(recipe, 0, i))[3] for i in SEEDS])
    assert np.mean(share > 0.6) <= 0.05


def _floor_class(spec) -> str:
    floor = next(o for o in spec.objects if o.role == "floor")
    name = next(m.name for m in spec.materials if m.material_id == floor.material_id)
    return name.split("_", 1)[1]  # m<id>_<class>


def test_the_table_stands_on_a_floor_not_on_the_walls_paint():
    recipe = load_recipe(ROOT / "scenes" / "tabletop.toml")
    classes = [_floor_class(sample(recipe, 0, i)) for i in SEEDS]
    assert set(classes) == {"wood", "tile", "carpet"}, classes
    # a recipe without floor_material keeps the wall's class for the floor (SAME)
    plain = load_recipe(ROOT / "tests" / "data" / "tabletop_diffuse.toml")
    assert {_floor_class(sample(plain, 0, i)) for i in range(5)} == {"paint"}


def _room(tmp_path, camera: str) -> Path:
    text = (ROOT / "scenes" / "indoor_room.toml").read_text()
    text = text.replace('capture = "phone"', camera, 1)
    path = tmp_path / "r.toml"
    path.write_text(text)
    return path


def test_robot_capture_model(tmp_path):
    recipe = load_recipe(_room(tmp_path, 'capture = "robot"'))
    poses = np.array([_pose(sample(recipe, 1, i)) for i in range(60)])
    assert poses[:, 0].min() >= 0.3 - 1e-9 and poses[:, 0].max() <= 1.0 + 1e-9
    assert poses[:, 1].min() >= -30 - 1e-6 and poses[:, 1].max() <= 15 + 1e-6


def test_same_seed_same_spec_with_the_capture_model():
    recipe = load_recipe(ROOT / "scenes" / "indoor_room.toml")
    a = spec_to_json(sample(recipe, 5, 3))
    assert a == spec_to_json(sample(load_recipe(ROOT / "scenes" / "indoor_room.toml"), 5, 3))


@pytest.mark.parametrize(
    "camera,key,words",
    [
        ('capture = "drone"', "camera.capture", "must be one of"),
        ('capture = "phone"\nheight_m = {uniform = [1.5, 1.3]}', "camera.height_m", "exceeds upper bound"),
        ('capture = "phone"\nheight_m = {uniform = [0.2, 1.5]}', "camera.height_m", "phone capture model"),
        ('capture = "custom"\nheight_m = -0.3\npitch_deg = 0.0', "camera.height_m", "out of range"),
        ('capture = "phone"\nmax_surface_fraction = 1.5', "camera.max_surface_fraction", "out of range"),
    ],
)
def test_bad_capture_input_names_the_key(tmp_path, camera, key, words):
    path = _room(tmp_path, camera)
    with pytest.raises(RecipeError) as info:
        load_recipe(path)
    msg = str(info.value)
    assert msg.startswith(f"{path}: {key}") and words in msg, msg


def _sky_share(spec) -> float:
    """Share of a 16x12 ray grid across the view that hits no object box (sky), by the ray grid."""
    from scenes.camera_pose import ray_box_first

    c = spec.camera
    M = np.array(c.world_from_camera)
    vfov = 2 * math.degrees(math.atan(math.tan(math.radians(c.hfov_deg) / 2) * c.height / c.width))
    tx = np.tan(np.radians(c.hfov_deg) / 2) * np.linspace(-1, 1, 33)[1::2]
    ty = np.tan(np.radians(vfov) / 2) * np.linspace(-1, 1, 25)[1::2]
    gx, gy = np.meshgrid(tx, ty)
    d = np.stack([gx.ravel(), gy.ravel(), np.ones(gx.size)], axis=1)
    d /= np.linalg.norm(d, axis=1, keepdims=True)
    _, idx = ray_box_first(M[:3, 3], d @ M[:3, :3].T, _object_boxes(spec.objects))
    return float((idx < 0).mean())


@pytest.mark.parametrize("name", ["indoor_room", "office", "kitchen"])
def test_indoor_cameras_look_into_the_room_not_out_of_its_open_side(name):
    """A room with an open side (patio door) is filmed from inside: at most 1 % of frames show
    more than 10 % sky (looking out of the open side they were 5-9 % of frames)."""
    recipe = load_recipe(ROOT / "scenes" / f"{name}.toml")
    sky = np.array([_sky_share(sample(recipe, seed, 0)) for seed in SEEDS])
    assert (sky > 0.10).mean() <= 0.01, np.nonzero(sky > 0.10)[0]
