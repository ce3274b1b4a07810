"""Dataset importers (``datasets``): for every format a tiny dataset in exactly the
published layout and encoding is written, imported, and the frame folder compared with the known
depth (1e-6 relative), intrinsics, mask and native sparse input. Also resume, parallel import
(``dtof import --workers N`` through :mod:`farm`) and bad input (wrong layout, wrong dtype/shape,
missing intrinsics)."""

from __future__ import annotations

import json
import math
import os
from pathlib import Path

import cv2
import numpy as np
import pytest

from datasets import LayoutError, format_names, import_dataset
from frameio import FrameError, list_frames, load_frame, read_json

pytestmark = pytest.mark.core

H, W = 12, 16
RTOL = 1e-6
OPEN3D = Path("/work/shared/real-samples/rgbd-open3d")


def _rng(seed: int = 0) -> np.random.Generator:
    return np.random.default_rng(seed)


def _rgb(seed: int = 0, h: int = H, w: int = W) -> np.ndarray:
    return _rng(seed).integers(0, 256, size=(h, w, 3), dtype=np.uint8)


def _write_rgb(path: Path, rgb: np.ndarray) -> np.ndarray:
    """Write like the dataset does (PNG/JPEG/PPM) and return what a decoder reads back."""
    path.parent.mkdir(parents=True, exist_ok=True)
    assert cv2.imwrite(str(path), cv2.cvtColor(rgb, cv2.COLOR_RGB2BGR))
    return cv2.cvtColor(cv2.imread(str(path), cv2.IMREAD_COLOR), cv2.COLOR_BGR2RGB)


def _write_png(path: Path, a: np.ndarray) -> None:
    path.parent.mkdir(parents=True, exist_ok=True)
    assert cv2.imwrite(str(path), a)


def _check(folder: Path, rgb, z, valid, K, pose=None, native=None):
    """The frame folder holds exactly the expected arrays."""
    f = load_frame(folder, ("rgb", "z_depth", "mask"))
    assert np.array_equal(f.rgb, rgb)
    valid = np.asarray(valid, bool) & (np.asarray(z) > 0)
    assert np.array_equal(f.mask, valid)
    assert np.all(f.z_depth[~valid] == 0)
    np.testing.assert_allclose(f.z_depth[valid], np.asarray(z, np.float64)[valid], rtol=RTOL)
    np.testing.assert_allclose(f.K, K, rtol=1e-12)
    np.testing.assert_allclose(f.world_from_camera, np.eye(4) if pose is None else pose, rtol=1e-9, atol=1e-9)
    npz = folder / "dtof" / "native.npz"
    assert npz.is_file() == (native is not None)
    if native is not None:
        with np.load(npz) as d:
            for k, v in native.items():
                np.testing.assert_allclose(d[k], v, rtol=RTOL, err_msg=k)
            assert d["depth"].shape == (f.height, f.width) and d["confidence"].shape == (f.height, f.width)
    return read_json(folder / "spec.json")


# --------------------------------------------------------------------------- benchmarks


