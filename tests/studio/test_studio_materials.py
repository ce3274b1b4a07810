"""Procedural materials: the seeded plain-data parameters (numpy), every family rendered by both
renderers at 64x48 in one process each, NIR varying inside textured surfaces (also for the
sensor simulation, through the exported scene.xml), and the recipes using them by default."""

from __future__ import annotations

import dataclasses
import json

import numpy as np
import pytest
from studio_runs import ROOT, run_python, run_render
from swatches import BASES, FAMILIES, swatch_spec  # noqa: E402
from tolerances import GEOMETRY_ATOL_M, UNIT_ATOL, assert_maps_close

from frameio import load_frame, read_exr, read_json
from scenes.materials import PATTERNS, sample_pattern
from scenes.recipe import Dist, load_recipe
from scenes.sample import sample
from scenes.spec import spec_from_json, spec_to_json
from studio.materials import nir_range

RECIPES = {path.stem: path for path in sorted((ROOT / "scenes").glob("*.toml"))}
"""Every shipped recipe (scenes/*.toml): each test below runs on all of them, new ones included."""
W, H = 64, 48


# --------------------------------------------------------------------------- plain data (numpy)


@pytest.mark.core
@pytest.mark.parametrize("family", FAMILIES)
def test_pattern_parameters_are_seeded_periodic_and_in_range(family):
    col, nir, rough, _ = BASES[family]
    a = sample_pattern(family, col, nir, rough, np.random.default_rng(7))
    b = sample_pattern(family, col, nir, rough, np.random.default_rng(7))
    c = sample_pattern(family, col, nir, rough, np.random.default_rng(8))
    assert a == b and a != c
    assert a["pattern"] == family
    ratio = a["pattern_period_m"] / a["pattern_scale_m"]
    assert abs(ratio - round(ratio)) < 1e-5 and round(ratio) >= 1  # whole features per period
    assert all(0 <= x <= 1 for x in a["secondary_color"])
    for key in ("secondary_nir", "secondary_roughness", "variation", "bump", "wear"):
        assert 0 <= a[key] <= 1, key


@pytest.mark.core
def test_nir_relations_follow_the_spectral_libraries():
    rng = np.random.default_rng(0)
    # black (carbon) ink on white paper: dark in NIR
    p = sample_pattern("print", (0.85, 0.85, 0.85), 0.85, 0.5, rng)
    assert p["secondary_nir"] < 0.12 and max(p["secondary_color"]) < 0.07
    # lane paint on asphalt is bright in NIR, the asphalt dark
    a = sample_pattern("asphalt", (0.08, 0.08, 0.08), 0.08, 0.9, rng)
    assert a["secondary_nir"] > 0.5
    # mortar is brighter than red brick in the visible, and both are bright in NIR
    b = sample_pattern("brick", (0.35, 0.12, 0.07), 0.5, 0.85, rng)
    assert np.mean(b["secondary_color"]) > 0.3 and b["secondary_nir"] > 0.4
    # carbon-black plastics stay dark in NIR (secondary scales with the base)
    k = sample_pattern("plastic", (0.02, 0.02, 0.02), 0.03, 0.4, rng)
    assert k["secondary_nir"] < 0.05
    with pytest.raises(ValueError, match="unknown pattern 'velvet'"):
        sample_pattern("velvet", (0.5, 0.5, 0.5), 0.5, 0.5, rng)


@pytest.mark.core
@pytest.mark.parametrize(
    "new,key,words",
    [
        ('pattern = "velvet"', "materials.paint.pattern", "unknown pattern 'velvet'"),
        ('pattern = {choice = ["wood", 3]}', "materials.paint.pattern.choice[1]", "expected a pattern name"),
        ("pattern_scale = 20.0", "materials.paint.pattern_scale", "out of range"),
        ("wear = 1.5", "materials.paint.wear", "out of range"),
    ],
)
def test_bad_pattern_keys_name_file_and_key(tmp_path, new, key, words):
    from scenes.recipe import RecipeError

    text = RECIPES["tabletop"].read_text()
    old = 'pattern = {choice = ["plaster", "print"], weights = [0.8, 0.2]}'
    assert old in text
    path = tmp_path / "bad.toml"
    path.write_text(text.replace(old, new, 1))
    with pytest.raises(RecipeError) as info:
        load_recipe(path)
    assert str(info.value).startswith(f"{path}: {key}:") and words in str(info.value), str(info.value)


