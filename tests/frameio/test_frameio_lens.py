"""Lens distortion of camera.json (frameio.lens, frameio.camera) and its consumers (core layer)."""

import numpy as np
import pytest

from frameio import FrameError, load_frame, read_camera, write_camera, write_exr, write_mask, write_rgb
from frameio.camera import distortion_dict
from frameio.lens import (
    distort_normalized,
    fold_problem,
    jacobian_determinant,
    pixel_rays,
    undistort_normalized,
)
from sensors.project import project_to_camera

pytestmark = pytest.mark.core

K = np.array([[50.0, 0, 31.5], [0, 50.0, 23.5], [0, 0, 1]])
LENSES = [
    (-0.25, 0.05, 0.0, 0.0, 0.0),  # barrel
    (0.12, 0.01, 0.0, 0.0, -0.002),  # pincushion
    (-0.1, 0.02, 0.003, -0.004, 0.001),  # with tangential terms
    (0.0, 0.0, 0.01, 0.0, 0.0),  # tangential only
]


@pytest.mark.parametrize("coeffs", LENSES)
def test_distort_undistort_round_trip(coeffs):
    rng = np.random.default_rng(0)
    # the whole 64x48 image of K and a bit beyond
    xd, yd = rng.uniform(-0.7, 0.7, 2000), rng.uniform(-0.52, 0.52, 2000)
    x, y, residual = undistort_normalized(xd, yd, coeffs)
    assert residual.max() < 1e-12
    xd2, yd2 = distort_normalized(x, y, coeffs)
    np.testing.assert_allclose(xd2, xd, atol=1e-12)
    np.testing.assert_allclose(yd2, yd, atol=1e-12)
    # and the other way round
    x3, y3, _ = undistort_normalized(*distort_normalized(x, y, coeffs), coeffs)
    np.testing.assert_allclose(x3, x, atol=1e-12)
    np.testing.assert_allclose(y3, y, atol=1e-12)
    assert fold_problem(coeffs, K, 64, 48) is None


def test_the_model_is_opencvs():
    # OpenCV's formula written out for one point, k1, k2, p1, p2, k3 = (0.1, -0.02, 0.003, 0.004, 0.005)
    c = (0.1, -0.02, 0.003, 0.004, 0.005)
    x, y = 0.3, -0.2
    r2 = x * x + y * y
    radial = 1 + 0.1 * r2 - 0.02 * r2**2 + 0.005 * r2**3
    xd = x * radial + 2 * 0.003 * x * y + 0.004 * (r2 + 2 * x * x)
    yd = y * radial + 0.003 * (r2 + 2 * y * y) + 2 * 0.004 * x * y
    assert distort_normalized(x, y, c) == pytest.approx((xd, yd), abs=1e-15)
    # the analytic Jacobian matches finite differences
    e = 1e-6
    a = (np.array(distort_normalized(x + e, y, c)) - distort_normalized(x - e, y, c)) / (2 * e)
    b = (np.array(distort_normalized(x, y + e, c)) - distort_normalized(x, y - e, c)) / (2 * e)
    assert jacobian_determinant(x, y, c) == pytest.approx(a[0] * b[1] - b[0] * a[1], rel=1e-7)


def test_folding_lenses_are_found():
    assert "fold" in fold_problem((-0.6, 0.0, 0.0, 0.0, 0.0), K, 64, 48)  # r_d peaks inside the image
    assert "fold" in fold_problem((0.0, -0.5, 0.0, 0.0, 0.0), K, 64, 48)
    assert "fold" in fold_problem((-0.25, 0.0, 0.0, 0.0, 0.0), K * [[0.5], [0.5], [1]], 64, 48)  # wider FoV
    assert fold_problem((0.0,) * 5, K, 64, 48) is None
    assert "finite" in fold_problem((np.nan, 0, 0, 0, 0), K, 64, 48)


def _camera(**extra):
    return {"K": K, "width": 64, "height": 48, "world_from_camera": np.eye(4), **extra}


def test_camera_json_distortion_round_trip_and_old_files(tmp_path):
    write_camera(tmp_path, _camera())  # a camera.json from before lens distortion
    old = read_camera(tmp_path)
    assert old.distortion.tolist() == [0.0] * 5 and not old.is_distorted
    write_camera(tmp_path, _camera(distortion=distortion_dict(LENSES[2])))
    cam = read_camera(tmp_path)
    assert cam.distortion.tolist() == list(LENSES[2]) and cam.is_distorted


@pytest.mark.parametrize(
    "value, match",
    [
        ([-0.1, 0, 0, 0, 0], "'distortion' must be an object with keys k1, k2, p1, p2, k3"),
        ({"k1": -0.1, "k2": 0, "p1": 0, "p2": 0}, "must be an object with keys"),
        ({"k1": "x", "k2": 0, "p1": 0, "p2": 0, "k3": 0}, "'distortion.k1' must be a finite number"),
        ({"k1": -0.6, "k2": 0, "p1": 0, "p2": 0, "k3": 0}, "'distortion'.*fold"),
    ],
)
def test_bad_distortion_is_refused_naming_the_key(tmp_path, value, match):
    with pytest.raises(FrameError, match=match):
        write_camera(tmp_path, _camera(distortion=value))
    assert not (tmp_path / "camera.json").exists()


def test_pinhole_readers_refuse_distorted_frames(tmp_path):
    frame = tmp_path / "000007"
    frame.mkdir()
    write_camera(frame, _camera(distortion=distortion_dict(LENSES[0])))
    write_rgb(frame / "rgb.png", np.zeros((48, 64, 3), np.uint8))
    write_exr(frame / "z_depth.exr", np.ones((48, 64), np.float32))
    write_mask(frame / "mask.png", np.ones((48, 64), bool))
    with pytest.raises(FrameError, match=r"000007: camera.json has lens distortion \(k1=-0.25"):
        load_frame(frame)
    f = load_frame(frame, allow_distortion=True)
    assert f.distortion.tolist() == list(LENSES[0])


def test_projection_into_a_distorted_camera_follows_the_pixel_rays():
    coeffs = LENSES[2]
    x, y = pixel_rays(K, 64, 48, coeffs)  # the ray of every pixel centre of the distorted image
    rows, cols = np.array([3, 20, 40, 47]), np.array([2, 30, 60, 63])
    z = np.array([1.0, 2.5, 4.0, 7.0])
    pts = np.stack([x[rows, cols] * z, y[rows, cols] * z, z], axis=1)
    sd = project_to_camera(pts, np.eye(4), K, 64, 48, distortion=coeffs)
    np.testing.assert_allclose(sd.pixel, np.stack([cols, rows], 1), atol=1e-9)
    np.testing.assert_allclose(sd.depth[rows, cols], z, rtol=1e-6)
    plain = project_to_camera(pts, np.eye(4), K, 64, 48)  # the pinhole projection lands elsewhere
    assert np.abs(plain.pixel - np.stack([cols, rows], 1)).max() > 2.0
