"""studio.imaging without Blender: lens warps and the photo pipeline on synthetic images (core layer)."""

import dataclasses

import numpy as np
import pytest

from frameio.errors import ConfigError
from scenes.spec import CameraSpec, PhotoSpec
from studio.imaging import (
    add_noise,
    develop,
    exposure_scale,
    jpeg_roundtrip,
    jpeg_tables,
    lens_map,
    luminance,
    meter,
    render_camera,
    render_geometry,
    sharpen,
    warp_ground_truth,
    white_balance_gains,
)

pytestmark = pytest.mark.core

RNG = np.random.default_rng(0)


def _camera(distortion=(0.0,) * 5, w=64, h=48, hfov=70.0) -> CameraSpec:
    return CameraSpec(w, h, hfov, tuple(map(tuple, np.eye(4).tolist())), 0.01, 100.0, distortion)


def _smooth_image(h=48, w=64) -> np.ndarray:
    """A smooth linear RGB image (gradients and a soft blob), 0.02..0.8."""
    v, u = np.mgrid[0:h, 0:w] / np.array([h, w])[:, None, None]
    base = 0.1 + 0.5 * u + 0.2 * np.exp(-((u - 0.6) ** 2 + (v - 0.4) ** 2) / 0.05)
    return np.stack([base, 0.8 * base + 0.02, 0.6 * base + 0.05 * v], axis=-1)


def test_render_camera_is_the_frame_or_its_wider_pinhole():
    """The camera both renderers render: the frame's own spec when undistorted (so its hfov is not
    recomputed from K), else the wider pinhole of render_geometry with the same pose and focal length."""
    plain = _camera()
    assert render_camera(plain) is plain
    lens = _camera((-0.2, 0.03, 0.0, 0.0, 0.0))
    wide, geometry = render_camera(lens), render_geometry(lens)
    assert (wide.width, wide.height) == (geometry.width, geometry.height) > (lens.width, lens.height)
    assert wide.distortion == (0.0,) * 5 and wide.world_from_camera == lens.world_from_camera
    np.testing.assert_allclose(wide.K(), geometry.K, atol=1e-9)  # same focal length, centred margins
    assert render_camera(lens, geometry) == wide


@pytest.mark.parametrize("coeffs", [(-0.2, 0.03, 0.0, 0.0, 0.0), (0.1, 0.0, 0.003, -0.002, 0.0)])
def test_render_geometry_covers_every_distorted_pixel(coeffs):
    cam = _camera(coeffs)
    g = render_geometry(cam)
    u, v, _, _ = lens_map(cam, g)
    assert u.min() >= 0.5 and u.max() <= g.width - 1.5 and v.min() >= 0.5 and v.max() <= g.height - 1.5
    assert g.K[0, 0] == pytest.approx(cam.fx_px) and g.K[0, 2] == pytest.approx(g.width / 2 - 0.5)
    assert render_geometry(_camera()).width == 64  # pinhole: the frame itself


def test_too_wide_an_undistorted_field_is_refused():
    with pytest.raises(ValueError, match="camera.distortion.*render"):
        render_geometry(_camera((-0.2, 0.02, 0.0, 0.0, 0.0), hfov=100.0))  # needs 130x100 for 64x48
    with pytest.raises(ValueError, match="camera.distortion.*fold"):
        render_geometry(_camera((-0.3, 0.04, 0.0, 0.0, 0.0), hfov=120.0))