@pytest.mark.core
@pytest.mark.parametrize("name", sorted(RECIPES))
def test_recipes_texture_most_surfaces_by_default_and_round_trip(name):
    spec = sample(RECIPES[name], seed=3, index=1)
    mats = {m.material_id: m for m in spec.materials}
    opaque = [o for o in spec.objects if mats[o.material_id].transmission < 0.5]
    textured = [o for o in opaque if mats[o.material_id].pattern != "none"]
    assert len(textured) >= 0.6 * len(opaque), (len(textured), len(opaque))
    assert {m.pattern for m in spec.materials} <= set(PATTERNS)
    assert spec_from_json(spec_to_json(spec)) == spec


@pytest.mark.core
@pytest.mark.parametrize("name", sorted(RECIPES))
def test_texturing_does_not_move_the_layout_or_the_camera(name):
    """Textures draw from their own seed stream: the same recipe without patterns gives the same
    geometry, materials and camera (this is what makes before/after comparisons like-for-like)."""
    recipe = load_recipe(RECIPES[name])
    flat = {
        cls: {**fields, "pattern": Dist("const", ("none",), 0, 0)} for cls, fields in recipe.materials.items()
    }
    plain = dataclasses.replace(recipe, materials=flat)
    a, b = sample(recipe, 5, 2), sample(plain, 5, 2)
    assert a.camera == b.camera
    assert [dataclasses.replace(o, uv_offset_m=(0.0, 0.0)) for o in a.objects] == [
        dataclasses.replace(o, uv_offset_m=(0.0, 0.0)) for o in b.objects
    ]
    keep = ("base_color", "nir_reflectance", "roughness", "metallic", "transmission", "ior", "kind")
    assert [[getattr(m, k) for k in keep] for m in a.materials] == [
        [getattr(m, k) for k in keep] for m in b.materials
    ]
    assert all(m.pattern == "none" for m in b.materials)


# --------------------------------------------------------------------------- both renderers


@pytest.fixture(scope="module")
def swatches(tmp_path_factory):
    """Every family on one tile each, rendered once by Cycles and once by --renderer mitsuba."""
    root = tmp_path_factory.getbasetemp() / "studio_materials"
    root.mkdir(exist_ok=True)
    spec_path = root / "swatches.json"
    spec_path.write_text(spec_to_json(swatch_spec(W, H)))
    base = ["--spec", str(spec_path), "--threads", "2"]
    out = {}
    for renderer in ("cycles", "mitsuba"):
        folder = root / renderer
        if not (folder / "000000" / "camera.json").is_file():
            # Cycles-only flags are refused with the Mitsuba renderer (its samples: --mitsuba-spp)
            cycles = ["--samples", "2", "--no-denoise"]
            extra = ["--renderer", "mitsuba", "--mitsuba-spp", "4"] if renderer == "mitsuba" else cycles
            proc = run_render([*base, "--out", str(folder), *extra])
            assert proc.returncode == 0, proc.stderr[-3000:]
        out[renderer] = folder / "000000"
    return out


def _tiles(frame):
    """instance id -> pixels of that tile, shrunk by one pixel so that no edge pixel counts."""
    from scipy.ndimage import binary_erosion

    return {k: binary_erosion(frame.instance == k) for k in range(1, len(FAMILIES) + 1)}


