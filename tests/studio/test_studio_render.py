"""Blender studio: tiny renders (64x48, 2 samples) in subprocesses.

Geometry is checked against closed-form answers: a tilted plane and spheres at known positions
rendered through a hand-written SceneSpec (``--spec`` replay). Batch behaviour (determinism,
both argument styles, kill + resume, shards, failed frames) uses one shared tiny dataset.
"""

from __future__ import annotations

import dataclasses
import json
import math
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest
from studio_runs import ROOT, dataset_args, ensure_dataset, render_command, run_render
from tolerances import GEOMETRY_ATOL_M, UNIT_ATOL, assert_maps_close, assert_meshes_match

from frameio import list_frames, load_frame, read_exr, read_json
from scenes.sample import look_rotation, sample
from scenes.spec import (
    SPEC_VERSION,
    CameraSpec,
    LightSpec,
    MaterialSpec,
    ObjectSpec,
    SceneSpec,
    WorldSpec,
    rotation_matrix_deg,
    spec_to_json,
)
from studio.materials import nir_range

pytestmark = pytest.mark.blender

W, H = 64, 48
SEED, COUNT = 11, 3
FILES = (
    "rgb.png",
    "z_depth.exr",
    "ray_distance.exr",
    "normal.exr",
    "albedo.exr",
    "nir_reflectance.exr",
    "instance.png",
    "material_id.png",
    "mask.png",
    "camera.json",
    "spec.json",
    "scene/scene.xml",
    "scene/materials.json",
)


GT_FIELDS = ("z_depth", "ray_distance", "albedo", "instance", "normal")


def _frames(folder: Path):
    return sorted(p.name for p in folder.iterdir() if p.is_dir() and p.name.isdigit())


@pytest.fixture(scope="session")
def dataset_a(tmp_path_factory) -> Path:
    """pip-bpy argument style."""
    return ensure_dataset(tmp_path_factory.getbasetemp() / "studio_a", "tabletop", COUNT, SEED, W, H)


@pytest.fixture(scope="session")
def dataset_b(tmp_path_factory) -> Path:
    """The same batch through the ``blender -b -P script -- args`` argument style."""
    return ensure_dataset(
        tmp_path_factory.getbasetemp() / "studio_b", "tabletop", COUNT, SEED, W, H, blender_style=True
    )


# --------------------------------------------------------------------------- closed-form geometry

CAM_POS = np.array([0.3, -0.2, 1.1])
PLANE = dict(location=(0.2, 4.0, 1.3), rotation=(70.0, 0.0, 25.0))  # tilted, fills the view
SPHERES = [
    ((0.3, 2.0, 1.1), 0.12),
    ((-0.55, 2.5, 1.45), 0.1),
    ((0.95, 2.4, 0.75), 0.1),
    ((0.1, 1.6, 0.8), 0.06),
]


def _geometry_spec(index: int = 0, mesh_path: str = "") -> SceneSpec:
    R = look_rotation(90.0, 0.0, 0.0)
    M = np.eye(4)
    M[:3, :3], M[:3, 3] = R, CAM_POS
    mats = (
        MaterialSpec(1, "m001_grey", "test", (0.5, 0.5, 0.5), 0.5, 0.8, 0.0, 0.0, 1.5),
        MaterialSpec(2, "m002_dark", "test", (0.02, 0.02, 0.02), 0.03, 0.8, 0.0, 0.0, 1.5),
    )
    objs = [
        ObjectSpec(
            1,
            "o0001_plane",
            "plane",
            PLANE["location"],
            PLANE["rotation"],
            (40.0, 40.0, 1.0),
            1,
            "room",
            "wall",
        )
    ]
    for k, (c, r) in enumerate(SPHERES, start=2):
        objs.append(
            ObjectSpec(
                k,
                f"o{k:04d}_ball",
                "sphere",
                c,
                (0.0, 0.0, 0.0),
                (2 * r, 2 * r, 2 * r),
                2,
                f"ball_{k}",
                "clutter",
            )
        )
    if mesh_path:
        objs.append(
            ObjectSpec(
                len(objs) + 1,
                "o0099_mesh",
                "mesh",
                (0.0, 3.0, 1.0),
                (0, 0, 0),
                (0.2, 0.2, 0.2),
                1,
                "m",
                "clutter",
                mesh_path=mesh_path,
            )
        )
    return SceneSpec(
        spec_version=SPEC_VERSION,
        recipe="test_geometry",
        recipe_sha256="",
        dataset_seed=0,
        index=index,
        frame_entropy=(0, index),
        camera_attempts=1,
        camera=CameraSpec(W, H, 70.0, tuple(tuple(r) for r in M.tolist()), 0.01, 100.0),
        world=WorldSpec((0.5, 0.5, 0.5), 1.0, 0.0),
        materials=mats,
        objects=tuple(objs),
        lights=(LightSpec("sun", "sun", (0, 0, 10), (20.0, 0.0, 30.0), 3.0, (1, 1, 1), 0.5, 0.5),),
    )


