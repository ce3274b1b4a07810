"""Benchmark conventions to the reference's letter (issue 27) and importer output versions.

- Depth caps: each benchmark importer writes the valid mask of its published evaluation protocol
  (``dtof eval`` scores exactly ``mask.png`` and applies no cap of its own): ZJUL5 as DELTAR's
  ``evaluate.py`` (0.001 m < depth < 10 m), KITTI-DC, DIODE and iBims-1 without a cap (their
  devkits score every valid pixel); ``--option min_depth`` / ``max_depth`` change the range and
  bad values are refused by name. The expected masks are computed here from the published rules.
- DIODE's disputed intrinsics: the devkit's K is the 60 x 45 degree camera; ``camera=fitted`` is
  diode-devkit issue #20's 42.3 x 32.4 degrees.
- Versions: a folder holding frames of another version of a format's importer is refused on
  resume, in one line naming both versions and what changed; formats whose output did not change
  resume old imports.
"""

from __future__ import annotations

import json
import math
from pathlib import Path

import cv2
import numpy as np
import pytest

from datasets import get_format, import_dataset
from dtof.cli import main
from frameio import FrameError, list_frames, load_frame, read_json
from frameio.errors import ConfigError

pytestmark = pytest.mark.core


def _zjul5(root: Path, depth: np.ndarray) -> Path:
    """One ZJUL5 frame (data.json + cafe/1000.h5) with the given ground truth."""
    import h5py

    (root / "cafe").mkdir(parents=True, exist_ok=True)
    h, w = depth.shape
    rng = np.random.default_rng(0)
    fr = np.array([[6 * r, 8 * c, 6 * r + 6, 8 * c + 8] for r in range(4) for c in range(4)], np.int64)
    with h5py.File(root / "cafe" / "1000.h5", "w") as f:
        f.create_dataset("rgb", data=rng.integers(0, 255, (h, w, 3), dtype=np.uint8))
        f.create_dataset("depth", data=depth.astype(np.float32))
        f.create_dataset("fr", data=fr)
        f.create_dataset("hist_data", data=np.stack([np.full(16, 2.0), np.full(16, 0.05)], axis=1))
        f.create_dataset("mask", data=np.ones(16, bool))
    (root / "data.json").write_text(json.dumps({"test": [{"filename": "cafe/1000.h5"}]}))
    return root


def _depth_ramp(h: int = 24, w: int = 32) -> np.ndarray:
    """Depths from 0 to 15 m, with the protocol bounds 0.001 m and 10 m hit exactly."""
    z = np.linspace(0.0, 15.0, h * w, dtype=np.float32).reshape(h, w)
    z[0, :4] = (0.0, 0.0005, 0.001, 0.0011)
    z[1, :3] = (9.9999, 10.0, 10.0001)
    return z


# --------------------------------------------------------------------------- depth caps


def test_zjul5_ground_truth_is_deltars_evaluation_range(tmp_path):
    """DELTAR evaluate.py: valid_mask = (gt > min_depth) & (gt < max_depth), 1e-3 and 10 from
    configs/test_zjuL5.txt; the zone input is not capped; options change the range."""
    z = _depth_ramp()
    src = _zjul5(tmp_path / "src", z)
    z32 = z.astype(np.float32)
    cases = {
        "default": ({}, (z32 > np.float32(1e-3)) & (z32 < 10), [1e-3, 10.0]),
        "no_cap": ({"min_depth": "0", "max_depth": "none"}, z32 > 0, [0.0, None]),
        "five": ({"max_depth": "5"}, (z32 > np.float32(1e-3)) & (z32 < 5), [1e-3, 5.0]),
    }
    for name, (options, want, depth_range) in cases.items():
        out = tmp_path / name
        import_dataset("zjul5", src, out, options=options)
        f = load_frame(out / "000000", ("z_depth", "mask"))
        np.testing.assert_array_equal(f.mask, want, err_msg=name)
        np.testing.assert_array_equal(f.z_depth, np.where(want, z32, 0))
        assert read_json(out / "000000" / "spec.json")["valid_depth_range_m"] == depth_range
        native = np.load(out / "000000" / "dtof" / "native.npz")
        assert native["zone_mask"].all() and (native["depth"] > 0).sum() == 16
    assert not load_frame(tmp_path / "default" / "000000", ("mask",)).mask[1, 1]  # exactly 10 m


