"""Scene recipes and the sampler (numpy only): determinism, validation messages, hard cases,
camera rejection geometry."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest

from scenes.camera_pose import look_rotation, ray_box_hits
from scenes.recipe import load_recipe
from scenes.sample import SamplingError, sample
from scenes.schema import RecipeError
from scenes.spec import SceneSpec, rotation_matrix_deg, spec_from_json, spec_to_json

pytestmark = pytest.mark.core

ROOT = Path(__file__).resolve().parents[2]
RECIPES = {path.stem: path for path in sorted((ROOT / "scenes").glob("*.toml"))}
"""Every shipped recipe (scenes/*.toml): each test below runs on all of them, new ones included."""


@pytest.mark.parametrize("name", sorted(RECIPES))
def test_same_seed_gives_identical_spec_json(name):
    a = spec_to_json(sample(RECIPES[name], seed=123, index=4))
    b = spec_to_json(sample(load_recipe(RECIPES[name]), seed=123, index=4))
    assert a == b
    assert spec_to_json(sample(RECIPES[name], seed=124, index=4)) != a
    assert spec_to_json(sample(RECIPES[name], seed=123, index=5)) != a


def test_spec_records_seed_and_round_trips():
    spec = sample(RECIPES["indoor_room"], seed=9, index=17)
    ss = np.random.SeedSequence(9, spawn_key=(17,))
    assert spec.dataset_seed == 9 and spec.index == 17
    assert spec.frame_entropy == (ss.entropy, 17)
    assert len(spec.recipe_sha256) == 64
    again = spec_from_json(spec_to_json(spec))
    assert again == spec and isinstance(again, SceneSpec)
    # frame i does not depend on which other frames were sampled (no shared RNG state)
    sample(RECIPES["indoor_room"], seed=9, index=3)
    assert sample(RECIPES["indoor_room"], seed=9, index=17) == spec


def test_ids_are_dense_and_materials_in_range():
    for name, path in RECIPES.items():
        spec = sample(path, seed=1, index=0)
        assert [o.instance_id for o in spec.objects] == list(range(1, len(spec.objects) + 1)), name
        assert [m.material_id for m in spec.materials] == list(range(1, len(spec.materials) + 1)), name
        assert len({o.name for o in spec.objects}) == len(spec.objects)
        for m in spec.materials:
            assert 0 <= m.nir_reflectance <= 1 and all(0 <= c <= 1 for c in m.base_color)
        for o in spec.objects:
            assert min(o.size_m) > 0, o
            assert 1 <= o.material_id <= len(spec.materials)


def _stats(path, n=30):
    dark = mirror = glass = thin = sun = 0
    for i in range(n):
        spec = sample(path, seed=2, index=i)
        mats = {m.material_id: m for m in spec.materials}
        used = [mats[o.material_id] for o in spec.objects]
        dark += any(m.nir_reflectance < 0.05 for m in used)
        mirror += any(m.metallic >= 0.5 and m.roughness <= 0.05 for m in used)
        glass += any(m.transmission >= 0.5 for m in used)
        thin += any(
            min(o.size_m[0], o.size_m[1]) <= 0.05 and o.size_m[2] > 5 * o.size_m[0] for o in spec.objects
        )
        sun += any(light.kind == "sun" and light.strength >= 2.0 for light in spec.lights)
    return dark / n, mirror / n, glass / n, thin / n, sun / n


@pytest.mark.parametrize("name", sorted(RECIPES))
def test_recipes_produce_the_hard_cases(name):
    dark, mirror, glass, thin, sun = _stats(RECIPES[name])
    assert dark > 0.3, "very dark (NIR < 5%) surfaces"
    assert mirror > 0.1, "mirrors / polished metal"
    assert glass > 0.3, "glass"
    assert thin > 0.3, "thin structures"
    assert sun > 0.2, "strong sunlight"


def test_camera_matches_recipe_and_is_outside_geometry():
    recipe = load_recipe(RECIPES["indoor_room"])
    for i in range(10):
        spec = sample(recipe, seed=5, index=i)
        cam = spec.camera
        M = np.array(cam.world_from_camera)
        assert np.allclose(M[:3, :3].T @ M[:3, :3], np.eye(3), atol=1e-8)
        assert np.isclose(np.linalg.det(M[:3, :3]), 1.0)
        assert 55 <= cam.hfov_deg <= 80 and (cam.width, cam.height) == (640, 480)
        pitch = math.degrees(math.asin(M[2, 2]))  # optical axis elevation
        assert -35.0 - 1e-6 <= pitch <= 10.0 + 1e-6
        K = np.array(cam.K())
        assert K[0, 2] == 319.5 and K[1, 2] == 239.5
        assert np.isclose(K[0, 0], 320 / math.tan(math.radians(cam.hfov_deg) / 2))
        pos = M[:3, 3]
        for o in spec.objects:
            R = np.array(rotation_matrix_deg(o.rotation_deg))
            local = R.T @ (pos - np.array(o.location_m))
            excess = np.maximum(np.abs(local) - np.array(o.size_m) / 2, 0)
            assert np.linalg.norm(excess) >= 0.2 - 1e-9, (i, o.name)


def test_look_rotation_axes():
    R = look_rotation(90.0, 0.0, 0.0)  # looking along +y, world z up
    assert (
        np.allclose(R[:, 2], [0, 1, 0])
        and np.allclose(R[:, 1], [0, 0, -1])
        and np.allclose(R[:, 0], [1, 0, 0])
    )
    R = look_rotation(0.0, -90.0 + 1e-6, 0.0)
    assert np.allclose(R[:, 2], [0, 0, -1], atol=1e-6)


def test_ray_box_hits_against_analytic_distances():
    boxes = (np.array([[0.0, 5.0, 0.0]]), np.array([np.eye(3)]), np.array([[1.0, 0.5, 1.0]]))
    dirs = np.array([[0.0, 1.0, 0.0], [0.0, -1.0, 0.0], [math.sin(0.1), math.cos(0.1), 0.0]])
    t = ray_box_hits(np.zeros(3), dirs, boxes)
    assert t[0] == pytest.approx(4.5) and math.isinf(t[1])
    assert t[2] == pytest.approx(4.5 / math.cos(0.1))
    # rotated box: 45 degrees about z, the corner points at the camera
    R = np.array(rotation_matrix_deg((0.0, 0.0, 45.0)))
    t = ray_box_hits(
        np.zeros(3), np.array([[0.0, 1.0, 0.0]]), (np.array([[0.0, 5.0, 0.0]]), R[None], np.ones((1, 3)))
    )
    assert t[0] == pytest.approx(5.0 - math.sqrt(2.0))


def _write(tmp_path, text: str) -> Path:
    p = tmp_path / "bad.toml"
    p.write_text(text)
    return p


def _base_text():
    return RECIPES["tabletop"].read_text()


@pytest.mark.parametrize(
    "old,new,key,words",
    [
        (
            "objects = {int = [4, 14]}",
            "objects = {int = [4, 14]}\nobjekts = 3",
            "tabletop.objekts",
            "unknown key",
        ),
        ("objects = {int = [4, 14]}", 'objects = "many"', "tabletop.objects", "expected an integer"),
        ("objects = {int = [4, 14]}", "objects = 2.5", "tabletop.objects", "expected an integer"),
        (
            "hfov_deg = {uniform = [50.0, 75.0]}",
            "hfov_deg = {uniform = [50.0, 175.0]}",
            "camera.hfov_deg.uniform[1]",
            "out of range",
        ),
        (
            "hfov_deg = {uniform = [50.0, 75.0]}",
            "hfov_deg = {uniform = [80.0, 75.0]}",
            "camera.hfov_deg.uniform",
            "exceeds",
        ),
        (
            "hfov_deg = {uniform = [50.0, 75.0]}",
            "hfov_deg = {gauss = [50.0, 75.0]}",
            "camera.hfov_deg.gauss",
            "unknown distribution",
        ),
        (
            'wall_material = "paint"',
            'wall_material = "velvet"',
            "tabletop.wall_material",
            "unknown material class",
        ),
        (
            "nir_reflectance = {uniform = [0.01, 0.05]}",
            "nir_reflectance = 1.5",
            "materials.dark.nir_reflectance",
            "out of range",
        ),
        ("metallic = 1.0", "metallic = 1.0\nshininess = 3", "materials.metal.shininess", "unknown key"),
        ("back_wall = true", "back_wall = 1", "tabletop.back_wall", "expected true/false"),
        (
            'object_shapes = {choice = ["mug"',
            'object_shapes = {choice = ["cube"',
            "tabletop.object_shapes.choice[0]",
            "unknown shape",
        ),
        ("[tabletop]", "[tabletopp]\nx = 1\n[tabletop]", "tabletopp", "unknown section"),
        (
            "base_color = [0.95, 0.95, 0.95]",
            "base_color = [0.95, 0.95]",
            "materials.mirror.base_color",
            "expected [r, g, b]",
        ),
        ("table_width_m = {uniform = [0.8, 2.0]}", "", "tabletop.table_width_m", "required key missing"),
    ],
)
def test_validation_errors_name_file_and_key_path(tmp_path, old, new, key, words):
    text = _base_text()
    assert old in text
    path = _write(tmp_path, text.replace(old, new, 1))
    with pytest.raises(RecipeError) as info:
        load_recipe(path)
    msg = str(info.value)
    assert msg.startswith(f"{path}: {key}:"), msg
    assert words in msg


def test_missing_recipe_and_mesh_folder_are_named(tmp_path):
    with pytest.raises(RecipeError, match="nope.toml: recipe file not found"):
        load_recipe(tmp_path / "nope.toml")
    text = _base_text().replace("thin_objects = {int = [1, 4]}", 'thin_objects = 1\nmesh_dir = "no_such_dir"')
    with pytest.raises(RecipeError, match=r"tabletop\.mesh_dir: mesh folder .*no_such_dir not found"):
        load_recipe(_write(tmp_path, text))


def test_mesh_folder_is_sampled(tmp_path):
    (tmp_path / "meshes").mkdir()
    (tmp_path / "meshes" / "a.obj").write_text("v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 3\n")
    text = _base_text().replace(
        "thin_objects = {int = [1, 4]}", 'thin_objects = 1\nmesh_dir = "meshes"\nmesh_probability = 1.0'
    )
    spec = sample(_write(tmp_path, text), seed=0, index=0)
    meshes = [o for o in spec.objects if o.shape == "mesh"]
    assert meshes and all(o.mesh_path == str(tmp_path / "meshes" / "a.obj") for o in meshes)


def test_impossible_camera_constraints_fail_clearly(tmp_path):
    text = _base_text().replace("max_blocked_fraction = 0.3", "max_blocked_fraction = 0.3\nmax_attempts = 3")
    text = text.replace("min_clearance_m = 0.05", "min_clearance_m = 5.0")
    with pytest.raises(SamplingError, match="no valid camera pose in 3 attempts"):
        sample(_write(tmp_path, text), seed=0, index=0)


def test_mesh_folder_of_a_recipe_given_by_relative_path(tmp_path, monkeypatch):
    # A relative recipe path must give mesh paths that do not depend on the working directory
    # (spec.json is replayed from other folders, and the studio used to join the recipe folder twice).
    (tmp_path / "r" / "meshes").mkdir(parents=True)
    (tmp_path / "r" / "meshes" / "a.obj").write_text("v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 3\n")
    text = _base_text().replace(
        "thin_objects = {int = [1, 4]}", 'thin_objects = 1\nmesh_dir = "meshes"\nmesh_probability = 1.0'
    )
    (tmp_path / "r" / "rec.toml").write_text(text)
    monkeypatch.chdir(tmp_path)
    spec = sample("r/rec.toml", seed=0, index=0)
    meshes = [o for o in spec.objects if o.shape == "mesh"]
    assert meshes
    for o in meshes:
        assert Path(o.mesh_path).is_absolute() and Path(o.mesh_path).is_file(), o.mesh_path