@pytest.fixture(scope="session")
def geometry(tmp_path_factory):
    root = tmp_path_factory.getbasetemp() / "studio_geometry"
    root.mkdir(exist_ok=True)
    good, bad = root / "good.json", root / "bad.json"
    good.write_text(spec_to_json(_geometry_spec(0)))
    bad.write_text(spec_to_json(_geometry_spec(1, mesh_path=str(root / "missing_chair.obj"))))
    proc = run_render(
        [
            "--spec",
            str(bad),
            str(good),
            "--out",
            str(root / "ds"),
            "--samples",
            "2",
            "--no-denoise",
            "--threads",
            "2",
        ]
    )
    return root / "ds", proc


def _camera_rays(frame):
    u, v = np.meshgrid(np.arange(frame.width, dtype=np.float64), np.arange(frame.height, dtype=np.float64))
    K = frame.K
    return np.stack([(u - K[0, 2]) / K[0, 0], (v - K[1, 2]) / K[1, 1], np.ones_like(u)], axis=-1)


def test_plane_at_known_distance(geometry):
    folder, proc = geometry
    frame = load_frame(folder / "000000", fields=("z_depth", "ray_distance", "mask", "instance", "normal"))
    Rwc = frame.world_from_camera[:3, :3]
    n_c = Rwc.T @ np.array(rotation_matrix_deg(PLANE["rotation"]))[:, 2]
    p_c = Rwc.T @ (np.array(PLANE["location"]) - frame.world_from_camera[:3, 3])
    rays = _camera_rays(frame)
    z_plane = (n_c @ p_c) / (rays @ n_c)  # z of the plane along each pixel-centre ray
    on_plane = frame.instance == 1
    assert on_plane.mean() > 0.7 and frame.mask.all()
    rel = np.abs(frame.z_depth[on_plane] - z_plane[on_plane]) / z_plane[on_plane]
    assert rel.max() < 0.001, rel.max()  # measured ~2e-5: the ray passes through the pixel centre
    assert np.median(rel) < 1e-4
    # ray_distance is z_depth times |K^-1 (u, v, 1)| at pixel centres
    norms = np.linalg.norm(rays, axis=-1)
    assert np.allclose(frame.ray_distance, frame.z_depth * norms, rtol=1e-6)
    # normals are the plane's normal in the OpenCV camera frame, facing the camera
    n_expected = n_c if n_c[2] < 0 else -n_c
    assert np.allclose(frame.normal[on_plane], n_expected, atol=2e-3)


def test_projected_sphere_centres_land_on_their_pixels(geometry):
    folder, _ = geometry
    frame = load_frame(folder / "000000", fields=("z_depth", "instance"))
    cam_from_world = np.linalg.inv(frame.world_from_camera)
    rays = _camera_rays(frame)
    o = frame.world_from_camera[:3, 3]
    for k, (c, r) in enumerate(SPHERES, start=2):
        pc = cam_from_world @ np.array([*c, 1.0])
        uv = frame.K @ (pc[:3] / pc[2])
        col, row = int(round(uv[0])), int(round(uv[1]))
        assert 0 <= col < W and 0 <= row < H
        assert frame.instance[row, col] == k, (
            k,
            col,
            row,
            frame.instance[row - 1 : row + 2, col - 1 : col + 2],
        )
        # depth there: first intersection of the pixel-centre ray with the sphere (z of the hit)
        d = frame.world_from_camera[:3, :3] @ rays[row, col]
        a, b, cc = d @ d, 2 * d @ (o - c), (o - c) @ (o - c) - r * r
        t = (-b - math.sqrt(b * b - 4 * a * cc)) / (2 * a)  # ray param: z = t since rays have z = 1
        assert frame.z_depth[row, col] == pytest.approx(t, rel=0.005)