def _kitti(root: Path, n: int = 2, bad_dtype_frame: int | None = None) -> list[dict]:
    base = root / "depth_selection" / "val_selection_cropped"
    out = []
    for i in range(n):
        drive = "2011_09_26_drive_0002_sync"
        rgb = _write_rgb(base / "image" / f"{drive}_image_{5 + i:010d}_image_02.png", _rgb(i))
        gt = _rng(10 + i).integers(256, 80 * 256, size=(H, W)).astype(np.uint16)
        gt[0, :4] = 0
        velo = np.zeros((H, W), np.uint16)
        velo[::3] = (gt[::3] * _rng(20 + i).uniform(0.95, 1.05, size=gt[::3].shape)).astype(np.uint16)
        velo[::3][gt[::3] == 0] = 0
        if bad_dtype_frame == i:
            _write_png(
                base / "groundtruth_depth" / f"{drive}_groundtruth_depth_{5 + i:010d}_image_02.png",
                (gt // 256).astype(np.uint8),
            )
        else:
            _write_png(
                base / "groundtruth_depth" / f"{drive}_groundtruth_depth_{5 + i:010d}_image_02.png", gt
            )
        _write_png(base / "velodyne_raw" / f"{drive}_velodyne_raw_{5 + i:010d}_image_02.png", velo)
        K = np.array([[721.5377, 0, 596.5593 - i], [0, 721.5377, 149.854], [0, 0, 1]])
        (base / "intrinsics").mkdir(parents=True, exist_ok=True)
        (base / "intrinsics" / f"{drive}_image_{5 + i:010d}_image_02.txt").write_text(
            " ".join(f"{x:.6e}" for x in K.reshape(-1)) + "\n"
        )
        out.append({"rgb": rgb, "z": gt / 256.0, "valid": gt > 0, "K": K, "sparse": velo / 256.0})
    return out


def test_kitti_dc_val_selection_cropped(tmp_path):
    truth = _kitti(tmp_path / "src")
    out = tmp_path / "out"
    r = import_dataset("kitti_dc", tmp_path / "src", out)
    assert (r.n_frames, r.written) == (2, 2)
    for i, t in enumerate(truth):
        spec = _check(
            out / f"{i:06d}",
            t["rgb"],
            t["z"],
            t["valid"],
            t["K"],
            native={"depth": t["sparse"], "confidence": (t["sparse"] > 0).astype(np.float32)},
        )
        assert spec["source"]["format"] == "kitti_dc"
        assert spec["source"]["frame_id"] == f"2011_09_26_drive_0002_sync_image_{5 + i:010d}_image_02"


def test_zjul5_h5(tmp_path):
    import h5py

    src = tmp_path / "ZJUL5"
    (src / "cafe2").mkdir(parents=True)
    names = []
    truths = []
    for i in range(2):
        rng = _rng(i)
        depth = rng.uniform(0.3, 4.0, size=(48, 64)).astype(np.float32)
        depth[:2] = 0
        rgb = _rgb(i, 48, 64)
        # 8x8 zones of 6x8 pixels, (y0, x0, y1, x1); one zone partly outside the image
        fr = np.array([[6 * r, 8 * c, 6 * r + 6, 8 * c + 8] for r in range(8) for c in range(8)], np.int64)
        hist = np.stack([rng.uniform(0.5, 3.0, 64), rng.uniform(0.01, 0.1, 64)], axis=1)
        mask = rng.random(64) > 0.2
        name = f"cafe2/16463809{i}.28328.h5"
        with h5py.File(src / name, "w") as f:
            for k, v in {"rgb": rgb, "depth": depth, "fr": fr, "hist_data": hist, "mask": mask}.items():
                f.create_dataset(k, data=v)
        names.append(name)
        sparse = np.zeros((48, 64), np.float32)
        for z in range(64):
            if mask[z]:
                y0, x0, y1, x1 = fr[z]
                sparse[int(round((y0 + y1 - 1) / 2)), int(round((x0 + x1 - 1) / 2))] = hist[z, 0]
        truths.append((rgb, depth, sparse, hist, fr, mask))
    (src / "data.json").write_text(json.dumps({"test": [{"filename": n} for n in reversed(names)]}))
    out = tmp_path / "out"
    import_dataset("zjul5", src, out)
    K = np.array([[611.2, 0, 323.4], [0, 609.6, 244.9], [0, 0, 1]])
    for i, (rgb, depth, sparse, hist, fr, mask) in enumerate(truths):  # ids sort like the file names
        _check(
            out / f"{i:06d}",
            rgb,
            depth,
            depth > 0,
            K,
            native={
                "depth": sparse,
                "confidence": (sparse > 0).astype(np.float32),
                "hist_data": hist,
                "fr": fr,
                "zone_mask": mask,
            },
        )


def test_diode_val(tmp_path):
    src = tmp_path / "val"
    truths = {}
    for domain in ("indoors", "outdoor"):
        d = src / domain / "scene_00019" / "scan_00183"
        stem = f"00019_00183_{domain}_000_010"
        rgb = _write_rgb(d / f"{stem}.png", _rgb(1))
        depth = _rng(2).uniform(0.6, 300, size=(H, W, 1)).astype(np.float32)
        mask = (_rng(3).random((H, W)) > 0.3).astype(np.float32)
        np.save(d / f"{stem}_depth.npy", depth)
        np.save(d / f"{stem}_depth_mask.npy", mask)
        truths[domain] = (rgb, depth[:, :, 0], mask > 0)
    out = tmp_path / "out"
    r = import_dataset("diode", tmp_path, out, split="all")
    assert r.n_frames == 2
    K = np.array([[886.81, 0, 512], [0, 927.06, 384], [0, 0, 1]])
    for i, domain in enumerate(("indoors", "outdoor")):
        spec = _check(out / f"{i:06d}", *truths[domain], K)
        assert spec["domain"] == domain
    r = import_dataset("diode", src, tmp_path / "out_in", split="indoors")
    assert r.n_frames == 1


def _eth3d(root: Path) -> dict:
    scene = root / "courtyard"
    rgb = _write_rgb(scene / "images" / "dslr_images" / "DSC_0286.JPG", _rgb(4))
    depth = _rng(5).uniform(1, 30, size=(H, W)).astype(np.float32)
    depth[3, 3] = np.inf
    depth.astype("<f4").tofile(_mk(scene / "ground_truth_depth" / "dslr_images" / "DSC_0286.JPG"))
    calib = scene / "dslr_calibration_jpg"
    calib.mkdir(parents=True)
    (calib / "cameras.txt").write_text(
        "# Camera list with one line of data per camera:\n#   CAMERA_ID, MODEL, WIDTH, HEIGHT, PARAMS[]\n"
        f"0 THIN_PRISM_FISHEYE {W} {H} 3410.34 3409.98 8.5 6.25 0.01 -0.02 0 0 0.001 0 0 0\n"
    )
    q = np.array([0.9, 0.1, -0.3, 0.2])
    q /= np.linalg.norm(q)
    t = [0.5, -1.0, 2.0]
    (calib / "images.txt").write_text(
        "# Image list with two lines of data per image:\n"
        f"7 {q[0]} {q[1]} {q[2]} {q[3]} {t[0]} {t[1]} {t[2]} 0 dslr_images/DSC_0286.JPG\n"
        "100.0 200.0 -1 300.5 12.25 4\n"
    )
    w, x, y, z = q
    R = np.array(
        [
            [1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)],
            [2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)],
            [2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)],
        ]
    )
    pose = np.eye(4)
    pose[:3, :3] = R.T
    pose[:3, 3] = -R.T @ np.array(t)
    K = np.array([[3410.34, 0, 8.0], [0, 3409.98, 5.75], [0, 0, 1]])
    return {"rgb": rgb, "z": np.where(np.isfinite(depth), depth, 0), "K": K, "pose": pose}