def test_ground_truth_warp_is_exact_on_a_plane_and_never_blends_across_an_edge():
    h, w = 40, 60
    K = np.array([[40.0, 0, 29.5], [0, 40.0, 19.5], [0, 0, 1]])
    uu, vv = np.meshgrid(np.arange(w, dtype=float), np.arange(h, dtype=float))
    x, y = (uu - K[0, 2]) / K[0, 0], (vv - K[1, 2]) / K[1, 1]
    n, d = np.array([0.2, -0.5, 1.0]), 3.0  # plane n . X = d
    z_plane = d / (n[0] * x + n[1] * y + n[2])
    near = uu < 25  # a box in front of the left part, an edge at u = 24.5
    z = np.where(near, 1.0, z_plane)
    inst = np.where(near, 2, 1).astype(np.uint16)
    maps = {
        "z_depth": z.astype(np.float32),
        "ray_distance": z.astype(np.float32),
        "normal": np.broadcast_to(np.array([0, 0, -1.0], np.float32), (h, w, 3)).copy(),
        "albedo": np.full((h, w, 3), 0.5, np.float32),
        "nir_reflectance": np.full((h, w), 0.3, np.float32),
        "instance": inst,
        "material_id": inst,
        "mask": np.full((h, w), 255, np.uint8),
    }
    su = RNG.uniform(1, w - 2, 500)
    sv = RNG.uniform(1, h - 2, 500)
    xs, ys = (su - K[0, 2]) / K[0, 0], (sv - K[1, 2]) / K[1, 1]
    out = warp_ground_truth(maps, su, sv, xs, ys)
    exact = d / (n[0] * xs + n[1] * ys + n[2])
    on_plane = out["instance"] == 1
    far_from_edge = su > 26
    np.testing.assert_allclose(
        out["z_depth"][on_plane & far_from_edge], exact[on_plane & far_from_edge], rtol=1e-5
    )
    # every depth is the box's 1.0 or a plane depth: nothing in between the two surfaces
    zo = out["z_depth"]
    assert np.all((zo == 1.0) | (zo > 2.0))
    assert np.array_equal(out["instance"] == 2, zo == 1.0)
    np.testing.assert_allclose(out["ray_distance"], zo * np.sqrt(xs**2 + ys**2 + 1), rtol=1e-6)


def test_auto_exposure_hits_its_target():
    img = _smooth_image() * 3.0
    for photo in (
        PhotoSpec(auto_exposure=True, exposure_target=0.18),
        PhotoSpec(
            auto_exposure=True, exposure_metering="percentile", exposure_percentile=95.0, exposure_target=0.9
        ),
    ):
        scale, record = exposure_scale(img, photo)
        after = meter(img * scale, photo.exposure_metering, photo.exposure_percentile)
        assert after == pytest.approx(photo.exposure_target, rel=1e-9)
        assert record["exposure_scale"] == scale and record["metered_luminance"] > 0
    # clamped to exposure_max_ev, and compensation on top
    photo = PhotoSpec(
        auto_exposure=True, exposure_target=0.18, exposure_max_ev=1.0, exposure_compensation_ev=0.5
    )
    scale, _ = exposure_scale(img * 1e-3, photo)
    assert scale == pytest.approx(2**1.5)
    assert exposure_scale(img, PhotoSpec())[0] == 1.0


def _local_std(img):
    g = luminance(img)
    return float(np.median(g.reshape(12, 4, 16, 4).std(axis=(1, 3))))


def test_noise_is_seeded_and_raises_local_std():
    img = _smooth_image()
    a = add_noise(img, 0.02, 0.005, seed=7)
    assert np.array_equal(a, add_noise(img, 0.02, 0.005, seed=7))
    assert not np.array_equal(a, add_noise(img, 0.02, 0.005, seed=8))
    assert _local_std(a) > 1.4 * _local_std(img)
    # shot noise grows with the signal: variance noise_shot^2 * value
    flat = np.full((200, 200, 3), 0.5)
    assert add_noise(flat, 0.04, 0.0, 1).std() == pytest.approx(0.04 * np.sqrt(0.5), rel=0.03)
    assert add_noise(flat, 0.0, 0.01, 1).std() == pytest.approx(0.01, rel=0.03)
    assert add_noise(img, 0.0, 0.0, 1) is img


def test_white_balance_gains_follow_the_colour_temperature():
    np.testing.assert_array_equal(white_balance_gains(6504.0), [1.0, 1.0, 1.0])
    warm_assumed, cold_assumed = white_balance_gains(3200.0), white_balance_gains(10000.0)
    assert warm_assumed[2] > warm_assumed[0]  # balancing for tungsten light: a bluish picture
    assert cold_assumed[0] > cold_assumed[2]
    for g in (warm_assumed, cold_assumed):
        assert g @ [0.2126, 0.7152, 0.0722] == pytest.approx(1.0)  # brightness kept
    out, record = develop(_smooth_image(), PhotoSpec(white_balance_kelvin=3200.0))
    assert record["white_balance_gains"] == pytest.approx(list(warm_assumed))
    ratio = out.mean(axis=(0, 1)) / _smooth_image().mean(axis=(0, 1))
    assert ratio[2] > 1.2 > 0.8 > ratio[0]