def test_every_pixel_is_its_centre_ray_no_mixing_across_edges(geometry):
    folder, _ = geometry
    frame = load_frame(folder / "000000", fields=("z_depth", "instance"))
    M = frame.world_from_camera
    rays = _camera_rays(frame).reshape(-1, 3)  # z = 1, so the ray parameter t is z_depth
    d, o = rays @ M[:3, :3].T, M[:3, 3]
    n = np.array(rotation_matrix_deg(PLANE["rotation"]))[:, 2]
    candidates = [((np.array(PLANE["location"]) - o) @ n) / (d @ n)]
    for c, r in SPHERES:
        oc = o - np.array(c)
        a, b, cc = (d * d).sum(1), 2 * d @ oc, oc @ oc - r * r
        disc = b * b - 4 * a * cc
        with np.errstate(invalid="ignore"):
            candidates.append(np.where(disc >= 0, (-b - np.sqrt(np.maximum(disc, 0))) / (2 * a), np.inf))
    candidates = np.stack(candidates, 1)
    expected = candidates.min(1).reshape(frame.height, frame.width)
    z = frame.z_depth
    rel = np.abs(z - expected) / expected
    # all but the pixels whose centre ray grazes a silhouette (the UV sphere is a polygon) agree
    assert (rel < 0.005).mean() > 0.99
    # and no pixel is a blend: each value is one of the surfaces its centre ray meets
    finite = np.where(np.isfinite(candidates), candidates, 1e30)
    rel_any = np.abs(z.reshape(-1, 1) - finite) / finite
    assert np.all(rel_any.min(1) < 0.005)


def test_missing_mesh_fails_that_frame_and_the_batch_goes_on(geometry):
    folder, proc = geometry
    assert proc.returncode == 1, proc.stderr  # 1 = some frame failed
    assert _frames(folder) == ["000000"]
    records = [json.loads(line) for line in (folder / "manifest.jsonl").read_text().splitlines()]
    by_frame = {r["frame"]: r for r in records}
    assert by_frame["000001"]["status"] == "failed"
    assert (
        "missing_chair.obj" in by_frame["000001"]["error"]
        and "mesh file not found" in by_frame["000001"]["error"]
    )
    assert by_frame["000000"]["status"] == "ok"
    assert not list(folder.glob(".*tmp*")), "failed frame left a temporary folder"


# --------------------------------------------------------------------------- frame contract


def test_frame_contract(dataset_a):
    frames = list_frames(dataset_a)
    assert [f.name for f in frames] == [f"{i:06d}" for i in range(COUNT)]
    for folder in frames:
        for name in FILES:
            assert (folder / name).is_file(), folder / name
        f = load_frame(
            folder,
            fields=(
                "rgb",
                "z_depth",
                "ray_distance",
                "normal",
                "albedo",
                "nir_reflectance",
                "mask",
                "instance",
                "material_id",
            ),
        )
        assert f.rgb.shape == (H, W, 3) and f.rgb.dtype == np.uint8
        for name in ("z_depth", "ray_distance", "nir_reflectance"):
            raw = read_exr(folder / f"{name}.exr")
            assert raw.shape == (H, W) and raw.dtype == np.float32, name  # single channel on disk
        for name in ("normal", "albedo"):
            assert read_exr(folder / f"{name}.exr").shape == (H, W, 3)
        assert f.instance.dtype == np.uint16 and f.material_id.dtype == np.uint16
        m = f.mask
        assert m.any()
        assert np.array_equal(m, f.z_depth > 0) and np.array_equal(m, f.instance > 0)
        assert (
            np.all(f.ray_distance[~m] == 0)
            and np.all(f.normal[~m] == 0)
            and np.all(f.nir_reflectance[~m] == 0)
        )
        assert np.allclose(np.linalg.norm(f.normal[m], axis=-1), 1.0, atol=1e-4)
        assert np.all(f.ray_distance[m] >= f.z_depth[m])
        # normals face the camera: n . (point - camera) < 0 for almost every pixel
        pts = _camera_rays(f) * f.z_depth[..., None]
        facing = np.einsum("hwc,hwc->hw", f.normal, pts)[m]
        assert (facing < 0).mean() > 0.97
        cam = read_json(folder / "camera.json")
        spec = json.loads((folder / "spec.json").read_text())
        assert cam["K"][0][2] == W / 2 - 0.5 and cam["K"][1][2] == H / 2 - 0.5
        assert cam["versions"]["blender"].startswith("5.") or cam["versions"]["blender"].startswith("4.")
        assert cam["world_from_camera"] == spec["camera"]["world_from_camera"]
        # material ids and NIR reflectance agree with the spec's materials: exactly for uniform
        # materials, between the two surfaces of a pattern (+- its variation) for textured ones
        for mm in spec["materials"]:
            sel = m & (f.material_id == mm["material_id"])
            if not sel.any():
                continue
            if mm["pattern"] == "none":
                assert np.allclose(f.nir_reflectance[sel], mm["nir_reflectance"], atol=1e-6)
            else:
                lo, hi = nir_range(mm["pattern"], mm["nir_reflectance"], mm["secondary_nir"], mm["variation"])
                lo, hi = lo - 1e-4, hi + 1e-4
                assert lo <= f.nir_reflectance[sel].min() and f.nir_reflectance[sel].max() <= hi, mm["name"]


