"""``--renderer mitsuba`` against Cycles on the same Blender-built scenes (tiny renders in subprocesses).

- On a diffuse test scene (``tests/data/tabletop_diffuse.toml``: rough opaque dielectrics lit by
  sun, sky and a lamp) both renderers' rgb.png agree after the same tone mapping (Standard view =
  sRGB OETF): mean absolute difference below ``RGB_MAD_TOLERANCE`` (measured 2-5 / 255 at
  96x72, docs/studio.md) and the mean linear brightness within 12 %; z_depth agrees to a median
  relative difference below 0.1 % (measured ~1e-5).
- The Mitsuba frame keeps the frame contract, its invariants and the manifest.
- Every material family of every shipped recipe (scenes/*.toml) renders in both renderers.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
from studio_runs import ROOT, dataset_args, run_render
from tolerances import assert_codes_close, assert_maps_close

from frameio import list_frames, load_frame, read_json, read_manifest

pytestmark = [pytest.mark.blender, pytest.mark.slow]

W, H = 64, 48
DIFFUSE_RECIPE = ROOT / "tests" / "data" / "tabletop_diffuse.toml"
RGB_MAD_TOLERANCE = 8.0
"""Mean |rgb_cycles - rgb_mitsuba| over all pixels and channels, in 8-bit sRGB code values."""
FIELDS = (
    "rgb",
    "z_depth",
    "ray_distance",
    "normal",
    "albedo",
    "nir_reflectance",
    "instance",
    "material_id",
    "mask",
)


def _render(
    out: Path,
    recipe: Path,
    renderer: str,
    count: int,
    seed: int = 0,
    width: int = W,
    height: int = H,
    extra: tuple[str, ...] = (),
) -> Path:
    args = dataset_args(out, "unused", count, seed, width, height, 32)
    args[1] = str(recipe)
    args = [a for a in args if a != "--no-denoise"]  # Cycles denoised: closest to converged at 32 spp
    args += ["--view-transform", "Standard", "--renderer", renderer, "--mitsuba-spp", "128", *extra]
    proc = run_render(args)
    assert proc.returncode == 0, f"{renderer} render of {recipe.name} failed:\n{proc.stdout}\n{proc.stderr}"
    return out


@pytest.fixture(scope="module")
def diffuse(tmp_path_factory):
    root = tmp_path_factory.mktemp("mitsuba_renderer")
    return {r: _render(root / r, DIFFUSE_RECIPE, r, count=2, seed=3) for r in ("cycles", "mitsuba")}


def _srgb_to_linear(x: np.ndarray) -> np.ndarray:
    x = x / 255.0
    return np.where(x <= 0.04045, x / 12.92, ((x + 0.055) / 1.055) ** 2.4)


def test_cycles_and_mitsuba_rgb_agree_on_a_diffuse_scene(diffuse):
    pairs = list(zip(list_frames(diffuse["cycles"]), list_frames(diffuse["mitsuba"])))
    assert len(pairs) == 2
    for fc, fm in pairs:
        a = load_frame(fc, fields=("rgb",)).rgb.astype(np.float64)
        b = load_frame(fm, fields=("rgb",)).rgb.astype(np.float64)
        assert a.std() > 5 and b.std() > 5, "degenerate image: the comparison would say nothing"
        mad = np.abs(a - b).mean()
        assert mad < RGB_MAD_TOLERANCE, f"{fc.name}: mean |Cycles - Mitsuba| = {mad:.2f} / 255"
        ratio = _srgb_to_linear(b).mean() / _srgb_to_linear(a).mean()
        assert abs(ratio - 1.0) < 0.12, f"{fc.name}: Mitsuba/Cycles mean linear brightness {ratio:.3f}"


def test_cycles_and_mitsuba_z_depth_agree(diffuse):
    for fc, fm in zip(list_frames(diffuse["cycles"]), list_frames(diffuse["mitsuba"])):
        a = load_frame(fc, fields=("z_depth", "mask", "instance"))
        b = load_frame(fm, fields=("z_depth", "mask", "instance"))
        assert (a.mask == b.mask).mean() > 0.99
        both = a.mask & b.mask
        rel = np.abs(a.z_depth[both] - b.z_depth[both]) / a.z_depth[both]
        assert np.median(rel) < 1e-3, np.median(rel)
        assert (a.instance[both] == b.instance[both]).mean() > 0.98


def test_mitsuba_frame_keeps_the_contract_and_manifest(diffuse):
    out = diffuse["mitsuba"]
    for folder in list_frames(out):
        f = load_frame(folder, fields=FIELDS)
        assert f.rgb.shape == (H, W, 3) and f.rgb.dtype == np.uint8
        assert np.array_equal(f.mask, f.z_depth > 0) and np.array_equal(f.mask, f.instance > 0)
        for name in ("z_depth", "ray_distance", "nir_reflectance"):
            assert np.all(getattr(f, name)[~f.mask] == 0), name
        K = f.K
        u, v = np.meshgrid(np.arange(W), np.arange(H))
        norm = np.sqrt(((u - K[0, 2]) / K[0, 0]) ** 2 + ((v - K[1, 2]) / K[1, 1]) ** 2 + 1)
        np.testing.assert_allclose(f.ray_distance, f.z_depth * norm, rtol=1e-5, atol=1e-6)
        n = f.normal[f.mask]
        np.testing.assert_allclose(np.linalg.norm(n, axis=1), 1.0, atol=1e-4)
        # normals face the camera: n . (pixel ray) < 0
        d = np.stack([(u - K[0, 2]) / K[0, 0], (v - K[1, 2]) / K[1, 1], np.ones_like(u, float)], -1)[f.mask]
        assert np.all((n * d).sum(axis=1) <= 1e-6)
        info = read_json(folder / "scene" / "materials.json")
        mats = info["materials"]
        mids = np.unique(f.material_id[f.mask])
        for mid in mids:  # albedo / NIR maps come from the hit material
            sel = f.material_id == mid
            np.testing.assert_allclose(
                f.albedo[sel], np.broadcast_to(mats[str(mid)]["base_color"], (sel.sum(), 3)), atol=1e-6
            )
            np.testing.assert_allclose(f.nir_reflectance[sel], mats[str(mid)]["nir_reflectance"], atol=1e-6)
        assert not list(folder.glob(".mitsuba_render*")), "the renderer's record was left in the frame"
    records = [json.loads(line) for line in (out / "manifest.jsonl").read_text().splitlines()]
    assert [r["status"] for r in records] == ["ok", "ok"]
    for r in records:
        assert r["renderer"] == "mitsuba"
        assert r["mitsuba"]["variant"].endswith("_rgb") and r["mitsuba"]["spp"] == 128
        t = r["timings_s"]
        assert t["render"] >= t["mitsuba_render"] > 0 and t["mitsuba_ground_truth"] > 0


def test_mitsuba_denoise_brings_a_few_samples_closer_to_the_converged_frame(diffuse, tmp_path):
    """``--mitsuba-denoise``: Open Image Denoise on the Mitsuba render (studio/mitsuba/oidn.py),
    against the fixture's 128-spp frames (same scenes and seeds, no denoiser)."""
    raw = _render(tmp_path / "raw", DIFFUSE_RECIPE, "mitsuba", count=2, seed=3, extra=("--mitsuba-spp", "4"))
    den = _render(
        tmp_path / "den",
        DIFFUSE_RECIPE,
        "mitsuba",
        count=2,
        seed=3,
        extra=("--mitsuba-spp", "4", "--mitsuba-denoise", "high"),
    )
    for ref_dir, raw_dir, den_dir in zip(list_frames(diffuse["mitsuba"]), list_frames(raw), list_frames(den)):
        ref = load_frame(ref_dir, fields=("rgb",)).rgb.astype(np.float64)
        err_raw = np.abs(load_frame(raw_dir, fields=("rgb",)).rgb - ref).mean()
        err_den = np.abs(load_frame(den_dir, fields=("rgb",)).rgb - ref).mean()
        assert err_den < 0.7 * err_raw, (err_den, err_raw)
    (rec_raw, *_), (rec_den, *_) = (list(read_manifest(d).values()) for d in (raw, den))
    assert rec_raw["mitsuba"]["denoise"] is None and rec_raw["timings_s"]["mitsuba_denoise"] == 0
    assert rec_den["mitsuba"]["denoise"] == {"quality": "HIGH", "prefilter": "FAST"}
    assert rec_den["timings_s"]["mitsuba_denoise"] > 0
    assert "oidn" in rec_den["mitsuba"]["versions"] and "oidn" not in rec_raw["mitsuba"]["versions"]