@pytest.mark.blender  # Blender and the Mitsuba renderer, both in subprocesses
@pytest.mark.parametrize("renderer", ["cycles", "mitsuba"])
def test_every_family_renders_with_nir_varying_inside_its_surface(swatches, renderer):
    frame = load_frame(swatches[renderer], fields=("rgb", "nir_reflectance", "instance", "normal", "mask"))
    spec = spec_from_json((swatches[renderer] / "spec.json").read_text())
    for k, sel in _tiles(frame).items():
        fam = FAMILIES[k - 1]
        assert sel.sum() >= 12, (fam, sel.sum())
        nir = frame.nir_reflectance[sel]
        assert nir.max() - nir.min() > 1e-3, (renderer, fam)  # NIR varies inside the surface
        m = spec.material(k)
        lo, hi = nir_range(m.pattern, m.nir_reflectance, m.secondary_nir, m.variation)
        lo, hi = lo - 0.02, hi + 0.02
        assert lo <= nir.min() and nir.max() <= hi, (renderer, fam, nir.min(), nir.max(), lo, hi)
        assert frame.rgb[sel].std() > 0.3 or fam in ("brushed_metal", "asphalt"), (renderer, fam)
        # ground-truth normals are the tile's geometric normal (bump maps are off for them)
        assert np.allclose(frame.normal[sel], [0.0, 0.0, -1.0], atol=2e-3), (renderer, fam)


@pytest.mark.blender  # Blender and the Mitsuba renderer, both in subprocesses
def test_mitsuba_export_carries_the_same_texture_and_nir(swatches):
    cyc = load_frame(swatches["cycles"], fields=("rgb", "nir_reflectance", "albedo", "instance", "z_depth"))
    mit = load_frame(swatches["mitsuba"], fields=("rgb", "nir_reflectance", "albedo", "instance", "z_depth"))
    both = (cyc.instance > 0) & (cyc.instance == mit.instance)
    assert both.mean() > 0.8
    # the baked textures (default 64 px per period) reproduce Cycles' procedural NIR and albedo
    # pixel by pixel (measured: correlation 0.92 at 64 px, 0.98 at 128 px)
    assert np.corrcoef(cyc.nir_reflectance[both], mit.nir_reflectance[both])[0, 1] > 0.9
    assert np.median(np.abs(cyc.nir_reflectance[both] - mit.nir_reflectance[both])) < 0.02
    assert np.median(np.abs(cyc.albedo[both] - mit.albedo[both])) < 0.02
    assert np.median(np.abs(cyc.z_depth[both] - mit.z_depth[both]) / cyc.z_depth[both]) < 1e-4
    # the RGB images agree on average (different samplers, same textures)
    diff = np.abs(cyc.rgb.astype(float) - mit.rgb.astype(float))[both]
    assert diff.mean() < 25, diff.mean()
    scene = swatches["cycles"] / "scene"
    info = read_json(scene / "materials.json")
    for mid, mat in info["materials"].items():
        assert set(mat["textures"]) >= {"rgb", "nir", "rough", "normal", "period_m"}, mid
        for kind in ("rgb", "nir", "rough", "normal"):
            path = scene / mat["textures"][kind]
            assert path.is_file() and path.stat().st_size < 80_000, path
    text = (scene / "scene.xml").read_text()
    assert text.count('type="bitmap"') == len(FAMILIES)


@pytest.mark.mitsuba
def test_sensor_simulation_sees_the_spatial_nir_variation(swatches):
    """Ray-cast scene.xml as the dToF simulation does (``sensors/mitsuba/raycast.py`` reads the
    hit BSDF's diffuse reflectance): the NIR it sees is Cycles' textured nir_reflectance.exr."""
    from sensors.mitsuba.backend import use_variant

    use_variant("llvm_ad_rgb")
    import mitsuba as mi

    from sensors.mitsuba.rig import build_scene, load_scene_shapes

    folder = swatches["cycles"]
    frame = load_frame(folder, fields=("nir_reflectance", "mask"))
    scene = build_scene(load_scene_shapes(folder / "scene" / "scene.xml"))
    K, M = frame.K, frame.world_from_camera
    u, v = np.meshgrid(np.arange(W, dtype=np.float64), np.arange(H, dtype=np.float64))
    d = np.stack([(u - K[0, 2]) / K[0, 0], (v - K[1, 2]) / K[1, 1], np.ones_like(u)], -1).reshape(-1, 3)
    d = d @ M[:3, :3].T
    d /= np.linalg.norm(d, axis=1, keepdims=True)
    ray = mi.Ray3f(
        mi.Point3f(*(mi.Float(np.full(len(d), M[i, 3], dtype=np.float32)) for i in range(3))),
        mi.Vector3f(*(mi.Float(d[:, i].astype(np.float32)) for i in range(3))),
    )
    si = scene.ray_intersect(ray)
    hit = si.is_valid()
    refl = np.array(si.bsdf().eval_diffuse_reflectance(si, hit)[0]).reshape(H, W)
    sel = frame.mask & (refl > 0)
    metal = [k + 1 for k, f in enumerate(FAMILIES) if BASES[f][3] >= 0.5]
    sel &= ~np.isin(load_frame(folder, fields=("instance",)).instance, metal)  # conductors: specular
    assert sel.mean() > 0.6
    assert np.corrcoef(refl[sel], frame.nir_reflectance[sel])[0, 1] > 0.9
    inside = frame.nir_reflectance[sel]
    assert np.std(refl[sel]) > 0.5 * np.std(inside)