def test_spec_json_is_the_sampler_output(dataset_a):
    from scenes.recipe import Dist, load_recipe

    recipe = load_recipe(ROOT / "scenes" / "tabletop.toml")
    cam = dict(recipe.sections["camera"])
    cam["width"] = Dist("const", (W,), 8, 8192, integer=True)
    cam["height"] = Dist("const", (H,), 8, 8192, integer=True)
    import dataclasses

    recipe = dataclasses.replace(recipe, sections={**recipe.sections, "camera": cam})
    for i in range(COUNT):
        assert (dataset_a / f"{i:06d}" / "spec.json").read_text() == spec_to_json(sample(recipe, SEED, i))


def test_manifest_lines(dataset_a):
    records = [json.loads(line) for line in (dataset_a / "manifest.jsonl").read_text().splitlines()]
    assert [r["frame"] for r in records] == [f"{i:06d}" for i in range(COUNT)]
    for r in records:
        assert r["status"] == "ok" and r["seed"] == SEED and r["versions"]["blender"]
        assert set(r["timings_s"]) >= {"build", "render", "ground_truth_render", "write", "export", "total"}


def test_denoiser_and_sampling_settings_reach_cycles_and_the_manifest(geometry, tmp_path):
    """--denoise-quality / --denoise-prefilter / --sampling-pattern: recorded in the manifest, and
    they change the denoised image of the same 2-sample render (same seed), so Cycles got them;
    the ground truth does not follow the beauty's sampling pattern."""
    spec = geometry[0].parent / "good.json"
    common = ["--spec", str(spec), "--samples", "2", "--threads", "2", "--no-mitsuba"]
    outs = {}
    for name, extra in (
        ("high", []),
        ("fast", ["--denoise-quality", "fast", "--denoise-prefilter", "NONE"]),
        ("blue", ["--sampling-pattern", "blue_noise"]),
    ):
        proc = run_render([*common, "--out", str(tmp_path / name), *extra])
        assert proc.returncode == 0, proc.stderr[-2000:]
        outs[name] = tmp_path / name
    record = json.loads((outs["fast"] / "manifest.jsonl").read_text().splitlines()[-1])
    assert record["render"]["denoise_quality"] == "FAST" and record["render"]["denoise_prefilter"] == "NONE"
    default = json.loads((outs["high"] / "manifest.jsonl").read_text().splitlines()[-1])["render"]
    assert (default["denoise_quality"], default["denoise_prefilter"]) == ("HIGH", "ACCURATE")
    assert default["sampling_pattern"] == "TABULATED_SOBOL"
    blue = json.loads((outs["blue"] / "manifest.jsonl").read_text().splitlines()[-1])["render"]
    assert blue["sampling_pattern"] == "BLUE_NOISE"
    frame = list_frames(outs["high"])[0].name
    a, b, c = (load_frame(outs[n] / frame, ("rgb",)).rgb.astype(int) for n in ("high", "fast", "blue"))
    assert np.abs(a - b).mean() > 0.05
    assert np.abs(a - c).mean() > 0.05
    # two processes (same build, --threads 2): the ground truth to the tolerances of tolerances.py;
    # normals differ between runs by a float32 rounding in a few pixels (also between "high" and
    # "fast", whose ground truth renders the same), measured < 1e-6
    gt = {n: load_frame(outs[n] / frame, GT_FIELDS) for n in ("high", "blue")}
    for field in GT_FIELDS:
        a, b = getattr(gt["blue"], field), getattr(gt["high"], field)
        if field == "instance":  # labels, rounded from the first-sample index pass: exact
            assert np.array_equal(a, b), field
        else:
            atol = GEOMETRY_ATOL_M if field in ("z_depth", "ray_distance") else UNIT_ATOL
            assert_maps_close(a, b, field, atol=atol)


