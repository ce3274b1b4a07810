"""Lens distortion and the photo pipeline through Blender (tiny 64x48 renders in two subprocesses).

One hand-written scene (a tilted plane and spheres) is replayed as six specs: pinhole, distorted
(barrel + tangential), auto exposure, auto exposure + noise, auto exposure + JPEG, distorted with
vignetting, defocus and motion blur; a second
process renders the noisy spec again for determinism.
"""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
from studio_runs import ROOT, run_render
from tolerances import assert_codes_close, assert_maps_close

from frameio import load_frame, read_camera, read_exr, read_json, read_png16, read_rgb
from frameio.lens import distort_normalized, pixel_rays
from scenes.sample import look_rotation
from scenes.spec import (
    SPEC_VERSION,
    CameraSpec,
    LightSpec,
    MaterialSpec,
    ObjectSpec,
    PhotoSpec,
    SceneSpec,
    WorldSpec,
    spec_from_json,
    spec_to_json,
)
from studio.imaging import sharpen

pytestmark = [pytest.mark.blender, pytest.mark.slow]

W, H = 64, 48
DISTORTION = (-0.12, 0.02, 0.002, -0.003, 0.0)
AUTO = PhotoSpec(auto_exposure=True, exposure_target=0.18)
NOISY = dataclasses.replace(AUTO, noise_shot=0.03, noise_read=0.01, noise_seed=1234)
JPEG = dataclasses.replace(AUTO, jpeg_quality=15)
LENS = PhotoSpec(vignetting=0.8, defocus_sigma_frac=0.01, motion_blur_frac=0.02, motion_blur_angle_deg=30.0)
SHARP = dataclasses.replace(AUTO, sharpen_amount=1.5, sharpen_sigma_px=1.0)


def _spec(index: int, distortion=(0.0,) * 5, photo: PhotoSpec | None = None) -> SceneSpec:
    M = np.eye(4)
    M[:3, :3], M[:3, 3] = look_rotation(90.0, -5.0, 0.0), (0.3, -0.2, 1.1)
    mats = (
        MaterialSpec(1, "m001_grey", "test", (0.5, 0.45, 0.4), 0.5, 0.8, 0.0, 0.0, 1.5),
        MaterialSpec(2, "m002_dark", "test", (0.05, 0.1, 0.3), 0.1, 0.6, 0.0, 0.0, 1.5),
    )
    plane = ObjectSpec(
        1, "o0001_plane", "plane", (0.2, 4.0, 1.3), (70.0, 0.0, 25.0), (40, 40, 1), 1, "r", "wall"
    )
    balls = [
        ObjectSpec(k, f"o{k:04d}_ball", "sphere", c, (0, 0, 0), (2 * r,) * 3, 2, f"b{k}", "clutter")
        for k, (c, r) in enumerate(
            [((0.3, 2.0, 1.1), 0.15), ((-0.5, 2.5, 1.4), 0.12), ((0.9, 2.4, 0.8), 0.12)], 2
        )
    ]
    return SceneSpec(
        spec_version=SPEC_VERSION,
        recipe="test_camera_photo",
        recipe_sha256="",
        dataset_seed=0,
        index=index,
        frame_entropy=(index, index),  # Cycles seed entropy ^ index = 0 for all: only lens/photo differ
        camera_attempts=1,
        camera=CameraSpec(W, H, 70.0, tuple(map(tuple, M.tolist())), 0.01, 100.0, distortion),
        world=WorldSpec((0.5, 0.5, 0.5), 1.0, 0.0),
        materials=mats,
        objects=(plane, *balls),
        photo=photo or PhotoSpec(),
        lights=(LightSpec("sun", "sun", (0, 0, 10), (20.0, 0.0, 30.0), 3.0, (1, 1, 1), 0.5, 0.5),),
    )


SPECS = {
    0: _spec(0),
    1: _spec(1, DISTORTION),
    2: _spec(2, photo=AUTO),
    3: _spec(3, photo=NOISY),
    4: _spec(4, photo=JPEG),
    5: _spec(5, DISTORTION, photo=LENS),
    6: _spec(6, photo=SHARP),
}
ARGS = ["--samples", "8", "--no-denoise", "--threads", "2", "--view-transform", "Standard", "--no-mitsuba"]