def _psnr(a, b):
    return 10 * np.log10(255**2 / np.mean((a.astype(float) - b.astype(float)) ** 2))


def _blockiness(rgb):
    g = rgb.astype(float).mean(-1)
    d = np.abs(np.diff(g, axis=1))
    return d[:, 7::8].mean() / np.delete(d, np.s_[7::8], axis=1).mean()


def test_jpeg_round_trip_lowers_quality_and_makes_8x8_blocks():
    rgb = np.clip(np.round(_smooth_image() * 255 + RNG.normal(0, 6, (48, 64, 3))), 0, 255).astype(np.uint8)
    psnr = [_psnr(jpeg_roundtrip(rgb, q), rgb) for q in (95, 75, 40, 10)]
    assert all(a > b for a, b in zip(psnr, psnr[1:])), psnr
    assert psnr[0] > 32 and psnr[-1] < 30
    assert _blockiness(jpeg_roundtrip(rgb, 10)) > 1.5 * _blockiness(rgb)
    assert jpeg_roundtrip(rgb, 50).dtype == np.uint8 and jpeg_roundtrip(rgb[:45, :61], 50).shape == (
        45,
        61,
        3,
    )
    luma50, _ = jpeg_tables(50)
    assert luma50[0, 0] == 16 and jpeg_tables(100)[0].max() == 1  # IJG scaling of Annex K
    for bad in (0, 101, 50.0):
        with pytest.raises(ValueError, match="jpeg_quality"):
            jpeg_tables(bad)


def test_develop_leaves_a_default_photo_unchanged():
    img = _smooth_image()
    out, record = develop(img, PhotoSpec())
    np.testing.assert_array_equal(out, img)
    assert record["exposure_scale"] == 1.0 and record["jpeg_quality"] == 0
    noisy = dataclasses.replace(PhotoSpec(), noise_shot=0.01, noise_seed=3)
    assert np.array_equal(develop(img, noisy)[0], develop(img, noisy)[0])


# --------------------------------------------------------------------------- optics


def test_vignetting_follows_the_cos4_law_of_each_rays_angle():
    from studio.imaging import vignetting_gain

    cam = _camera(w=65, h=49, hfov=70.0)
    K = np.asarray(cam.K())
    full = vignetting_gain(K, 65, 49, cam.distortion, 1.0)
    # the centre pixel is on the axis; a corner's ray angle from its pinhole coordinates
    assert full[24, 32] == pytest.approx(1.0)
    x, y = (0 - K[0, 2]) / K[0, 0], (0 - K[1, 2]) / K[1, 1]
    theta = np.arctan(np.hypot(x, y))
    assert full[0, 0] == pytest.approx(np.cos(theta) ** 4, rel=1e-9)
    assert 0.32 < full[0, 0] < 0.34  # 70 degrees across a 4:3 image: the corner ray is 41 degrees off axis
    half = vignetting_gain(K, 65, 49, cam.distortion, 0.3)
    np.testing.assert_allclose(half, 1.0 - 0.3 * (1.0 - full), rtol=1e-12)
    np.testing.assert_array_equal(vignetting_gain(K, 65, 49, cam.distortion, 0.0), np.ones((49, 65)))
    np.testing.assert_allclose(full, full[::-1, ::-1], rtol=1e-12)  # symmetric about the principal point
    # with barrel distortion a corner pixel looks further off axis than its pinhole position
    barrel = vignetting_gain(K, 65, 49, (-0.2, 0.0, 0.0, 0.0, 0.0), 1.0)
    assert barrel[0, 0] < full[0, 0]