@pytest.mark.parametrize(
    "options,words",
    [
        ({"max_depth": "-1"}, "option max_depth='-1': expected a depth in metres >= 0 or none"),
        ({"max_depth": "far"}, "option max_depth='far': expected a depth in metres >= 0 or none"),
        ({"min_depth": "none!"}, "option min_depth='none!': expected a depth in metres >= 0"),
        ({"min_depth": "inf"}, "option min_depth='inf': expected a depth in metres >= 0"),
        ({"min_depth": "2", "max_depth": "2"}, "option max_depth=2 must be greater than min_depth=2"),
        ({"max_depht": "5"}, "max_depht"),
    ],
)
def test_bad_depth_range_options_are_refused_by_name(tmp_path, options, words):
    src = _zjul5(tmp_path / "src", _depth_ramp())
    with pytest.raises(ConfigError, match="zjul5: " if words != "max_depht" else "max_depht") as err:
        import_dataset("zjul5", src, tmp_path / "out", options=options)
    assert words in str(err.value)
    assert not (tmp_path / "out").exists()


def _kitti_frame(root: Path, gt: np.ndarray) -> Path:
    base = root / "depth_selection" / "val_selection_cropped"
    name = "2011_09_26_drive_0002_sync_{}_0000000005_image_02"
    for folder, kind, img in (
        ("image", "image", np.zeros((*gt.shape, 3), np.uint8)),
        ("groundtruth_depth", "groundtruth_depth", gt),
        ("velodyne_raw", "velodyne_raw", gt),
    ):
        (base / folder).mkdir(parents=True, exist_ok=True)
        assert cv2.imwrite(str(base / folder / (name.format(kind) + ".png")), img)
    (base / "intrinsics").mkdir()
    (base / "intrinsics" / (name.format("image") + ".txt")).write_text("721.5 0 596.5 0 721.5 149.8 0 0 1\n")
    return root


def test_kitti_dc_keeps_every_devkit_pixel_unless_asked(tmp_path):
    """evaluate_depth.cpp scores every pixel whose ground truth is valid (PNG value > 0): no cap
    by default; max_depth=80 gives the Eigen-split habit."""
    gt = np.array([[0, 256, 80 * 256 - 1, 80 * 256], [80 * 256 + 1, 120 * 256, 255 * 256, 65535]], np.uint16)
    src = _kitti_frame(tmp_path / "src", gt)
    import_dataset("kitti_dc", src, tmp_path / "all")
    np.testing.assert_array_equal(load_frame(tmp_path / "all" / "000000", ("mask",)).mask, gt > 0)
    import_dataset("kitti_dc", src, tmp_path / "80", options={"max_depth": 80})
    np.testing.assert_array_equal(
        load_frame(tmp_path / "80" / "000000", ("mask",)).mask, (gt > 0) & (gt / 256.0 < 80)
    )
    native = np.load(tmp_path / "80" / "000000" / "dtof" / "native.npz")
    np.testing.assert_array_equal(native["depth"] > 0, gt > 0)  # the input is not capped


# --------------------------------------------------------------------------- DIODE's intrinsics


def _diode(root: Path) -> Path:
    d = root / "val" / "indoors" / "scene_00019" / "scan_00183"
    d.mkdir(parents=True)
    stem = "00019_00183_indoors_000_010"
    assert cv2.imwrite(str(d / f"{stem}.png"), np.zeros((6, 8, 3), np.uint8))
    depth = np.linspace(0.05, 400, 48, dtype=np.float32).reshape(6, 8, 1)
    np.save(d / f"{stem}_depth.npy", depth)
    np.save(d / f"{stem}_depth_mask.npy", np.ones((6, 8), np.float32))
    return root


