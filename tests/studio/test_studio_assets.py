"""User asset libraries (``[assets]``) in the studio: a tiny texture set, HDRI and OBJ cube made
here are used by a 64x48 Cycles render and its Mitsuba export; bad files stop the batch before
any frame, naming the file."""

from __future__ import annotations

import json
import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from asset_library import (
    LIB_KEYS,
    STRIPE_SRGB,
    TEXTURE_SRGB,
    render_recipe,
    srgb_to_linear,
    write_cube,
    write_hdri,
    write_library,
    write_recipe,
)
from studio_runs import ROOT, run_render
from tolerances import GEOMETRY_ATOL_M, UNIT_ATOL, assert_maps_close

from frameio import decode_png, load_frame, read_exr, read_json, read_png16, read_rgb
from scenes.materials import texture_nir_relation

pytestmark = pytest.mark.blender


@pytest.fixture(scope="module")
def frames(tmp_path_factory):
    root = tmp_path_factory.mktemp("assets")
    write_library(root)
    lit = write_recipe(root, "lit", LIB_KEYS + 'hdris = "hdris"\nhdri_strength = 1.0\n')
    dark = write_recipe(root, "dark", LIB_KEYS)
    for recipe, extra in ((lit, ()), (dark, ("--no-mitsuba",))):
        proc = render_recipe(recipe, root / recipe.stem, *extra)
        assert proc.returncode == 0, proc.stderr
    return root


def test_frame_uses_the_texture_set_hdri_and_model(frames):
    folder = frames / "lit" / "000000"
    spec = read_json(folder / "spec.json")
    used = {(a["library"], a["path"]) for a in spec["assets"]}
    assert ("hdris", "sky.exr") in used and ("models", "toy/cube.obj") in used
    assert ("textures", "Bricks076_1K-PNG/Bricks076_1K-PNG_Color.png") in used
    frame = load_frame(folder)
    mask = frame.mask > 0
    # the colour map's two colours (linear) are the albedo of nearly every visible pixel
    albedo = read_exr(folder / "albedo.exr")[mask]
    main, stripe = srgb_to_linear(TEXTURE_SRGB), srgb_to_linear(STRIPE_SRGB)
    near_main = np.abs(albedo - main).max(axis=1) < 0.01
    near_stripe = np.abs(albedo - stripe).max(axis=1) < 0.01
    assert near_main.mean() > 0.5 and near_stripe.any() and (near_main | near_stripe).mean() > 0.8
    # NIR follows the brick relation of the colour map pixel by pixel
    a, b = texture_nir_relation("brick")
    nir = read_exr(folder / "nir_reflectance.exr")[mask]
    lum = main @ np.array([0.2126, 0.7152, 0.0722])
    assert np.allclose(nir[near_main], a + b * lum, atol=0.005)
    # the OBJ cube is in the instance mask, with depth
    models = [o["instance_id"] for o in spec["objects"] if o["role"] == "model_toy"]
    inst = read_png16(folder / "instance.png")
    seen = np.isin(inst, models)
    assert seen.sum() >= 20 and (read_exr(folder / "z_depth.exr")[seen] > 0).all()


def test_mitsuba_export_carries_textures_envmap_and_model_mesh(frames):
    scene = frames / "lit" / "000000" / "scene"
    spec = read_json(frames / "lit" / "000000" / "spec.json")
    env = read_exr(scene / "textures" / "envmap.exr")
    source = read_exr(frames / "hdris" / "sky.exr")
    assert env.shape == source.shape and np.allclose(env, source, rtol=1e-5)
    assert 'type="envmap"' in (scene / "scene_rgb.xml").read_text()
    info = read_json(scene / "materials.json")
    textured = {k: v for k, v in info["materials"].items() if v["pattern"] == "image"}
    assert textured and all(v["textures"]["px"] == 256 for v in textured.values())
    a, b = texture_nir_relation("brick")
    lum = srgb_to_linear(TEXTURE_SRGB) @ np.array([0.2126, 0.7152, 0.0722])
    for v in textured.values():  # the NIR map of scene.xml holds the same relation
        nir = decode_png((scene / v["textures"]["nir"]).read_bytes()).astype(float) / 255
        assert np.abs(np.median(nir) - (a + b * lum)) < 2 / 255
        assert f'value="{v["textures"]["nir"]}"' in (scene / "scene.xml").read_text()
    model = next(o["name"] for o in spec["objects"] if o["role"] == "model_toy")
    assert (scene / "meshes" / f"{model}.ply").stat().st_size > 100