def test_defocus_is_a_normalised_gaussian_of_the_asked_width():
    from studio.imaging import gaussian_blur

    impulse = np.zeros((41, 41, 3))
    impulse[20, 20] = 1.0
    psf = gaussian_blur(impulse, 1.5)[..., 0]
    assert psf.sum() == pytest.approx(1.0, abs=1e-9)
    v, u = np.mgrid[0:41, 0:41] - 20
    assert np.sqrt((psf * u**2).sum()) == pytest.approx(1.5, rel=0.02)
    assert np.sqrt((psf * v**2).sum()) == pytest.approx(1.5, rel=0.02)
    flat = np.full((9, 12, 3), 0.3)
    np.testing.assert_allclose(gaussian_blur(flat, 2.0), flat, rtol=1e-12)  # the border too
    assert gaussian_blur(impulse, 0.0) is impulse


@pytest.mark.parametrize("angle, axis", [(0.0, "row"), (90.0, "column")])
def test_motion_blur_streaks_along_its_direction_over_its_length(angle, axis):
    from studio.imaging import motion_blur

    impulse = np.zeros((31, 31, 3))
    impulse[15, 15] = 1.0
    streak = motion_blur(impulse, 6.0, angle)[..., 0]
    assert streak.sum() == pytest.approx(1.0, abs=1e-9)
    line = streak[15, :] if axis == "row" else streak[:, 15]
    assert line.sum() == pytest.approx(1.0, abs=1e-9)  # all of it on the streak's line
    support = np.flatnonzero(line > 1e-12)
    assert support[0] == 15 - 3 and support[-1] == 15 + 3
    flat = np.full((8, 8, 3), 0.5)
    np.testing.assert_allclose(motion_blur(flat, 4.0, 33.0), flat, rtol=1e-12)


def test_develop_applies_the_optics_before_metering_and_records_them():
    img = np.full((48, 64, 3), 0.2)
    cam = _camera()
    plain, plain_record = develop(img, PhotoSpec(auto_exposure=True), cam)
    photo = PhotoSpec(auto_exposure=True, vignetting=0.8, defocus_sigma_frac=0.01, motion_blur_frac=0.03)
    out, record = develop(img, photo, cam)
    # the metering sees the darker corners, so the exposure lifts the image: the centre is brighter
    assert record["exposure_scale"] > plain_record["exposure_scale"]
    assert out[24, 32, 0] > plain[24, 32, 0] and out[0, 0, 0] < out[24, 32, 0]
    assert record["vignetting"] == 0.8 and record["defocus_sigma_px"] == pytest.approx(0.64)
    assert record["motion_blur_px"] == pytest.approx(1.92) and record["motion_blur_angle_deg"] == 0.0
    with pytest.raises(ConfigError, match="vignetting needs the frame's camera"):
        develop(img, photo)
    assert PhotoSpec(motion_blur_frac=0.01).active and not PhotoSpec(motion_blur_angle_deg=30.0).active


@pytest.mark.parametrize("length, angle", [(0.3, 10.0), (2.5, 33.0), (6.0, 135.0), (9.7, 271.0)])
def test_the_motion_kernel_is_the_mean_of_bilinear_warps_along_the_streak(length, angle):
    """The filter equals its definition computed with the general warp: the mean of the image
    bilinearly shifted to each sample of the streak, clamped at the border."""
    from studio.imaging import motion_blur, warp_bilinear

    img = _smooth_image(17, 23) + RNG.random((17, 23, 3))
    v, u = np.mgrid[0:17, 0:23].astype(np.float64)
    n = max(2, int(np.ceil(length)) + 1)
    du, dv = np.cos(np.radians(angle)), np.sin(np.radians(angle))
    ts = np.linspace(-0.5 * length, 0.5 * length, n)
    expected = np.mean([warp_bilinear(img, u + t * du, v + t * dv) for t in ts], axis=0)
    np.testing.assert_allclose(motion_blur(img, length, angle), expected, rtol=1e-10, atol=1e-12)