def test_diode_devkit_camera_by_default_and_the_fitted_one_on_request(tmp_path):
    """intrinsics.txt is the 60 x 45 degree camera (non-square pixels); camera=fitted is
    diode-devkit issue #20's 42.3 x 32.4 degrees; --intrinsics any other; no depth cap by
    default (metrics.py: gt > 0), Marigold's 0.6..350 m on request."""
    src = _diode(tmp_path / "src")
    import_dataset("diode", src, tmp_path / "devkit")
    f = load_frame(tmp_path / "devkit" / "000000", ("mask",))
    np.testing.assert_allclose(f.K, [[886.81, 0, 512], [0, 927.06, 384], [0, 0, 1]], rtol=1e-12)
    assert abs(512 / math.tan(math.radians(30)) - 886.81) < 0.01  # the devkit's K is that FoV
    assert abs(384 / math.tan(math.radians(22.5)) - 927.06) < 0.01
    assert f.mask.all()  # 0.05 .. 400 m all kept
    import_dataset("diode", src, tmp_path / "fitted", options={"camera": "fitted"})
    K = load_frame(tmp_path / "fitted" / "000000", ("mask",)).K
    fx, fy = 512 / math.tan(math.radians(42.3 / 2)), 384 / math.tan(math.radians(32.4 / 2))
    np.testing.assert_allclose(K, [[fx, 0, 512], [0, fy, 384], [0, 0, 1]], rtol=1e-12)
    assert abs(K[0, 0] / K[1, 1] - 1) < 2e-3  # square pixels, as the fit implies
    spec = read_json(tmp_path / "fitted" / "000000" / "spec.json")
    assert spec["intrinsics_from"] == "camera=fitted"
    import_dataset("diode", src, tmp_path / "marigold", options={"min_depth": 0.6, "max_depth": 350})
    z = np.linspace(0.05, 400, 48, dtype=np.float32).reshape(6, 8)
    np.testing.assert_array_equal(
        load_frame(tmp_path / "marigold" / "000000", ("mask",)).mask, (z > 0.6) & (z < 350)
    )
    import_dataset("diode", src, tmp_path / "mine", options={"intrinsics": "1000,1000,511.5,383.5"})
    np.testing.assert_allclose(
        load_frame(tmp_path / "mine" / "000000", ("mask",)).K[:2, 2], [511.5, 383.5], rtol=1e-12
    )
    with pytest.raises(ConfigError, match=r"diode: option camera='issue20' is not one of devkit, fitted"):
        import_dataset("diode", src, tmp_path / "bad", options={"camera": "issue20"})
    assert not (tmp_path / "bad").exists()


# --------------------------------------------------------------------------- versions


def test_frames_of_another_importer_version_are_not_resumed(tmp_path, capsys):
    """zjul5's output changed (version 2): a folder that version 1 wrote (import.json says so, or
    says nothing) is refused in one line naming both versions, the change and what to do; the
    frames there are left as they were. spec.json and camera.json record the version."""
    src = _zjul5(tmp_path / "src", _depth_ramp())
    out = tmp_path / "out"
    assert get_format("zjul5").version == 2
    import_dataset("zjul5", src, out)
    assert read_json(out / "import.json")["importer_version"] == 2
    assert read_json(out / "000000" / "spec.json")["importer_version"] == 2
    assert read_json(out / "000000" / "camera.json")["versions"]["importer_version"] == 2
    import_dataset("zjul5", src, out)  # same version: resumes (nothing to do)
    record = read_json(out / "import.json")
    before = (out / "000000" / "mask.png").read_bytes()
    for old in (
        {**record, "importer_version": 1},
        {k: v for k, v in record.items() if k != "importer_version"},
    ):
        (out / "import.json").write_text(json.dumps(old))
        with pytest.raises(
            FrameError, match=r"written by version 1 of the zjul5 importer, this is version 2"
        ):
            import_dataset("zjul5", src, out)
    code = main(["import", "zjul5", str(src), "--out", str(out)])
    err = [x for x in capsys.readouterr().err.strip().splitlines() if not x.startswith("import ")]
    assert code == 2 and len(err) == 1, err
    assert "DELTAR's evaluation range" in err[0] and "import into another --out, or delete" in err[0]
    assert (out / "000000" / "mask.png").read_bytes() == before
    assert list_frames(out) == [out / "000000"]