def test_resume_skips_finished_mitsuba_frames(diffuse):
    out = diffuse["mitsuba"]
    before = {p.name: p.stat().st_mtime_ns for p in list_frames(out)}
    _render(out, DIFFUSE_RECIPE, "mitsuba", count=2, seed=3)
    assert {p.name: p.stat().st_mtime_ns for p in list_frames(out)} == before
    assert len((out / "manifest.jsonl").read_text().splitlines()) == 2


@pytest.mark.parametrize("recipe", sorted(p.stem for p in (ROOT / "scenes").glob("*.toml")))
def test_every_material_family_renders_in_both_renderers(tmp_path, recipe):
    families = set()
    for renderer in ("cycles", "mitsuba"):
        out = _render(
            tmp_path / renderer, ROOT / "scenes" / f"{recipe}.toml", renderer, count=1, width=48, height=36
        )
        (folder,) = list_frames(out)
        f = load_frame(folder, fields=("rgb", "z_depth", "mask"))
        assert f.rgb.std() > 1.0, f"{renderer}: flat image"
        assert f.mask.any()
        info = read_json(folder / "scene" / "materials.json")
        families |= {m["mitsuba_rgb_bsdf"] for m in info["materials"].values()}
        if renderer == "mitsuba":
            text = (folder / "scene" / "scene_rgb.xml").read_text()
            assert 'type="dielectric"' in text and 'type="principled"' in text
    # the recipes' glass, mirror/metal and opaque dielectric classes are all in the exported scene
    assert {"dielectric", "principled"} <= families and families & {"conductor", "blend"}