@pytest.mark.blender
def test_spec_replay_gives_the_same_depth(swatches, tmp_path):
    """Same spec, same depth and NIR (the textures are deterministic too)."""
    spec_path = swatches["cycles"] / "spec.json"
    args = ["--spec", str(spec_path), "--out", str(tmp_path / "again"), "--samples", "2", "--no-denoise"]
    proc = run_render([*args, "--threads", "2", "--no-mitsuba"])
    assert proc.returncode == 0, proc.stderr[-2000:]
    again = tmp_path / "again" / "000000"
    # another process: the same Cycles build and --threads 2, but not the same process (tolerances.py)
    for name, atol in (("z_depth", GEOMETRY_ATOL_M), ("nir_reflectance", UNIT_ATOL)):
        first = read_exr(swatches["cycles"] / f"{name}.exr")
        assert_maps_close(read_exr(again / f"{name}.exr"), first, name, atol=atol)
    assert json.loads((again / "spec.json").read_text()) == json.loads(spec_path.read_text())


_AOV_SCRIPT = """
import json, sys
from pathlib import Path
import bpy  # noqa: F401  (the studio needs it first)
sys.path.insert(0, sys.argv[2])
from swatches import swatch_spec
from studio.build import build_scene, reset_scene
from studio.passes import RenderSettings, configure, ground_truth_maps, render_beauty, render_ground_truth
scene = bpy.context.scene
settings = RenderSettings(samples=1, denoise=False, threads=2)
configure(scene, settings)
out, report = Path(sys.argv[1]), []
for frame, families in enumerate((("plaster", "print"), ("wood", "tiles"))):
    spec = swatch_spec(32, 24, families=families, seed=frame)
    reset_scene(scene)
    build_scene(scene, spec)
    render_beauty(scene, settings, out / f"rgb{frame}.png", seed=frame)
    beauty_aovs = [a.name for a in scene.view_layers[0].aovs]
    render_ground_truth(scene, out / f"gt{frame}.exr")
    maps = ground_truth_maps(out / f"gt{frame}.exr", spec)
    sel = maps["mask"] > 0
    report.append({"beauty_aovs": beauty_aovs,
                   "gt_aovs": [a.name for a in scene.view_layers[0].aovs],
                   "albedo_std": float(maps["albedo"][sel].std()),
                   "nir_std": float(maps["nir_reflectance"][sel].std())})
print(json.dumps(report))
"""


@pytest.mark.blender
def test_beauty_render_has_no_aovs_and_ground_truth_keeps_them_frame_after_frame(tmp_path):
    """The beauty render drops the albedo/NIR AOVs (they made Cycles evaluate every pattern at
    every bounce); the ground-truth render after it, and the next frame's, still has textured
    albedo and NIR (the shaders compiled without the AOV outputs are recompiled)."""
    proc = run_python(_AOV_SCRIPT, str(tmp_path), str(ROOT / "tests" / "helpers"))
    assert proc.returncode == 0, proc.stderr[-3000:]
    report = json.loads(proc.stdout.strip().splitlines()[-1])
    assert len(report) == 2
    for frame in report:
        assert frame["beauty_aovs"] == []
        assert sorted(frame["gt_aovs"]) == ["albedo", "nir"]
        assert frame["albedo_std"] > 0.01 and frame["nir_std"] > 0.005, frame