def _mk(path: Path) -> Path:
    path.parent.mkdir(parents=True, exist_ok=True)
    return path


def test_eth3d_dslr_laser_depth(tmp_path):
    t = _eth3d(tmp_path / "src")
    out = tmp_path / "out"
    import_dataset("eth3d", tmp_path / "src", out)
    spec = _check(out / "000000", t["rgb"], t["z"], t["z"] > 0, t["K"], pose=t["pose"])
    assert spec["source"]["frame_id"] == "courtyard/DSC_0286"
    assert spec["distortion"]["model"] == "THIN_PRISM_FISHEYE"


def test_ibims1_core_raw(tmp_path):
    root = tmp_path / "ibims1_core_raw"
    rgb = _write_rgb(root / "rgb" / "corridor_01.png", _rgb(6))
    raw = _rng(7).integers(1, 65535, size=(H, W)).astype(np.uint16)
    inv = np.full((H, W), 1, np.uint8)  # the release stores 1 = valid
    inv[0, :5] = 0
    tr = np.full((H, W), 1, np.uint8)
    tr[5, 5:9] = 0
    _write_png(root / "depth" / "corridor_01.png", raw)
    _write_png(root / "mask_invalid" / "corridor_01.png", inv)
    _write_png(root / "mask_transp" / "corridor_01.png", tr)
    # calib/<name>.txt as published: one line "fx,fy,cx,cy", the principal point on the toolbox's
    # 1-based grid (evaluate_ibims_error_metrics.py back-projects meshgrid(range(1, W + 1), ...))
    _mk(root / "calib" / "corridor_01.txt").write_bytes(b"559.62,558.4,316.77,236.41\n")
    (tmp_path / "imagelist.txt").write_text("corridor_01\n")  # beside the folder, as downloaded
    import_dataset("ibims1", tmp_path, tmp_path / "out")
    K = np.array([[559.62, 0, 315.77], [0, 558.4, 235.41], [0, 0, 1]])  # 0-based: cx - 1, cy - 1
    spec = _check(tmp_path / "out" / "000000", rgb, raw / 65535.0 * 50.0, (inv > 0) & (tr > 0), K)
    assert spec["valid_depth_range_m"] == [0.0, None]  # evaluate_ibims.py: masks only, no cap


def test_ibims1_calib_file_other_layouts_are_refused(tmp_path):
    """Only the published four comma-separated numbers are read; a 3x3 matrix or a
    whitespace-separated line names the file and the expected layout; nothing is written."""
    from datasets.ibims1 import read_calib

    path = tmp_path / "calib.txt"
    for text in (b"559.62, 558.4, 316.77, 236.41\r\n", b"559.62,558.4,316.77,236.41"):
        path.write_bytes(text)
        np.testing.assert_allclose(read_calib(path), [[559.62, 0, 315.77], [0, 558.4, 235.41], [0, 0, 1]])
    for text in (b"559.62 558.4 316.77 236.41\n", b"559.62,0,316.77\n0,558.4,236.41\n0,0,1\n", b"1,2,3\n"):
        path.write_bytes(text)
        with pytest.raises(LayoutError, match=r"calib\.txt: calib: expected one line fx,fy,cx,cy"):
            read_calib(path)
    path.write_bytes(b"0,558.4,316.77,236.41\n")
    with pytest.raises(LayoutError, match=r"calib\.txt: calib: focal lengths must be finite and > 0"):
        read_calib(path)