def test_hdri_lights_the_scene(frames):
    lit = read_rgb(frames / "lit" / "000000" / "rgb.png").astype(float).mean()
    dark = read_rgb(frames / "dark" / "000000" / "rgb.png").astype(float).mean()
    assert lit > 2.0 * dark + 10.0, (lit, dark)


def _corrupt(root: Path, case: str) -> tuple[str, Path, str]:
    if case == "hdri_unreadable":  # the header is fine, the pixels are missing
        path = write_hdri(root / "hdris" / "sky.exr", w=64, h=32)
        path.write_bytes(path.read_bytes()[:400])
        return 'hdris = "hdris"', path, "pixel data cannot be decoded"  # at recipe load, no Blender
    if case == "obj_garbage":
        path = root / "models" / "toy" / "bad.obj"
        path.parent.mkdir(parents=True)
        path.write_bytes(b"\x01\x02 not an obj line\n" * 20)
        words = ".obj model is not text (binary byte 0x01 at offset 0)"  # at recipe load, no Blender
    elif case == "obj_no_mesh":  # text, but nothing Blender's importer makes a mesh of
        path = root / "models" / "toy" / "empty.obj"
        path.parent.mkdir(parents=True)
        path.write_text("# exported without geometry\n" * 20)
        words = "contains no mesh"
    elif case == "obj_zero_size":
        path = root / "models" / "flat.obj"
        path.parent.mkdir(parents=True)
        path.write_text("v 0 0 0\nv 0 0 0\nv 0 0 0\nf 1 2 3\n")
        words = "zero size"
    else:
        path = root / "models" / "bad.glb"
        path.parent.mkdir(parents=True)
        path.write_bytes(b"glTF garbage, not a binary glTF\n" * 10)
        words = "cannot import"
    return 'models = "models"\nmodel_material = "paint"', path, words


@pytest.mark.parametrize(
    "case", ["hdri_unreadable", "obj_garbage", "obj_no_mesh", "obj_zero_size", "glb_garbage"]
)
def test_bad_asset_stops_the_batch_before_any_frame(tmp_path, case):
    keys, path, words = _corrupt(tmp_path, case)
    write_cube(tmp_path / "models_ok" / "cube.obj")
    recipe = write_recipe(tmp_path, "bad", keys)
    out = tmp_path / "out"
    proc = render_recipe(recipe, out)
    assert proc.returncode == 2, proc.stderr
    assert str(path) in proc.stderr and words in proc.stderr
    assert not out.exists() or not any(out.iterdir())


def test_replay_refuses_a_changed_asset_file(frames, tmp_path):
    copy = tmp_path / "lib"
    for name in ("textures", "hdris", "models"):
        shutil.copytree(frames / name, copy / name)
    text = (frames / "lit" / "000000" / "spec.json").read_text().replace(str(frames), str(copy))
    spec = tmp_path / "spec.json"
    spec.write_text(text)
    color = copy / "textures" / "Bricks076_1K-PNG" / "Bricks076_1K-PNG_Color.png"
    write_hdri(color.with_suffix(".exr"))  # unrelated new file: fine
    color.write_bytes(color.read_bytes() + b"\0")
    proc = run_render(["--spec", str(spec), "--out", str(tmp_path / "replay"), "--no-mitsuba"])
    assert proc.returncode == 2, proc.stderr
    assert f"{color} changed since the frame was sampled" in proc.stderr
    assert not any((tmp_path / "replay").glob("0*"))


