"""Shared file I/O and frame-folder loading (core layer)."""

import json

import numpy as np
import pytest

from sensors.frame import list_frames, load_frame
from sensors.io import (
    FrameError,
    read_exr,
    read_png16,
    save_npz_atomic,
    write_exr,
    write_mask,
    write_png16,
    write_rgb,
)

pytestmark = pytest.mark.core


def _write_frame(folder, h=6, w=8):
    rng = np.random.default_rng(0)
    z = rng.uniform(0.5, 4.0, (h, w)).astype(np.float32)
    z[0, 0] = 0.0
    write_exr(folder / "z_depth.exr", z)
    write_rgb(folder / "rgb.png", rng.integers(0, 255, (h, w, 3), dtype=np.uint8))
    write_mask(folder / "mask.png", z > 0)
    K = [[10.0, 0, w / 2 - 0.5], [0, 10.0, h / 2 - 0.5], [0, 0, 1]]
    (folder / "camera.json").write_text(json.dumps(
        {"K": K, "width": w, "height": h, "world_from_camera": np.eye(4).tolist(), "versions": {}}))
    return z


def test_exr_roundtrip_is_exact(tmp_path):
    rng = np.random.default_rng(1)
    scalar = rng.normal(size=(5, 7)).astype(np.float32)
    vector = rng.normal(size=(5, 7, 3)).astype(np.float32)
    write_exr(tmp_path / "s.exr", scalar)
    write_exr(tmp_path / "v.exr", vector)
    np.testing.assert_array_equal(read_exr(tmp_path / "s.exr"), scalar)
    np.testing.assert_array_equal(read_exr(tmp_path / "v.exr"), vector)
    assert not list(tmp_path.glob(".*tmp*")), "no temporary file may remain"


def test_exr_rejects_nan_and_names_missing_file(tmp_path):
    with pytest.raises(ValueError, match="NaN"):
        write_exr(tmp_path / "bad.exr", np.full((2, 2), np.nan, np.float32))
    assert not (tmp_path / "bad.exr").exists()
    with pytest.raises(FrameError, match="nothere.exr"):
        read_exr(tmp_path / "nothere.exr")
    (tmp_path / "corrupt.exr").write_bytes(b"not an exr")
    with pytest.raises(FrameError, match="corrupt.exr"):
        read_exr(tmp_path / "corrupt.exr")


def test_png16_and_npz(tmp_path):
    a = np.arange(12, dtype=np.uint16).reshape(3, 4) * 1000
    write_png16(tmp_path / "d.png", a)
    np.testing.assert_array_equal(read_png16(tmp_path / "d.png"), a)
    save_npz_atomic(tmp_path / "x.npz", depth=a.astype(np.float32))
    np.testing.assert_array_equal(np.load(tmp_path / "x.npz")["depth"], a)


def test_load_frame_and_errors(tmp_path):
    folder = tmp_path / "ds" / "000000"
    folder.mkdir(parents=True)
    z = _write_frame(folder)
    (tmp_path / "ds" / "000001.tmp-123").mkdir()  # unfinished frame: never listed
    assert list_frames(tmp_path / "ds") == [folder]
    frame = load_frame(folder)
    np.testing.assert_array_equal(frame.z_depth, z)
    assert frame.mask.dtype == bool and frame.mask.sum() == z.size - 1
    assert frame.K.shape == (3, 3) and frame.rgb.shape == (6, 8, 3)
    with pytest.raises(FrameError, match="normal.exr"):
        load_frame(folder, fields=("normal",))
    write_exr(folder / "z_depth.exr", np.ones((3, 3), np.float32))
    with pytest.raises(FrameError, match="does not match camera.json"):
        load_frame(folder)
    with pytest.raises(FrameError, match="no camera.json"):
        load_frame(tmp_path)