def test_light_tree_setting_reaches_cycles_and_the_manifest(tmp_path):
    """--light-tree off: recorded in the manifest, and with three lamps of unequal power (a sun and
    two point lamps) the same 4-sample render (same seed) comes out otherwise, so Cycles sampled
    its lamps another way; the ground truth, rendered unlit, is the same."""
    lamps = (
        LightSpec("sun", "sun", (0, 0, 10), (20.0, 0.0, 30.0), 3.0, (1, 1, 1), 0.5, 0.5),
        LightSpec("point", "lamp_near", (0.6, 1.4, 1.6), (0.0, 0.0, 0.0), 40.0, (1, 0.8, 0.6), 0.05, 0.0),
        LightSpec("point", "lamp_far", (-1.5, 3.0, 2.2), (0.0, 0.0, 0.0), 400.0, (0.7, 0.8, 1), 0.1, 0.0),
    )
    spec = tmp_path / "lamps.json"
    spec.write_text(spec_to_json(dataclasses.replace(_geometry_spec(0), lights=lamps)))
    common = ["--spec", str(spec), "--samples", "4", "--threads", "2", "--no-mitsuba"]
    outs = {}
    for name, extra in (("tree", []), ("power", ["--light-tree", "OFF"])):
        proc = run_render([*common, "--out", str(tmp_path / name), *extra])
        assert proc.returncode == 0, proc.stderr[-2000:]
        outs[name] = tmp_path / name
    settings = {
        n: json.loads((outs[n] / "manifest.jsonl").read_text().splitlines()[-1])["render"] for n in outs
    }
    assert settings["tree"]["light_tree"] is True and settings["power"]["light_tree"] is False
    frame = list_frames(outs["tree"])[0].name
    tree, power = (load_frame(outs[n] / frame, ("rgb", *GT_FIELDS)) for n in ("tree", "power"))
    assert np.abs(tree.rgb.astype(int) - power.rgb.astype(int)).mean() > 0.05
    for field in GT_FIELDS:
        a, b = getattr(power, field), getattr(tree, field)
        if field == "instance":
            assert np.array_equal(a, b), field
        else:
            atol = GEOMETRY_ATOL_M if field in ("z_depth", "ray_distance") else UNIT_ATOL
            assert_maps_close(a, b, field, atol=atol)


# --------------------------------------------------------------------------- batches


def _assert_same(a: Path, b: Path, frames, meshes: bool = True):
    """Frames of ``b`` are those of ``a``; ``meshes``: ``b`` has the Mitsuba export too."""
    for name in frames:
        assert (a / name / "spec.json").read_bytes() == (b / name / "spec.json").read_bytes(), name
        # rendered by two processes: to the geometry tolerance, not bit for bit
        z = [read_exr(d / name / "z_depth.exr") for d in (a, b)]
        assert_maps_close(z[1], z[0], f"{name} z_depth")
        # the Mitsuba export of the same frame: same meshes, triangles in the same order (spheres
        # came out of bmesh in another order in every process until studio.build sorted them)
        if meshes:
            dirs = [d / name / "scene" / "meshes" for d in (a, b)]
            assert assert_meshes_match(dirs[1], dirs[0], f"{name} meshes") > 0, name


def test_same_seed_twice_and_both_argument_styles(dataset_a, dataset_b):
    _assert_same(dataset_a, dataset_b, [f"{i:06d}" for i in range(COUNT)])


@pytest.mark.slow
def test_killed_batch_resumes_to_the_same_result(dataset_a, tmp_path):
    out = tmp_path / "killed"
    # the `dtof render` entry point, slower frames (more samples) so that the kill lands mid-batch
    args = [*dataset_args(out, "tabletop", COUNT, SEED, W, H, 256), "--adaptive-threshold", "0"]
    proc = subprocess.Popen(
        [sys.executable, "-m", "dtof.cli", "render", *args],
        cwd=ROOT,
        stdout=subprocess.DEVNULL,
        stderr=subprocess.DEVNULL,
        start_new_session=True,
    )
    try:
        deadline = time.time() + 120
        while time.time() < deadline and not (out / "000000").is_dir():
            time.sleep(0.01)
        assert (out / "000000").is_dir(), "first frame never finished"  # kill during frame 1
    finally:
        os.killpg(proc.pid, signal.SIGKILL)
        proc.wait()
    finished = _frames(out)
    assert 1 <= len(finished) < COUNT, finished
    for name in finished:  # whatever looks finished is complete
        for f in FILES:
            assert (out / name / f).is_file(), (name, f)
    first_mtime = (out / "000000" / "z_depth.exr").stat().st_mtime_ns
    done = run_render(dataset_args(out, "tabletop", COUNT, SEED, W, H, 2))
    assert done.returncode == 0, done.stderr
    assert f"{len(finished)} finished" in done.stderr
    assert (out / "000000" / "z_depth.exr").stat().st_mtime_ns == first_mtime  # skipped, not re-rendered
    assert not list(out.glob(".*tmp*"))
    _assert_same(dataset_a, out, [f"{i:06d}" for i in range(COUNT)])