def test_nyu_v2_labelled_test_split(tmp_path):
    import h5py
    import scipy.io

    n = 5
    images = _rng(8).integers(0, 256, size=(n, 3, W, H), dtype=np.uint8)  # MATLAB column-major
    depths = _rng(9).uniform(0.7, 9.9, size=(n, W, H)).astype(np.float32)
    with h5py.File(tmp_path / "nyu_depth_v2_labeled.mat", "w", userblock_size=512) as f:
        f.create_dataset("images", data=images)
        f.create_dataset("depths", data=depths)
    scipy.io.savemat(
        tmp_path / "splits.mat",
        {"trainNdxs": np.array([[1.0], [2.0], [4.0]]), "testNdxs": np.array([[3.0], [5.0]])},
    )
    out = tmp_path / "out"
    r = import_dataset("nyu_v2", tmp_path, out, options={"eigen_crop": False})
    assert r.n_frames == 2
    K = np.array(  # camera_params.m's principal point is 1-based: - 1 on our 0-based grid
        [
            [5.1885790117450188e02, 0, 3.2558244941119034e02 - 1],
            [0, 5.1946961112127485e02, 2.5373616633400465e02 - 1],
            [0, 0, 1],
        ]
    )
    for i, idx in enumerate((3, 5)):
        spec = _check(
            out / f"{i:06d}", images[idx - 1].transpose(2, 1, 0), depths[idx - 1].T, np.ones((H, W), bool), K
        )
        assert spec["source"]["frame_id"] == f"{idx:04d}" and spec["source"]["split"] == "test"


# --------------------------------------------------------------------------- training sets


def test_hypersim_ray_distance_to_planar(tmp_path):
    import h5py

    scene = tmp_path / "ai_001_001" / "images"
    rgb = _write_rgb(scene / "scene_cam_00_final_preview" / "frame.0000.tonemap.jpg", _rgb(10))
    ray = _rng(11).uniform(1, 20, size=(H, W)).astype(np.float16)
    ray[0, 0] = np.nan
    _mk(scene / "scene_cam_00_geometry_hdf5" / "x").parent.mkdir(parents=True, exist_ok=True)
    with h5py.File(scene / "scene_cam_00_geometry_hdf5" / "frame.0000.depth_meters.hdf5", "w") as f:
        f.create_dataset("dataset", data=ray)
    f_px = W / 2 / math.tan(math.radians(30))
    u, v = np.meshgrid(np.arange(W) - (W / 2 - 0.5), np.arange(H) - (H / 2 - 0.5))
    z = ray.astype(np.float64) * f_px / np.sqrt(u**2 + v**2 + f_px**2)
    K = np.array([[f_px, 0, W / 2 - 0.5], [0, f_px, H / 2 - 0.5], [0, 0, 1]])
    (tmp_path / "metadata_images_split_scene_v1.csv").write_text(
        "scene_name,camera_name,frame_id,included_in_public_release,exclude_reason,split_partition_name\n"
        "ai_001_001,cam_00,0,True,,train\n"
    )
    import_dataset("hypersim", tmp_path, tmp_path / "out", split="train")
    _check(tmp_path / "out" / "000000", rgb, np.nan_to_num(z), np.isfinite(ray), K)
    with pytest.raises(LayoutError, match="no frame found"):
        import_dataset("hypersim", tmp_path, tmp_path / "out_val", split="val")


def test_tartanair_sky_and_pose(tmp_path):
    seq = tmp_path / "abandonedfactory" / "Easy" / "P000"
    rgb = _write_rgb(seq / "image_left" / "000000_left.png", _rgb(12))
    depth = _rng(13).uniform(0.5, 80, size=(H, W)).astype(np.float32)
    depth[:3] = 10000.0  # the sky sphere
    np.save(_mk(seq / "depth_left" / "000000_left_depth.npy"), depth)
    (seq / "pose_left.txt").write_text("1.0 2.0 3.0 0.0 0.0 0.0 1.0\n")
    import_dataset("tartanair", tmp_path, tmp_path / "out")
    pose = np.eye(4)
    pose[:3, :3] = [[0, 0, 1], [1, 0, 0], [0, 1, 0]]  # OpenCV camera axes in the NED body frame
    pose[:3, 3] = (1, 2, 3)
    K = np.array([[320.0, 0, 320], [0, 320, 240], [0, 0, 1]])
    spec = _check(tmp_path / "out" / "000000", rgb, depth, depth < 1000, K, pose=pose)
    assert spec["source"]["frame_id"] == "abandonedfactory/Easy/P000/image_left/000000_left"


def test_vkitti2_cm_depth_sky_and_intrinsics(tmp_path):
    base = tmp_path / "Scene01" / "clone"
    rgb = _write_rgb(base / "frames" / "rgb" / "Camera_1" / "rgb_00003.jpg", _rgb(14))
    raw = _rng(15).integers(100, 60000, size=(H, W)).astype(np.uint16)
    raw[:2] = 65535
    _write_png(base / "frames" / "depth" / "Camera_1" / "depth_00003.png", raw)
    (base / "intrinsic.txt").write_text(
        "frame cameraID K[0,0] K[1,1] K[0,2] K[1,2]\n"
        "3 0 725.0087 725.0087 620.5 187\n3 1 725.0 724.0 620.0 186.5\n"
    )
    E = np.eye(4)
    E[:3, 3] = (0.5, 0, -2)
    (base / "extrinsic.txt").write_text(
        "frame cameraID r1,1 r1,2 r1,3 t1 r2,1 r2,2 r2,3 t2 r3,1 r3,2 r3,3 t3"
        " 0 0 0 1\n"
        "3 1 " + " ".join(str(x) for x in E.reshape(-1)) + "\n"
    )
    import_dataset("vkitti2", tmp_path, tmp_path / "out")
    K = np.array([[725.0, 0, 620.0], [0, 724.0, 186.5], [0, 0, 1]])
    _check(tmp_path / "out" / "000000", rgb, raw / 100.0, raw != 65535, K, pose=np.linalg.inv(E))