def test_a_recipe_that_chooses_mitsuba_is_rendered_by_it(tmp_path):
    text = DIFFUSE_RECIPE.read_text(encoding="utf-8")
    recipe = tmp_path / "diffuse_mitsuba.toml"
    recipe.write_text(text.replace("[recipe]\n", '[recipe]\nrenderer = "mitsuba"\n', 1), encoding="utf-8")
    args = [a for a in dataset_args(tmp_path / "out", "unused", 1, 0, 32, 24, 4) if a != "--no-denoise"]
    args[1] = str(recipe)
    proc = run_render(args)  # no --renderer: the recipe's choice
    assert proc.returncode == 0, proc.stderr
    (record,) = read_manifest(tmp_path / "out").values()
    assert record["renderer"] == "mitsuba" and record["mitsuba"]["variant"].endswith("_rgb")


def test_mitsuba_renderer_errors_clearly(tmp_path):
    # (without Cycles' --no-denoise, which --renderer mitsuba refuses: it has no denoiser to turn off)
    base = [a for a in dataset_args(tmp_path / "x", "tabletop", 1, 0, W, H, 2) if a != "--no-denoise"]
    proc = run_render([*base, "--renderer", "mitsuba", "--mitsuba-python", str(tmp_path / "nope")])
    assert proc.returncode == 2 and "--mitsuba-python" in proc.stderr
    proc = run_render([*base, "--renderer", "mitsuba", "--view-transform", "Filmic"])
    assert proc.returncode == 2 and "Filmic" in proc.stderr
    proc = run_render([*base, "--renderer", "mitsuba", "--no-mitsuba"])
    assert proc.returncode == 2 and "--no-mitsuba" in proc.stderr