@pytest.fixture(scope="module")
def frames(tmp_path_factory):
    root = tmp_path_factory.mktemp("camera_photo")
    paths = []
    for i, spec in SPECS.items():
        paths.append(root / f"spec{i}.json")
        paths[-1].write_text(spec_to_json(spec))
    proc = run_render(["--spec", *map(str, paths), "--out", str(root / "a"), *ARGS])
    assert proc.returncode == 0, proc.stderr[-3000:]
    proc = run_render(["--spec", str(paths[3]), "--out", str(root / "b"), *ARGS])
    assert proc.returncode == 0, proc.stderr[-3000:]
    return root


def test_distortion_is_recorded_and_undistorting_z_depth_gives_the_pinhole_render(frames):
    pin, dist = frames / "a" / "000000", frames / "a" / "000001"
    cam = read_camera(dist)
    assert cam.distortion.tolist() == list(DISTORTION)
    assert read_camera(pin).distortion.tolist() == [0.0] * 5  # pinhole frames record zeros
    assert spec_from_json((dist / "spec.json").read_text()).camera.distortion == DISTORTION
    z_pin, z_dist = read_exr(pin / "z_depth.exr"), read_exr(dist / "z_depth.exr")
    # undistort: pinhole pixel -> its ray -> distorted pixel (model from camera.json), nearest sample
    u, v = np.meshgrid(np.arange(W, dtype=float), np.arange(H, dtype=float))
    K = cam.K
    xd, yd = distort_normalized((u - K[0, 2]) / K[0, 0], (v - K[1, 2]) / K[1, 1], cam.distortion)
    ud, vd = K[0, 0] * xd + K[0, 2], K[1, 1] * yd + K[1, 2]
    inside = (ud > -0.5) & (ud < W - 0.5) & (vd > -0.5) & (vd < H - 0.5)
    assert inside.mean() > 0.9  # barrel: the distorted image sees more than the pinhole
    # inverse depth (linear in the image on a plane) interpolated where the 4 neighbours are one object
    inst = read_png16(dist / "instance.png")
    x0 = np.clip(np.floor(ud).astype(int), 0, W - 2)
    y0 = np.clip(np.floor(vd).astype(int), 0, H - 2)
    fx, fy = np.clip(ud - x0, 0, 1), np.clip(vd - y0, 0, 1)
    corners = [(y0, x0), (y0, x0 + 1), (y0 + 1, x0), (y0 + 1, x0 + 1)]
    weights = [(1 - fx) * (1 - fy), fx * (1 - fy), (1 - fx) * fy, fx * fy]
    one_object = np.all([inst[r, c] == inst[y0, x0] for r, c in corners], axis=0) & (inst[y0, x0] > 0)
    inv = sum(w / np.maximum(z_dist[r, c], 1e-9) for w, (r, c) in zip(weights, corners))
    z_back = 1.0 / inv
    # away from depth edges: the pinhole pixel and its 3x3 neighbours are on one object
    inst_pin = read_png16(pin / "instance.png")
    pad = np.pad(inst_pin, 1, mode="edge")
    nb = np.stack([pad[1 + dy : 1 + dy + H, 1 + dx : 1 + dx + W] for dy in (-1, 0, 1) for dx in (-1, 0, 1)])
    smooth = inside & one_object & (inst_pin > 0) & (nb == inst_pin).all(0)
    rel = np.abs(z_back[smooth] - z_pin[smooth]) / z_pin[smooth]
    assert smooth.sum() > 0.6 * W * H, smooth.sum()
    assert np.median(rel) < 1e-3 and np.percentile(rel, 99) < 0.01, (np.median(rel), np.percentile(rel, 99))
    # the distortion really moved things: the same comparison without it is much worse off-centre
    rel_plain = np.abs(z_dist[smooth] - z_pin[smooth]) / z_pin[smooth]
    assert np.percentile(rel_plain, 99) > 5 * np.percentile(rel, 99)