def test_a_format_whose_output_did_not_change_resumes_old_imports(tmp_path):
    gt = np.full((2, 4), 5 * 256, np.uint16)
    src = _kitti_frame(tmp_path / "src", gt)
    out = tmp_path / "out"
    assert get_format("kitti_dc").version == 1
    import_dataset("kitti_dc", src, out)
    record = read_json(out / "import.json")
    (out / "import.json").write_text(json.dumps({k: v for k, v in record.items() if k != "importer_version"}))
    r = import_dataset("kitti_dc", src, out)
    assert (r.written, r.skipped) == (0, 1)


def test_every_bumped_format_says_what_changed():
    from datasets import format_names

    for name in format_names():
        fmt = get_format(name)
        assert fmt.version >= 1 and len(fmt.changes) == fmt.version - 1, name
    bumped = {n for n in format_names() if get_format(n).version > 1}
    assert {"hypersim", "eth3d", "nyu_raw", "nyu_v2", "sun_rgbd", "rgbd_open3d", "zjul5", "ibims1"} <= bumped


# --------------------------------------------------------------------------- shared format helpers


def test_a_frames_depth_range_masks_the_ground_truth_and_is_recorded():
    """``FrameData.depth_range`` is the one place a benchmark range applies: the mask keeps only
    min < z < max (strict, as the devkits compare) and spec.json records the range."""
    from datasets.base import DepthRange, FrameData

    z = np.array([[0.0, 0.001, 0.0011, 5.0], [9.9999, 10.0, np.inf, np.nan]], np.float32)
    data = FrameData(
        rgb=np.zeros((2, 4, 3), np.uint8),
        z_depth=z,
        K=np.eye(3),
        valid=np.array([[1, 1, 1, 0], [1, 1, 1, 1]], bool),
        depth_range=DepthRange(0.001, 10.0),
        extra={"depth_encoding": "test"},
    )
    expected = np.array([[0, 0, 1, 0], [1, 0, 0, 0]], bool)
    np.testing.assert_array_equal(data.valid_mask(), expected)
    assert data.spec_facts() == {"depth_encoding": "test", "valid_depth_range_m": [0.001, 10.0]}
    assert "valid_depth_range_m" not in FrameData(rgb=data.rgb, z_depth=z, K=np.eye(3)).spec_facts()


def test_dataset_roots_source_frames_and_sized_npy_layers_name_what_is_missing(tmp_path):
    from datasets.base import LayoutError, SourceFrame, find_root, read_npy

    (tmp_path / "depth_selection" / "val_selection_cropped" / "image").mkdir(parents=True)
    wrappers = ("", "val_selection_cropped", "depth_selection/val_selection_cropped")
    assert find_root("kitti_dc", tmp_path, wrappers, ("image",)) == tmp_path / wrappers[2]
    with pytest.raises(LayoutError, match=r"indoors.*folder not found: no indoors/ or outdoor/ in \., val/"):
        find_root("diode", tmp_path, ("", "val"), ("indoors", "outdoor"))

    (tmp_path / "a.png").write_bytes(b"x")
    frame = SourceFrame.found("kitti_dc", "a", {"rgb": tmp_path / "a.png"}, {"k": 1})
    assert frame == SourceFrame("a", {"rgb": str(tmp_path / "a.png")}, {"k": 1})
    with pytest.raises(LayoutError, match=r"b\.png.*depth file for a\.png not found"):
        files = {"rgb": tmp_path / "a.png", "depth": tmp_path / "b.png"}
        SourceFrame.found("kitti_dc", "a", files, of="for a.png")

    np.save(tmp_path / "d.npy", np.ones((4, 6, 1), np.float32))
    assert read_npy("diode", tmp_path / "d.npy", "depth", (4, 6)).shape == (4, 6)
    with pytest.raises(LayoutError, match=r"d\.npy.*depth has shape \(4, 6\), expected 6x4"):
        read_npy("diode", tmp_path / "d.npy", "depth", (6, 4))
    with pytest.raises(LayoutError, match=r"d\.npy.*mask has dtype float32, expected bool_"):
        read_npy("diode", tmp_path / "d.npy", "mask", (4, 6), (np.bool_,))