def test_blendedmvs_pfm_and_cams(tmp_path):
    pid = tmp_path / "5a3ca9cb270f0e3f14d0eddb"
    rgb = _write_rgb(pid / "blended_images" / "00000000.jpg", _rgb(16))
    _write_rgb(pid / "blended_images" / "00000000_masked.jpg", _rgb(17))
    depth = _rng(18).uniform(100, 900, size=(H, W)).astype(np.float32)
    depth[2, 2] = 0
    with open(_mk(pid / "rendered_depth_maps" / "00000000.pfm"), "wb") as f:
        f.write(f"Pf\n{W} {H}\n-1.0\n".encode())
        f.write(depth[::-1].astype("<f4").tobytes())  # PFM rows run bottom to top
    E = np.eye(4)
    E[:3, 3] = (1, 2, 3)
    K = np.array([[577.5, 0, 7.5], [0, 577.5, 5.5], [0, 0, 1]])
    _mk(pid / "cams" / "00000000_cam.txt").write_text(
        "extrinsic\n"
        + "\n".join(" ".join(str(x) for x in r) for r in E)
        + "\n\nintrinsic\n"
        + "\n".join(" ".join(str(x) for x in r) for r in K)
        + "\n\n425.0 2.5 192 905.0\n"
    )
    (tmp_path / "validation_list.txt").write_text(pid.name + "\n")
    r = import_dataset("blendedmvs", tmp_path, tmp_path / "out", split="val")
    assert r.n_frames == 1  # the _masked image is not a frame
    _check(tmp_path / "out" / "000000", rgb, depth, depth > 0, K, pose=np.linalg.inv(E))


# --------------------------------------------------------------------------- raw RGB-D


def test_tum_sequence_association_and_scale(tmp_path):
    seq = tmp_path / "rgbd_dataset_freiburg1_xyz"
    rgbs, raws = [], []
    stamps = [(1305031102.175304, 1305031102.160407), (1305031102.211214, 1305031102.226738)]
    for i, (tr, td) in enumerate(stamps):
        rgbs.append(_write_rgb(seq / "rgb" / f"{tr:.6f}.png", _rgb(20 + i)))
        raw = _rng(30 + i).integers(0, 40000, size=(H, W)).astype(np.uint16)
        _write_png(seq / "depth" / f"{td:.6f}.png", raw)
        raws.append(raw)
    (seq / "rgb.txt").write_text(
        "# color images\n# file: 'x.bag'\n# timestamp filename\n"
        "1305031102.175304 rgb/1305031102.175304.png\n"
        "1305031102.211214 rgb/1305031102.211214.png\n"
    )
    (seq / "depth.txt").write_text(
        "# depth maps\n# timestamp filename\n"
        "1305031102.160407 depth/1305031102.160407.png\n"
        "1305031102.226738 depth/1305031102.226738.png\n"
    )
    import_dataset("tum", seq, tmp_path / "out")
    K = np.array([[517.3, 0, 318.6], [0, 516.5, 255.3], [0, 0, 1]])
    for i in range(2):
        _check(tmp_path / "out" / f"{i:06d}", rgbs[i], raws[i] / 5000.0, raws[i] > 0, K)


def test_sun_rgbd_bit_rotation(tmp_path):
    frame = tmp_path / "SUNRGBD" / "kv1" / "NYUdata" / "NYU0001"
    rgb = _write_rgb(frame / "image" / "NYU0001.jpg", _rgb(40))
    mm = _rng(41).integers(0, 9000, size=(H, W)).astype(np.uint16)
    raw = ((mm.astype(np.uint32) << 3) | (mm.astype(np.uint32) >> 13)).astype(np.uint16)
    _write_png(frame / "depth" / "NYU0001.png", raw)
    _write_png(frame / "depth_bfx" / "NYU0001.png", raw)
    K = np.array([[518.857901, 0, 284.582449], [0, 519.469611, 208.736166], [0, 0, 1]])
    (frame / "intrinsics.txt").write_text("\n".join(" ".join(f"{x:.6f}" for x in r) for r in K) + "\n")
    import_dataset("sun_rgbd", tmp_path, tmp_path / "out")
    z = mm / 1000.0
    K[:2, 2] -= 1  # intrinsics.txt is 1-based (read_3d_pts_general.m)
    _check(tmp_path / "out" / "000000", rgb, z, (mm > 0) & (z <= 8.0), K)


def _pgm_le(path: Path, raw: np.ndarray) -> None:
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_bytes(f"P5 {raw.shape[1]} {raw.shape[0]} 65535\n".encode() + raw.astype("<u2").tobytes())