def test_vignetting_takes_the_lens_maps_rays_when_given():
    from studio.imaging import lens_map, render_geometry, vignetting_gain

    cam = _camera((-0.1, 0.01, 0.0, 0.0, 0.0))
    u, v, x, y = lens_map(cam, render_geometry(cam))
    computed = vignetting_gain(cam.K(), cam.width, cam.height, cam.distortion, 0.4)
    np.testing.assert_allclose(vignetting_gain(None, 64, 48, None, 0.4, (x, y)), computed, rtol=1e-12)
    on_axis = (np.zeros_like(x), np.zeros_like(y))  # rays given are the rays used
    np.testing.assert_array_equal(vignetting_gain(None, 64, 48, None, 0.4, on_axis), np.ones((48, 64)))
    with pytest.raises(ConfigError, match="a 32x24 image for a 64x48 camera"):
        develop(np.ones((24, 32, 3)), PhotoSpec(vignetting=0.2), cam)


# --------------------------------------------------------------------------- sharpening


@pytest.mark.parametrize("sigma", [0.8, 1.0, 2.0])
def test_sharpening_is_an_unsharp_mask_on_luma_like_scipys_gaussian(sigma):
    from scipy.ndimage import gaussian_filter

    rgb = np.clip(RNG.normal(120.0, 25.0, (40, 56, 3)), 0, 255).astype(np.uint8)
    rgb[:, 28:] //= 3  # an edge as well as texture
    x = rgb.astype(np.float64)
    y = x @ np.array([0.299, 0.587, 0.114])
    # ours truncates at ceil(3 sigma) pixels and repeats the edge: scipy's kernel with that radius
    blurred = gaussian_filter(y, sigma, mode="nearest", truncate=np.ceil(3.0 * sigma) / sigma)
    expected = np.clip(np.round(x + 0.9 * (y - blurred)[..., None]), 0, 255)
    out = sharpen(rgb, 0.9, sigma)
    assert out.dtype == np.uint8 and out.shape == rgb.shape
    assert np.abs(out.astype(np.float64) - expected).max() <= 1.0  # rounding ties only
    assert np.mean(out != expected) < 0.01


def test_sharpening_adds_the_same_to_every_channel_and_leaves_flat_images_alone():
    flat = np.full((16, 24, 3), (90, 140, 200), np.uint8)
    np.testing.assert_array_equal(sharpen(flat, 1.5, 1.2), flat)
    img = (np.arange(16 * 24 * 3).reshape(16, 24, 3) % 97 + 60).astype(np.uint8)
    assert sharpen(img, 0.0, 1.0) is img  # amount 0: untouched
    d = sharpen(img, 1.2, 1.0).astype(np.int64) - img
    assert np.abs(d[..., 0] - d[..., 1]).max() <= 1 and np.abs(d[..., 0] - d[..., 2]).max() <= 1  # luma only


def test_sharpening_overshoots_a_step_by_its_amount_and_lifts_noise():
    step = np.zeros((8, 40, 3), np.uint8)
    step[:, :20], step[:, 20:] = 80, 160
    out = sharpen(step, 1.0, 1.0)[4, :, 1].astype(np.float64)
    # next to the edge the blur is 80 + 80 * Phi(-0.5) on the dark side: the dark pixel drops by
    # 80 * 0.3085 (Phi(0.5) = 0.6915), mirrored on the bright side; far away nothing changes
    assert out[19] == pytest.approx(80 - 80 * 0.3085, abs=1.5) and out[20] == pytest.approx(
        160 + 80 * 0.3085, abs=1.5
    )
    assert out[0] == 80 and out[-1] == 160
    noisy = np.clip(np.round(RNG.normal(128.0, 1.0, (64, 64, 3))), 0, 255).astype(np.uint8)
    assert sharpen(noisy, 1.0, 1.2).std() > 1.4 * noisy.std()


def test_develop_records_the_sharpening_it_leaves_to_the_caller():
    img = _smooth_image()
    out, record = develop(img, PhotoSpec(sharpen_amount=1.1, sharpen_sigma_px=0.9))
    np.testing.assert_array_equal(out, img)  # applied after the view transform, not here
    assert record["sharpen_amount"] == 1.1 and record["sharpen_sigma_px"] == 0.9
    assert PhotoSpec(sharpen_amount=0.5).active and not PhotoSpec(sharpen_sigma_px=2.0).active
    assert "sharpen_amount" not in develop(img, PhotoSpec(noise_shot=0.01))[1]