@pytest.mark.slow
def test_shards_split_the_batch_deterministically(dataset_a, tmp_path):
    out = tmp_path / "sharded"
    for shard in ("1/2", "0/2"):
        proc = run_render(
            [*dataset_args(out, "tabletop", COUNT, SEED, W, H, 2), "--shard", shard, "--no-mitsuba"]
        )
        assert proc.returncode == 0, proc.stderr
        if shard == "1/2":
            assert _frames(out) == ["000001"]
    _assert_same(dataset_a, out, [f"{i:06d}" for i in range(COUNT)], meshes=False)


def test_bad_recipe_exits_with_the_key_path(tmp_path):
    bad = tmp_path / "bad.toml"
    bad.write_text(
        (ROOT / "scenes" / "tabletop.toml").read_text().replace("objects = {int = [4, 14]}", "objects = -3")
    )
    proc = subprocess.run(
        render_command(["--recipe", str(bad), "--count", "1", "--out", str(tmp_path / "o")]),
        cwd=ROOT,
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert proc.returncode == 2
    assert f"{bad}: tabletop.objects: value -3 out of range" in proc.stderr
    assert not (tmp_path / "o" / "000000").exists()


@pytest.mark.slow
@pytest.mark.parametrize("sig", [signal.SIGINT, signal.SIGTERM])
def test_interrupt_discards_the_frame_in_progress(tmp_path, sig):
    out = tmp_path / "interrupted"
    # The signal is handled when Cycles returns from the render in progress (it swallows Python
    # exceptions there and writes its image): the batch must discard that frame, record it and
    # exit with 128 + signal.
    proc = subprocess.Popen(
        render_command([*dataset_args(out, "tabletop", COUNT, SEED, W, H, 256), "--adaptive-threshold", "0"]),
        cwd=ROOT,
        stdout=subprocess.DEVNULL,
        stderr=subprocess.PIPE,
        text=True,
    )
    deadline = time.time() + 120
    while time.time() < deadline and not (out.is_dir() and list(out.glob(".000000.tmp-*"))):
        time.sleep(0.01)
    proc.send_signal(sig)
    _, err = proc.communicate(timeout=120)
    assert proc.returncode == 128 + sig, err
    assert _frames(out) == []
    assert not list(out.glob(".*tmp*"))
    last = json.loads((out / "manifest.jsonl").read_text().splitlines()[-1])
    assert last["frame"] == "000000" and last["status"] == "interrupted"


def test_preview_contact_sheet_and_index(dataset_a, tmp_path):
    from frameio import read_rgb
    from sensors.preview import PANELS, make_preview

    sheet = make_preview(dataset_a, tmp_path / "preview", width=128, progress=False)
    img = read_rgb(sheet)
    panel_h = round(H * 128 / W)
    assert img.shape == (COUNT * (panel_h + 2), 4 * (128 + 2), 3)
    html_text = (tmp_path / "preview" / "index.html").read_text()
    assert all(f"{i:06d}.png" in html_text for i in range(COUNT)) and "contact_sheet.png" in html_text
    # the z_depth panel is black exactly where the frame has no hit (nearest-neighbour upscaling)
    frame = load_frame(dataset_a / "000000", fields=("z_depth",))
    panel = PANELS["z_depth"][1](frame, W)  # same size as the frame: 1:1
    rows = slice(30, None)  # below the text label
    assert np.array_equal(panel[rows].sum(axis=-1) == 0, (frame.z_depth == 0)[rows])
    with pytest.raises(ValueError, match="unknown panel"):
        make_preview(dataset_a, tmp_path / "p2", panels=("rgb", "sensor_overlay"), progress=False)