def test_nyu_raw_disparity(tmp_path):
    """A wall at raw 900 (1.825 m) with a no-return block; registered into the RGB camera
    (geometry against the toolbox and on real bytes: test_importers_nyu_sun.py)."""
    scene = tmp_path / "bedroom_0001"
    rgb = _write_rgb(scene / "r-1294886360.208451-2996770081.ppm", _rgb(50, 480, 640))
    _write_rgb(scene / "r-1294886363.301234-3143031900.ppm", _rgb(51, 480, 640))
    raw = np.full((480, 640), 900, np.uint16)
    raw[200:260, 300:360] = 2047
    _pgm_le(scene / "d-1294886360.215769-3143031805.pgm", raw)
    (scene / "a-1294886360.2-1.dump").write_bytes(b"\0" * 16)
    import_dataset("nyu_raw", tmp_path, tmp_path / "out")
    f = load_frame(tmp_path / "out" / "000000", ("rgb", "z_depth", "mask"))
    assert np.array_equal(f.rgb, rgb) and np.array_equal(f.mask, f.z_depth > 0)
    z = 351.3 / (1092.5 - 900.0)
    np.testing.assert_allclose(f.z_depth[f.mask], z, rtol=0.01)  # the wall, 0.3 deg tilted in RGB
    assert 0.7 < f.mask.mean() < 0.85 and not f.mask[230:260, 320:350].any()  # narrower FOV; the hole
    K = np.array([[518.857901, 0, 324.582449], [0, 519.469611, 252.736166], [0, 0, 1]])
    np.testing.assert_allclose(f.K, K, rtol=1e-8)  # camera_params.m, 1-based principal point - 1
    spec = read_json(tmp_path / "out" / "000000" / "spec.json")
    assert spec["registered_to_rgb"] is True
    assert spec["source"]["files"]["rgb"].endswith("r-1294886360.208451-2996770081.ppm")


def test_redwood_match_file_and_intrinsics_option(tmp_path):
    rgb = _write_rgb(tmp_path / "color" / "00000.jpg", _rgb(60))
    raw = _rng(61).integers(0, 4000, size=(H, W)).astype(np.uint16)
    _write_png(tmp_path / "depth" / "00000.png", raw)
    (tmp_path / "rgbd.match").write_text("depth/00000.png color/00000.jpg\n")
    import_dataset("redwood", tmp_path, tmp_path / "out", options={"intrinsics": "500,501,7.5,5.5"})
    _check(tmp_path / "out" / "000000", rgb, raw / 1000.0, raw > 0, [[500, 0, 7.5], [0, 501, 5.5], [0, 0, 1]])


@pytest.mark.skipif(not OPEN3D.is_dir(), reason="real samples not present")
def test_rgbd_open3d_real_samples(tmp_path):
    """The shipped real frames: every part decodes with its dataset's published conversion."""
    out = tmp_path / "out"
    import_dataset("rgbd_open3d", OPEN3D, out)
    frames = list_frames(out)
    ids = [read_json(f / "spec.json")["source"]["frame_id"] for f in frames]
    assert ids == ["nyu_raw"] + [f"redwood/{i:05d}" for i in range(5)] + ["sun_rgbd", "tum"]
    by_id = dict(zip(ids, frames))
    tum = cv2.imread(str(OPEN3D / "other_formats" / "TUM_depth.png"), cv2.IMREAD_UNCHANGED)
    f = load_frame(by_id["tum"], ("z_depth", "mask"))
    np.testing.assert_allclose(f.z_depth[tum > 0], tum[tum > 0] / 5000.0, rtol=RTOL)
    # NYU: registered into the RGB camera as the nyu_raw importer does (same bytes in a raw scene)
    scene = tmp_path / "nyu" / "scene_0001"
    scene.mkdir(parents=True)
    (scene / "r-1.000000-1.ppm").write_bytes((OPEN3D / "other_formats" / "NYU_color.ppm").read_bytes())
    (scene / "d-1.000000-1.pgm").write_bytes((OPEN3D / "other_formats" / "NYU_depth.pgm").read_bytes())
    import_dataset("nyu_raw", tmp_path / "nyu", tmp_path / "nyu_out")
    ref = load_frame(tmp_path / "nyu_out" / "000000", ("z_depth", "mask"))
    f = load_frame(by_id["nyu_raw"], ("z_depth", "mask"))
    assert np.array_equal(f.z_depth, ref.z_depth) and np.array_equal(f.mask, ref.mask)
    np.testing.assert_allclose(f.K, ref.K, rtol=1e-12)
    assert read_json(by_id["nyu_raw"] / "spec.json")["registered_to_rgb"] is True
    # ... and so not the depth camera's pixels: the disparity decoded in place differs
    nyu = cv2.imread(str(OPEN3D / "other_formats" / "NYU_depth.pgm"), cv2.IMREAD_UNCHANGED).byteswap()
    ok = (nyu < 2047) & f.mask
    in_place = 351.3 / (1092.5 - nyu[ok].astype(np.float64))
    assert np.mean(np.abs(f.z_depth[ok] - in_place) > 0.01 * in_place) > 0.2
    assert 0.5 < np.median(f.z_depth[f.mask]) < 10
    f = load_frame(by_id["sun_rgbd"], ("z_depth", "mask"))
    assert 0.3 < np.median(f.z_depth[f.mask]) < 8.0 and f.z_depth.max() <= 8.0
    assert read_json(by_id["redwood/00000"] / "spec.json")["source"]["files"] == {
        "rgb": "color/00000.jpg",
        "depth": "depth/00000.png",
    }