_LIGHTS_OFF_SCRIPT = """
import json, sys
from pathlib import Path
import bpy  # noqa: F401  (the studio needs it first)
import numpy as np
sys.path.insert(0, sys.argv[2])
from swatches import swatch_spec
from frameio import read_exr_channels
from studio.build import build_scene, reset_scene
from studio import passes
scene = bpy.context.scene
passes.configure(scene, passes.RenderSettings(samples=1, denoise=False, threads=2))
out = Path(sys.argv[1])
reset_scene(scene)
build_scene(scene, swatch_spec(32, 24, families=("print", "wood"), seed=3))
powers_before = [obj.data.energy for obj in scene.objects if obj.type == "LIGHT"]
passes.render_ground_truth(scene, out / "dark.exr")  # lamps and sky off while it renders
lamps_after = [obj.hide_render for obj in scene.objects if obj.type == "LIGHT"]
powers_after = [obj.data.energy for obj in scene.objects if obj.type == "LIGHT"]
bg = next(n for n in scene.world.node_tree.nodes if n.type == "BACKGROUND")
strength_after = bg.inputs["Strength"].default_value
saved = passes._bump_strengths({})
passes._render_ground_truth(scene, out / "lit.exr")  # the same render with the lights on
passes._bump_strengths(saved)
dark, lit = read_exr_channels(out / "dark.exr"), read_exr_channels(out / "lit.exr")
names = sorted(k for k in lit if ".Combined." not in k)
def combined_max(ch):
    return float(max(np.abs(ch[k]).max() for k in ch if ".Combined." in k and not k.endswith(".A")))
print(json.dumps({
    "same": {k: bool(np.array_equal(dark[k], lit[k])) for k in names},
    "combined_dark": combined_max(dark), "combined_lit": combined_max(lit),
    "lamps_hidden_after": lamps_after, "strength_after": strength_after,
    "powers_before": powers_before, "powers_after": powers_after,
}))
"""


@pytest.mark.blender
def test_ground_truth_renders_without_lights_and_gives_the_same_passes(tmp_path):
    """The ground-truth render switches the lamps (their power) and the sky off (they only cost
    shadow rays of the discarded Combined pass): every ground-truth pass is bit-identical to a
    render with the lights on, and the lights are back on, at their power, afterwards."""
    proc = run_python(_LIGHTS_OFF_SCRIPT, str(tmp_path), str(ROOT / "tests" / "helpers"))
    assert proc.returncode == 0, proc.stderr[-3000:]
    report = json.loads(proc.stdout.strip().splitlines()[-1])
    assert any(".Depth." in k for k in report["same"]) and any("albedo" in k for k in report["same"])
    # exact by construction: both renders in the one process of the script, threads=2, 1 sample
    assert all(report["same"].values()), report["same"]
    assert report["combined_dark"] == 0.0 < report["combined_lit"]  # the lights really were off
    assert report["lamps_hidden_after"] == [False] and report["strength_after"] == 1.0
    assert report["powers_after"] == report["powers_before"] and min(report["powers_before"]) > 0