FORMATS_SCRIPT = """
import json, sys
from pathlib import Path
sys.path.insert(0, sys.argv[2])
import bpy
import bmesh
import numpy as np
from scenes.spec import ObjectSpec
from studio.build import _bm_for, model_vertices

out = Path(sys.argv[1])
me = bpy.data.meshes.new("box")
bm = bmesh.new()
bmesh.ops.create_cube(bm, size=1.0)
bm.to_mesh(me)
bm.free()
ob = bpy.data.objects.new("box", me)
bpy.context.scene.collection.objects.link(ob)
ob.scale = (2.0, 1.0, 0.5)
bpy.context.view_layer.update()
for o in bpy.context.view_layer.objects:
    o.select_set(o is ob)
bpy.context.view_layer.objects.active = ob
bpy.ops.wm.obj_export(filepath=str(out / "m.obj"), export_selected_objects=True)
bpy.ops.wm.ply_export(filepath=str(out / "m.ply"), export_selected_objects=True)
bpy.ops.export_scene.gltf(filepath=str(out / "m.glb"), use_selection=True)
bpy.ops.export_scene.fbx(filepath=str(out / "m.fbx"), use_selection=True)
bpy.data.libraries.write(str(out / "m.blend"), {ob})
bpy.data.objects.remove(ob)
res = {}
for f in sorted(p for p in out.glob("m.*") if p.suffix != ".mtl"):
    co = model_vertices(f)
    o = ObjectSpec(1, "o", "mesh", (0, 0, 0), (0, 0, 0), (1.0, 1.0, 1.0), 1, "g", "r", mesh_path=str(f),
                   mesh_fit="uniform")
    fitted, _ = _bm_for(o, None)
    fc = np.array([v.co[:] for v in fitted.verts])
    res[f.suffix] = [(co.max(0) - co.min(0)).tolist(), fc.min(0).tolist(), fc.max(0).tolist()]
print("RESULT " + json.dumps(res))
"""


def test_every_model_format_imports_and_fits_uniformly(tmp_path):
    """OBJ, PLY, GLB, FBX and .blend files written by Blender's exporters import with their
    extents, and a uniform fit into a 1 m box keeps the proportions, resting on the box's bottom."""
    script = tmp_path / "formats.py"
    script.write_text(FORMATS_SCRIPT)
    proc = subprocess.run(
        [sys.executable, str(script), str(tmp_path), str(ROOT)], capture_output=True, text=True, timeout=300
    )
    assert proc.returncode == 0, proc.stderr
    res = json.loads(proc.stdout.split("RESULT ", 1)[1])
    assert set(res) == {".obj", ".ply", ".glb", ".fbx", ".blend"}
    for suffix, (ext, lo, hi) in res.items():
        assert np.allclose(ext, [2.0, 1.0, 0.5], atol=1e-4), suffix
        assert np.allclose(lo, [-0.5, -0.25, -0.5], atol=1e-4), suffix  # bottom on the box's bottom
        assert np.allclose(hi, [0.5, 0.25, -0.25], atol=1e-4), suffix  # scale 0.5: the x axis limits


def test_replay_of_an_assets_frame_reproduces_its_ground_truth(frames, tmp_path):
    folder = frames / "lit" / "000000"
    args = ["--spec", str(folder / "spec.json"), "--out", str(tmp_path), "--samples", "2", "--no-mitsuba"]
    proc = run_render(args + ["--no-denoise", "--threads", "2"])
    assert proc.returncode == 0, proc.stderr
    again = tmp_path / "000000"
    assert (again / "spec.json").read_text() == (folder / "spec.json").read_text()
    # another process of the same build and --threads 2: floats to the tolerances of tolerances.py
    for name, atol in (
        ("z_depth.exr", GEOMETRY_ATOL_M),
        ("albedo.exr", UNIT_ATOL),
        ("nir_reflectance.exr", UNIT_ATOL),
    ):
        assert_maps_close(read_exr(again / name), read_exr(folder / name), name, atol=atol)
    # ids are labels (one off is another object), rounded from Cycles' first-sample index pass: exact
    assert np.array_equal(read_png16(again / "instance.png"), read_png16(folder / "instance.png"))