@pytest.mark.skipif(not OPEN3D.is_dir(), reason="real samples not present")
def test_spec_source_files_are_relative_to_the_dataset_however_src_is_given(tmp_path, monkeypatch):
    # a relative SRC through '..' used to keep that spelling ('../x/real-samples/.../color/00000.jpg')
    monkeypatch.chdir(tmp_path)
    relative = os.path.relpath(OPEN3D, tmp_path)
    assert relative.startswith("..")
    import_dataset("rgbd_open3d", relative, tmp_path / "out", limit=2)
    files = [read_json(f / "spec.json")["source"]["files"] for f in list_frames(tmp_path / "out")]
    assert files[1] == {"rgb": "color/00000.jpg", "depth": "depth/00000.png"}
    assert all(not v.startswith("..") for f in files for v in f.values())


# --------------------------------------------------------------------------- machinery, bad input


def test_every_format_is_registered_and_documented():
    names = format_names()
    assert len(names) == 17
    doc = (Path(__file__).parents[2] / "docs" / "datasets.md").read_text()
    for n in names:
        assert f"`{n}`" in doc, n


def _dtof_import(*args: str, timeout: float = 120):
    import os
    import subprocess
    import sys

    env = dict(os.environ, PYTHONPATH=str(Path(__file__).parents[2]))
    cmd = [sys.executable, "-m", "dtof.cli", "import", *args]
    return subprocess.run(cmd, env=env, capture_output=True, text=True, timeout=timeout)


def test_resume_and_parallel_import_are_identical(tmp_path):
    _kitti(tmp_path / "src", n=4)
    a, b = tmp_path / "a", tmp_path / "b"
    import_dataset("kitti_dc", tmp_path / "src", a)
    p = _dtof_import("kitti_dc", str(tmp_path / "src"), "--out", str(b), "--workers", "2")
    assert p.returncode == 0, p.stderr
    assert "import: 4 ok, 0 failed, 0 already done (local, 2 worker(s)" in p.stderr
    for fa, fb in zip(list_frames(a), list_frames(b), strict=True):
        za, zb = load_frame(fa, ("z_depth",)).z_depth, load_frame(fb, ("z_depth",)).z_depth
        assert np.array_equal(za, zb)
        assert read_json(fa / "spec.json") == read_json(fb / "spec.json")
        assert read_json(fa / "camera.json") == read_json(fb / "camera.json")
    rec = sorted(json.loads(x)["frame"] for x in (b / "manifest.jsonl").read_text().splitlines())
    assert rec == [f"{i:06d}" for i in range(4)]
    assert read_json(a / "import.json") == read_json(b / "import.json")
    r = import_dataset("kitti_dc", tmp_path / "src", a)
    assert (r.written, r.skipped) == (0, 4)
    import shutil

    shutil.rmtree(a / "000002")
    (a / ".000003.tmp-99999").mkdir()  # left by a killed run
    r = import_dataset("kitti_dc", tmp_path / "src", a)
    assert (r.written, r.skipped) == (1, 3)
    assert not list(a.glob(".*tmp*"))
    lines = (a / "manifest.jsonl").read_text().splitlines()
    assert len(lines) == 5 and json.loads(lines[-1])["frame"] == "000002"
    red = tmp_path / "redwood"
    _write_rgb(red / "color" / "00000.jpg", _rgb(0))
    _write_png(red / "depth" / "00000.png", np.ones((H, W), np.uint16))
    with pytest.raises(FrameError, match="different format"):
        import_dataset("redwood", red, a)


def test_wrong_layout_names_path_and_expected_layout(tmp_path):
    (tmp_path / "src" / "velodyne_raw").mkdir(parents=True)
    with pytest.raises(LayoutError) as e:
        import_dataset("kitti_dc", tmp_path / "src", tmp_path / "out")
    assert "image" in str(e.value) and "expected kitti_dc layout" in str(e.value)
    assert not (tmp_path / "out").exists() or not any((tmp_path / "out").iterdir())


def test_wrong_dtype_depth_stops_without_half_written_frame(tmp_path):
    _kitti(tmp_path / "src", n=2, bad_dtype_frame=1)
    out = tmp_path / "out"
    with pytest.raises(LayoutError) as e:
        import_dataset("kitti_dc", tmp_path / "src", out)
    assert "groundtruth_depth_0000000006" in str(e.value) and "16-bit" in str(e.value)
    assert [p.name for p in out.iterdir() if p.is_dir()] == ["000000"]  # the good frame, complete
    load_frame(out / "000000", ("rgb", "z_depth", "mask"))