def test_camera_render_module_rerenders_a_frame_in_place(diffuse, tmp_path):
    import shutil
    import subprocess
    import sys

    src = list_frames(diffuse["mitsuba"])[0]
    record = json.loads((diffuse["mitsuba"] / "manifest.jsonl").read_text().splitlines()[0])
    frame = tmp_path / src.name
    shutil.copytree(src, frame)
    (frame / "rgb.png").unlink()
    (frame / "z_depth.exr").unlink()
    spec = read_json(frame / "spec.json")
    seed = (spec["frame_entropy"][0] ^ spec["index"]) % 2**31
    cmd = [sys.executable, "-m", "studio.mitsuba.camera_render", str(frame), "--spp", "128",
           "--max-depth", str(record["mitsuba"]["max_depth"]), "--seed", str(seed)]  # fmt: skip
    assert record["mitsuba"]["denoise"] is None  # the default: the raw render, re-rendered as such
    proc = subprocess.run(cmd, cwd=ROOT, capture_output=True, text=True, timeout=300)
    assert proc.returncode == 0, proc.stderr
    a = load_frame(src, fields=("rgb", "z_depth"))
    b = load_frame(frame, fields=("rgb", "z_depth"))
    # another process (Dr.Jit's thread split is its own): the same ray cast, seed and spp
    assert_maps_close(b.z_depth, a.z_depth, "z_depth")
    assert_codes_close(b.rgb, a.rgb, "rgb")
    (frame / "scene" / "scene_rgb.xml").unlink()
    proc = subprocess.run(cmd, cwd=ROOT, capture_output=True, text=True, timeout=300)
    assert proc.returncode == 2 and "scene_rgb.xml" in proc.stderr


def _bake(tmp_path: Path, view: str, size: int = 41) -> Path:
    import subprocess
    import sys

    out = tmp_path / f"{view}.npz"
    cmd = [sys.executable, "-m", "studio.bake_view_lut", "--view-transform", view, "--size", str(size),
           "--out", str(out)]  # fmt: skip
    proc = subprocess.run(cmd, cwd=ROOT, capture_output=True, text=True, timeout=300)
    assert proc.returncode == 0, proc.stderr
    return out


def _npz(path: Path) -> dict:
    with np.load(path) as z:
        return {k: z[k] for k in z.files}


def test_view_lut_bake_reproduces_the_srgb_oetf_and_the_shipped_agx_lut(tmp_path, reference):
    import shutil

    from studio.bake_view_lut import lattice
    from studio.mitsuba.camera_render import LUT_DIR, srgb_oetf

    std = _npz(_bake(tmp_path, "Standard", size=9))
    nodes = lattice(9, float(std["min_ev"]), float(std["max_ev"]))
    np.testing.assert_allclose(std["lut_u16"] / 65535.0, srgb_oetf(nodes), atol=3e-5)  # pixel order, colour
    baked = _bake(tmp_path, "AgX")  # the default size and range: what the shipped LUT was baked with
    agx = _npz(baked)

    def compare(path: Path) -> None:
        shipped = _npz(path)
        # Blender's OCIO processor runs other SIMD kernels on another CPU model: a few hundred of the
        # 206763 entries land one 16-bit code off (1.5e-5, far below a display's 8-bit step)
        assert_codes_close(agx["lut_u16"], shipped["lut_u16"], f"{path.name} lut_u16")
        for key in ("min_ev", "max_ev", "view_transform"):
            assert agx[key] == shipped[key], key

    # the bake's own npz (the writer of `python -m studio.bake_view_lut`) is what --generate-ref ships
    reference(LUT_DIR / "view_agx.npz", lambda path: shutil.copyfile(baked, path), compare)


def test_agx_view_transform_matches_cycles_too(tmp_path):
    # the CLI default view transform: Blender's AgX (LUT) on both sides
    out = {}
    for renderer in ("cycles", "mitsuba"):
        args = dataset_args(tmp_path / renderer, "unused", 1, 3, W, H, 32)
        args[1] = str(DIFFUSE_RECIPE)
        args = [a for a in args if a != "--no-denoise"] + ["--renderer", renderer, "--mitsuba-spp", "128"]
        proc = run_render(args)
        assert proc.returncode == 0, proc.stderr
        out[renderer] = load_frame(list_frames(tmp_path / renderer)[0], fields=("rgb",)).rgb.astype(
            np.float64
        )
    mad = np.abs(out["cycles"] - out["mitsuba"]).mean()
    assert mad < RGB_MAD_TOLERANCE, f"AgX: mean |Cycles - Mitsuba| = {mad:.2f} / 255"