def test_distorted_frame_invariants(frames):
    folder = frames / "a" / "000001"
    with pytest.raises(ValueError, match="000001.*lens distortion"):
        load_frame(folder)  # pinhole-only readers refuse, naming the frame
    f = load_frame(
        folder, ("z_depth", "ray_distance", "mask", "instance", "normal", "rgb"), allow_distortion=True
    )
    assert np.array_equal(f.mask, f.z_depth > 0) and np.array_equal(f.mask, f.instance > 0)
    x, y = pixel_rays(f.K, W, H, f.distortion)
    assert np.allclose(f.ray_distance, f.z_depth * np.sqrt(x * x + y * y + 1), rtol=1e-5)
    n = np.linalg.norm(f.normal[f.mask], axis=-1)
    assert np.allclose(n, 1.0, atol=1e-3)
    # the ids take one value of the pinhole render (nearest), never a blend: ids stay in the id set
    assert set(np.unique(f.instance)) <= {1, 2, 3, 4}


def _srgb_to_linear(rgb: np.ndarray) -> np.ndarray:
    c = rgb.astype(np.float64) / 255.0
    return np.where(c <= 0.04045, c / 12.92, ((c + 0.055) / 1.055) ** 2.4)


def test_auto_exposure_hits_its_target_and_is_recorded(frames):
    folder = frames / "a" / "000002"
    photo = read_json(folder / "camera.json")["photo"]
    assert photo["metered_luminance"] * photo["exposure_scale"] == pytest.approx(0.18, rel=1e-9)
    lin = _srgb_to_linear(read_rgb(folder / "rgb.png"))  # Standard view: plain sRGB OETF
    Y = lin @ np.array([0.2126, 0.7152, 0.0722])
    assert float(np.exp(np.mean(np.log(np.maximum(Y, 1e-4))))) == pytest.approx(0.18, rel=0.05)