def test_wrong_shape_depth_names_file(tmp_path):
    d = tmp_path / "val" / "indoors" / "scene_00001" / "scan_00001"
    _write_rgb(d / "a.png", _rgb(0))
    np.save(d / "a_depth.npy", np.ones((H, W + 1, 1), np.float32))
    np.save(d / "a_depth_mask.npy", np.ones((H, W), np.float32))
    with pytest.raises(LayoutError, match=r"a_depth\.npy.*shape"):
        import_dataset("diode", tmp_path, tmp_path / "out")
    assert not list_frames_or_empty(tmp_path / "out")
    np.save(d / "a_depth.npy", np.ones((H, W, 1), np.int32))
    with pytest.raises(LayoutError, match=r"a_depth\.npy.*dtype int32"):
        import_dataset("diode", tmp_path, tmp_path / "out")


def list_frames_or_empty(path: Path) -> list:
    return [p for p in path.iterdir() if p.is_dir()] if path.is_dir() else []


def test_missing_intrinsics_is_refused_before_writing(tmp_path):
    frame = tmp_path / "SUNRGBD" / "kv2" / "a" / "f1"
    _write_rgb(frame / "image" / "f1.jpg", _rgb(0))
    _write_png(frame / "depth" / "f1.png", np.ones((H, W), np.uint16))
    with pytest.raises(LayoutError) as e:
        import_dataset("sun_rgbd", tmp_path, tmp_path / "out")
    assert "intrinsics.txt" in str(e.value) and "expected sun_rgbd layout" in str(e.value)
    assert not list_frames_or_empty(tmp_path / "out")
    base = tmp_path / "k"
    _kitti(base)
    next((base / "depth_selection" / "val_selection_cropped" / "intrinsics").glob("*.txt")).unlink()
    with pytest.raises(LayoutError, match=r"intrinsics.*not found"):
        import_dataset("kitti_dc", base, tmp_path / "out2")
    assert not list_frames_or_empty(tmp_path / "out2")


def test_hdf5_missing_key_names_file_and_key(tmp_path):
    import h5py

    (tmp_path / "s").mkdir()
    with h5py.File(tmp_path / "s" / "1.h5", "w") as f:
        f.create_dataset("rgb", data=np.zeros((4, 4, 3), np.uint8))
        f.create_dataset("depth", data=np.zeros((4, 4), np.float32))
    with pytest.raises(LayoutError, match=r"1\.h5.*hist_data"):
        import_dataset("zjul5", tmp_path, tmp_path / "out")


def test_importers_need_no_torch():
    """Importing every format module of ``datasets`` must not load torch, bpy or mitsuba."""
    import subprocess
    import sys

    code = (
        "import sys, datasets as I\n"
        "[I.get_format(n) for n in I.format_names()]\n"
        "bad = [m for m in ('torch', 'bpy', 'mitsuba') if m in sys.modules]\n"
        "assert not bad, bad\n"
    )
    p = subprocess.run(
        [sys.executable, "-c", code],
        capture_output=True,
        text=True,
        cwd=Path(__file__).parents[2],
        timeout=120,
    )
    assert p.returncode == 0, p.stderr


def test_dtof_import_command(tmp_path):
    _kitti(tmp_path / "src", n=2)
    p = _dtof_import("kitti_dc", str(tmp_path / "src"), "--out", str(tmp_path / "out"))
    assert p.returncode == 0, p.stderr
    assert "2 written" in p.stdout and len(list_frames(tmp_path / "out")) == 2
    p = _dtof_import("kitti_dc", str(tmp_path / "nowhere"), "--out", str(tmp_path / "o2"), "--workers", "2")
    assert p.returncode == 2 and "expected kitti_dc layout" in p.stderr and "Traceback" not in p.stderr


def test_parallel_import_records_a_bad_frame_and_writes_the_others(tmp_path):
    """``--workers 2``: a frame that fails in its worker is retried, then recorded as failed in the
    manifest (exit 1); the frames beside it in the same task are still written."""
    _kitti(tmp_path / "src", n=4, bad_dtype_frame=1)
    out = tmp_path / "out"
    args = ["kitti_dc", str(tmp_path / "src"), "--out", str(out), "--workers", "2", "--retries", "1"]
    p = _dtof_import(*args)
    assert p.returncode == 1, p.stderr
    assert "import: 3 ok, 1 failed" in p.stderr and "1 retried" in p.stderr
    assert [f.name for f in list_frames(out)] == ["000000", "000002", "000003"]
    assert not list(out.glob(".*tmp*"))
    lines = [json.loads(x) for x in (out / "manifest.jsonl").read_text().splitlines()]
    failed = [r for r in lines if r["status"] == "failed"]
    assert [r["frame"] for r in failed] == ["000001"] and failed[0]["attempts"] == 2
    assert "16-bit" in failed[0]["error"] and "groundtruth_depth_0000000006" in failed[0]["error"]
    assert sorted(r["frame"] for r in lines if r["status"] == "ok") == ["000000", "000002", "000003"]