_REPLAY_SCRIPT = """
import json, sys
import bpy  # noqa: F401  (the studio needs it first)
from scenes.sample import sample
from studio import build
from studio.build import TEMPLATE_PREFIX, _material

def state(mat):
    out = {"pass_index": mat.pass_index, "diffuse": [round(v, 6) for v in mat.diffuse_color]}
    for node in mat.node_tree.nodes:
        props = {a: getattr(node, a) for a in ("operation", "blend_type", "data_type", "aov_name",
                                               "noise_dimensions", "interpolation_type", "uv_map")
                 if hasattr(node, a)}
        values = []
        for sock in node.inputs:
            if sock.is_linked or not hasattr(sock, "default_value"):
                values.append(None)
                continue
            v = sock.default_value
            values.append([float(x) for x in v] if hasattr(v, "__len__") else float(v))
        links = sorted(f"{l.from_node.name}:{l.from_socket.identifier}>{l.to_socket.identifier}"
                       for l in mat.node_tree.links if l.to_node == node)
        out[node.name] = [node.bl_idname, props, values, links]
    return out

first, second = sample(sys.argv[1], 0, 0), sample(sys.argv[1], 0, 1)
for m in first.materials:  # templates of every family, from frame 0's materials
    _material(m, bump=True)
replayed = {m.name: state(_material(m, bump=True)) for m in second.materials if m.pattern != "none"}
templates = {mat.name: state(mat) for mat in bpy.data.materials if mat.name.startswith(TEMPLATE_PREFIX)}
changed = 0
for m in second.materials:
    t = templates.get(TEMPLATE_PREFIX + "_".join(map(str, (m.pattern, m.bump > 0))))
    if t is not None and m.pattern != "none":
        common = [k for k in t if k in replayed[m.name] and k not in ("pass_index", "diffuse")]
        changed += any(t[k][2] != replayed[m.name][k][2] for k in common)
for mat in [mat for mat in bpy.data.materials if mat.name.startswith(TEMPLATE_PREFIX)]:
    bpy.data.materials.remove(mat)
build._TEMPLATES.clear()
fresh = {}
for m in second.materials:
    if m.pattern != "none":
        mat = _material(m, bump=True)
        fresh[m.name] = state(mat)
        bpy.data.materials.remove(mat)
        build._TEMPLATES.clear()
        for t in [t for t in bpy.data.materials if t.name.startswith(TEMPLATE_PREFIX)]:
            bpy.data.materials.remove(t)
math_constants = sorted({v for st in fresh.values() for k, node in st.items()
                         if k not in ("pass_index", "diffuse") and node[0] == "ShaderNodeMath"
                         for v in node[2] if v is not None})
print(json.dumps({"names": sorted(replayed), "changed_from_template": changed,
                  "math_constants": len(math_constants),
                  "differ": sorted(n for n in replayed if replayed[n] != fresh[n])}))
"""


@pytest.mark.blender
@pytest.mark.parametrize("recipe", ["indoor_room", "street"])
def test_replayed_materials_equal_freshly_built_ones(recipe):
    """A material copied from its family's template and replayed (constants written without
    tree updates, equal ones skipped) has the same nodes, links and values as the same spec built
    from nothing."""
    proc = run_python(_REPLAY_SCRIPT, str(ROOT / "scenes" / f"{recipe}.toml"))
    assert proc.returncode == 0, proc.stderr[-3000:]
    report = json.loads(proc.stdout.strip().splitlines()[-1])
    assert len(report["names"]) >= 10, report
    assert report["changed_from_template"] >= 5, report  # the replays did write their own constants
    assert report["math_constants"] >= 20, report  # and the Math nodes hold them (not Blender's 0.5)
    assert report["differ"] == [], report


@pytest.mark.blender
def test_wood_joints_read_darker_than_the_boards(tmp_path):
    """Dust in the joints of wood boards (studio.materials.JOINT_GRIME): a wood tile seen at about
    1 mm a pixel has albedo pixels far darker than its boards and their latewood (without the
    grime the darkest were the latewood's 0.45-0.7 of the board, joints included: 0.68 of the
    median here against 0.31 with it)."""
    from studio.imaging import LUMA
    from studio.materials import JOINT_GRIME

    spec = swatch_spec(160, 160, families=("wood",), seed=1, tile_m=0.15)
    spec_path = tmp_path / "wood.json"
    spec_path.write_text(spec_to_json(spec))
    args = ["--spec", str(spec_path), "--out", str(tmp_path / "out"), "--samples", "2", "--no-denoise"]
    proc = run_render([*args, "--threads", "2", "--no-mitsuba"])
    assert proc.returncode == 0, proc.stderr[-2000:]
    frame = load_frame(tmp_path / "out" / "000000", fields=("albedo", "nir_reflectance", "instance"))
    from scipy.ndimage import binary_erosion

    sel = binary_erosion(frame.instance == 1, iterations=2)
    luma = frame.albedo[sel] @ LUMA
    m = spec.material(1)
    darkest_board = min(1.0, m.secondary_color[0] / m.base_color[0]) * (1 - m.variation)
    assert np.percentile(luma, 0.5) / np.median(luma) < darkest_board * (1 - 0.5 * JOINT_GRIME)
    nir = frame.nir_reflectance[sel]  # the same dirt in the NIR band
    darkest_board_nir = min(1.0, m.secondary_nir / m.nir_reflectance) * (1 - m.variation)
    assert np.percentile(nir, 0.5) / np.median(nir) < darkest_board_nir * (1 - 0.5 * JOINT_GRIME)