def _local_std(img: np.ndarray) -> float:
    g = img.astype(np.float64).mean(axis=-1)
    h, w = (s // 4 * 4 for s in g.shape)
    return float(np.median(g[:h, :w].reshape(h // 4, 4, w // 4, 4).std(axis=(1, 3))))


def test_noise_is_deterministic_and_raises_local_std(frames):
    noisy_a, noisy_b = frames / "a" / "000003" / "rgb.png", frames / "b" / "000003" / "rgb.png"
    # same spec (noise seed), another process: within a code value; another noise draw is not
    # (shot 0.03 + read 0.01 move most pixels by several code values)
    assert_codes_close(read_rgb(noisy_b), read_rgb(noisy_a), "noisy rgb.png")
    clean = read_rgb(frames / "a" / "000002" / "rgb.png")
    assert _local_std(read_rgb(noisy_a)) > 1.5 * _local_std(clean) + 0.5
    gt = [read_exr(frames / "a" / f / "z_depth.exr") for f in ("000000", "000002", "000003", "000004")]
    # photo effects never touch ground truth; exact by construction: one process (--threads 2)
    # renders the same scene with the same Cycles seed (frame_entropy ^ index = 0) for each frame
    assert all(np.array_equal(gt[0], g) for g in gt[1:])


def test_jpeg_adds_8x8_block_edges(frames):
    clean = read_rgb(frames / "a" / "000002" / "rgb.png").astype(np.float64).mean(-1)
    jpeg = read_rgb(frames / "a" / "000004" / "rgb.png").astype(np.float64).mean(-1)

    def blockiness(g):
        d = np.abs(np.diff(g, axis=1))
        at_edges = d[:, 7::8].mean()
        inside = np.delete(d, np.s_[7::8], axis=1).mean()
        return at_edges / max(inside, 1e-6)

    assert blockiness(jpeg) > 1.3 * blockiness(clean)
    assert read_json(frames / "a" / "000004" / "camera.json")["photo"]["jpeg_quality"] == 15


def test_sharpening_is_the_unsharp_mask_of_the_developed_frame(frames):
    # frames 2 and 6 are the same render (same Cycles seed) and exposure; 6 is sharpened after
    # the view transform, before any JPEG: exactly studio.imaging.sharpen of frame 2's rgb.png
    plain, sharp = (read_rgb(frames / "a" / f / "rgb.png") for f in ("000002", "000006"))
    np.testing.assert_array_equal(sharp, sharpen(plain, 1.5, 1.0))
    assert _local_std(sharp) > 1.2 * _local_std(plain)
    photo = read_json(frames / "a" / "000006" / "camera.json")["photo"]
    assert photo["sharpen_amount"] == 1.5 and photo["sharpen_sigma_px"] == 1.0
    gt = [read_exr(frames / "a" / f / "z_depth.exr") for f in ("000002", "000006")]
    assert np.array_equal(*gt)  # ground truth untouched


def test_mitsuba_renderer_renders_lens_distortion_like_cycles(tmp_path):
    """A distorted spec through ``--renderer mitsuba``: the frame has the frame's size and
    distortion, its z_depth agrees with Cycles' distorted render (the same wider pinhole render
    and lens warp), and scene/ is what the Cycles path exports (the pinhole render view is undone)."""
    spec = tmp_path / "distorted.json"
    spec.write_text(spec_to_json(SPECS[1]))
    common = ["--spec", str(spec), "--view-transform", "Standard", "--threads", "2"]
    mi, cy = tmp_path / "mi", tmp_path / "cy"
    proc = run_render([*common, "--out", str(mi), "--renderer", "mitsuba", "--mitsuba-spp", "16"])
    assert proc.returncode == 0, proc.stderr[-3000:]
    proc = run_render([*common, "--out", str(cy), "--samples", "8"])
    assert proc.returncode == 0, proc.stderr[-3000:]
    m, c = mi / "000001", cy / "000001"
    assert not (m / "rgb_linear.exr").exists()
    assert read_camera(m).distortion.tolist() == pytest.approx(list(DISTORTION))
    assert read_rgb(m / "rgb.png").shape == (H, W, 3)
    assert (m / "scene" / "scene_rgb.xml").read_bytes() == (c / "scene" / "scene_rgb.xml").read_bytes()
    assert read_json(m / "camera.json")["width"] == W
    zm, zc = read_exr(m / "z_depth.exr"), read_exr(c / "z_depth.exr")
    assert zm.shape == (H, W)
    both = (zm > 0) & (zc > 0)
    assert both.mean() > 0.9
    assert np.median(np.abs(zm[both] - zc[both]) / zc[both]) < 1e-3
    # warping happened: the distorted z_depth is not the pinhole one
    pinhole = tmp_path / "pinhole.json"
    pinhole.write_text(spec_to_json(SPECS[0]))
    proc = run_render(["--spec", str(pinhole), *common[2:], "--out", str(mi), "--renderer", "mitsuba"])
    assert proc.returncode == 0, proc.stderr[-3000:]
    z0 = read_exr(mi / "000000" / "z_depth.exr")
    assert np.median(np.abs(z0 - zm)[both & (z0 > 0)]) > 1e-4


def test_mitsuba_renderer_develops_photo_effects_like_cycles(tmp_path):
    """Auto exposure, + noise, + JPEG through ``--renderer mitsuba``: the photo record lands in
    camera.json, the linear render is not left in the frame, the metered exposure matches Cycles'
    on the same scene within 0.5 EV, and noise and JPEG change the developed image (all three
    frames share the Mitsuba sampler seed, so their difference is the photo effect alone)."""
    paths = []
    for k in (2, 3, 4, 6):
        p = tmp_path / f"spec{k}.json"
        p.write_text(spec_to_json(SPECS[k]))
        paths.append(str(p))
    common = ["--spec", *paths, "--view-transform", "Standard", "--threads", "2"]
    mi, cy = tmp_path / "mi", tmp_path / "cy"
    proc = run_render([*common, "--out", str(mi), "--renderer", "mitsuba", "--mitsuba-spp", "16"])
    assert proc.returncode == 0, proc.stderr[-3000:]
    proc = run_render([*common, "--out", str(cy), "--samples", "8", "--no-mitsuba"])
    assert proc.returncode == 0, proc.stderr[-3000:]
    assert not list(mi.glob("*/rgb_linear.exr"))
    auto, noisy, jpeg = (read_json(mi / f"{k:06d}" / "camera.json")["photo"] for k in (2, 3, 4))
    cycles_auto = read_json(cy / "000002" / "camera.json")["photo"]
    assert abs(auto["exposure_ev"] - cycles_auto["exposure_ev"]) < 0.5, (auto, cycles_auto)
    assert noisy["exposure_ev"] == pytest.approx(auto["exposure_ev"], abs=1e-6) and jpeg["jpeg_quality"] == 15
    rgb = {k: read_rgb(mi / f"{k:06d}" / "rgb.png").astype(np.float64) for k in (2, 3, 4)}
    assert (rgb[3] - rgb[2]).std() > 2.0  # shot 0.03 + read 0.01: several code values
    assert 0.3 < np.abs(rgb[4] - rgb[2]).mean() < 10.0  # JPEG q15: blocks, same picture
    sharp = read_rgb(mi / "000006" / "rgb.png")  # sharpening, after Mitsuba's frame is developed
    np.testing.assert_array_equal(sharp, sharpen(rgb[2].astype(np.uint8), 1.5, 1.0))
    assert read_json(mi / "000006" / "camera.json")["photo"]["sharpen_amount"] == 1.5


def test_recipe_with_lens_and_photo_same_seed_same_frame(tmp_path):
    # the shipped [photo] table is cut off: this test appends its own
    shipped = (ROOT / "scenes" / "tabletop.toml").read_text().partition("\n[photo]\n")[0]
    text = shipped.replace("[camera]\n", "[camera]\nk1 = -0.1\n", 1)
    path = tmp_path / "lens_photo.toml"
    path.write_text(
        text + "\n[photo]\nauto_exposure = true\nnoise_shot = 0.02\njpeg = true\njpeg_quality = 70\n"
    )
    args = ["--recipe", str(path), "--count", "1", "--seed", "4", "--width", "64", "--height", "48"]
    for out in ("x", "y"):
        proc = run_render(
            [*args, "--out", str(tmp_path / out), "--samples", "2", "--no-mitsuba", "--threads", "2"]
        )
        assert proc.returncode == 0, proc.stderr[-3000:]
    x, y = tmp_path / "x" / "000000", tmp_path / "y" / "000000"
    assert (x / "spec.json").read_bytes() == (y / "spec.json").read_bytes()
    # two processes: pixels to a code value and depth to the geometry tolerance; ids (labels) exact
    assert_codes_close(read_rgb(y / "rgb.png"), read_rgb(x / "rgb.png"), "rgb.png")
    assert_maps_close(read_exr(y / "z_depth.exr"), read_exr(x / "z_depth.exr"), "z_depth")
    assert np.array_equal(read_png16(y / "instance.png"), read_png16(x / "instance.png"))
    spec = spec_from_json((x / "spec.json").read_text())
    assert spec.camera.distortion[0] == -0.1 and spec.photo.jpeg_quality == 70 and spec.photo.noise_seed > 0
    assert read_camera(x).distortion[0] == -0.1


def test_the_lens_darkens_the_corners_by_the_cos4_law_and_softens_the_image(frames):
    """Spec 5 is spec 1 (the distorted frame) through vignetting 0.8, defocus and motion blur."""
    from studio.imaging import vignetting_gain

    plain, lens = frames / "a" / "000001", frames / "a" / "000005"
    photo = read_json(lens / "camera.json")["photo"]
    assert photo["vignetting"] == 0.8 and photo["defocus_sigma_px"] == pytest.approx(0.64)
    assert photo["motion_blur_px"] == pytest.approx(1.28) and photo["motion_blur_angle_deg"] == 30.0
    a, b = _srgb_to_linear(read_rgb(plain / "rgb.png")), _srgb_to_linear(read_rgb(lens / "rgb.png"))
    cam = read_camera(lens)
    gain = vignetting_gain(cam.K, W, H, cam.distortion, 0.8)
    # blurred sums over 8x8 blocks keep the vignetting's ratio (the blur moves light by a pixel or two)
    block = lambda x: x.reshape(H // 8, 8, W // 8, 8, 3).sum(axis=(1, 3))  # noqa: E731
    ratio = block(b) / np.maximum(block(a), 1e-9)
    expected = gain.reshape(H // 8, 8, W // 8, 8).mean(axis=(1, 3))[..., None]
    bright = block(a) > 0.5
    assert np.median(np.abs(ratio - expected)[bright]) < 0.05
    assert ratio[0, 0].mean() < 0.7 * ratio[H // 16, W // 16].mean()  # corners darker than the centre
    # and softer: less local contrast than the sharp frame, after the vignetting is divided out
    grad = lambda x: np.abs(np.diff(x.mean(axis=2), axis=1)).mean()  # noqa: E731
    assert grad(b / gain[..., None]) < 0.8 * grad(a)
