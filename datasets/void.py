"""VOID (Wong et al., RA-L 2020): visual-inertial sparse points beside an RGB-D camera; the
layout VOICED, ScaffNet, KBNet and the other VOID benchmark methods read (import and export).

Published layout (``void_release.zip``, ``alexklwong/void-dataset`` README)::

    void_release/void_<density>/data/<sequence>/image/<timestamp>.png          RGB 640x480
    void_release/void_<density>/data/<sequence>/sparse_depth/<timestamp>.png   uint16, m = v / 256
    void_release/void_<density>/data/<sequence>/validity_map/<timestamp>.png   uint16, 0 or 256
    void_release/void_<density>/data/<sequence>/ground_truth/<timestamp>.png   uint16, m = v / 256
    void_release/void_<density>/data/<sequence>/absolute_pose/<timestamp>.txt  numpy text
    void_release/void_<density>/data/<sequence>/K.txt                          3x3, numpy text
    void_release/void_<density>/{train,test}_{image,sparse_depth,validity_map,ground_truth,
        absolute_pose,intrinsics}.txt   one path per line, relative to void_release/

(``data_utils.load_depth`` divides by 256 and treats 0 as none; ``load_validity_map`` expects
exactly the values 0 and 256; KBNet's ``setup_dataset_void.py`` takes a sequence as a test
sequence when it appears in ``test_image.txt`` and matches list lines as
``void_<density>/data/...``.) SRC is ``void_release`` (option ``density``, e.g. 1500, when it holds
several) or one ``void_<density>`` folder. The sparse depth becomes ``dtof/native.npz`` (confidence
1 where the validity map and the depth agree); ``absolute_pose`` (a 4x4 or 3x4 camera-to-world
matrix) becomes ``world_from_camera``. Splits: ``test``, ``train``. Images are taken as pinhole
(VOID's calibration also has radial-tangential terms, which the published loaders ignore too).

Valid ground truth: ``0.2 m < depth < 5.0 m``, the VOID benchmark's evaluation to the letter (KBNet's
``bash/void/run_kbnet_void{150,500,1500}.sh``: ``--min_evaluate_depth 0.2 --max_evaluate_depth
5.0``, compared strictly in its ``eval`` step: ``gt > min_evaluate_depth`` and ``gt <
max_evaluate_depth``), for both splits; options ``min_depth`` / ``max_depth`` (metres,
``max_depth=none`` for no cap) change it, e.g. to import an export of frames beyond 5 m whole.
The sparse input (``dtof/native.npz``) is not capped.

Export (``dtof export void SRC --sparse dtof/<preset>``, e.g. the phone-style dot sensor
``apple_lidar``, or ``pattern:<P>``) writes that layout under ``void_<density>/`` (option
``density``, default 1500: only the folder name the loaders look for, the points are the
sensor's), one sequence ``dtof_<split>_<NNN>`` per split and camera (its ``K.txt``), timestamps
``1e9 + index / fps`` s (option ``fps``, default 30), ``absolute_pose`` as the 4x4
``world_from_camera``, and the twelve list files.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from datasets.base import (
    DepthRange,
    FrameData,
    SourceFrame,
    importer_format,
    layout_error,
    listed_path,
    png_depth_m,
    read_image,
    read_matrix_text,
    read_png_layers,
    read_text,
    sparse_png_input,
)
from datasets.export import exporter_format

NAME = "void"
DEPTH_SCALE = 1.0 / 256.0
"""Metres per PNG unit (``data_utils.load_depth``)."""
VALID_VALUE = 256
"""Validity-map value of a measured pixel (``data_utils.save_validity_map``)."""
LISTS = ("image", "sparse_depth", "validity_map", "ground_truth", "intrinsics", "absolute_pose")
OPTIONS = {"density": "which void_<density> folder of void_release (150, 500, 1500)", **DepthRange.OPTIONS}
VALID_RANGE = DepthRange(0.2, 5.0)
"""The VOID evaluation range (KBNet's ``run_kbnet_void*.sh``: ``--min_evaluate_depth 0.2
--max_evaluate_depth 5.0``)."""
EXPORT_OPTIONS = {
    "density": "the void_<density> folder name (default 1500)",
    "fps": "frame rate of the timestamps (default 30)",
}


def _density_dir(src: Path, split: str, options: dict) -> Path:
    if (src / f"{split}_image.txt").is_file():
        return src
    found = sorted(p for p in src.glob("void_*") if (p / f"{split}_image.txt").is_file())
    if "density" in options:
        want = src / f"void_{options['density']}"
        if want not in found:
            raise layout_error(NAME, want / f"{split}_image.txt", "list file not found")
        return want
    if len(found) != 1:
        what = ", ".join(p.name for p in found) if found else "no void_<density>/ folder"
        raise layout_error(
            NAME, src / f"{split}_image.txt", f"list file not found ({what}; option density=N picks one)"
        )
    return found[0]


def _resolve(dens: Path, listing: Path, line: str) -> Path:
    """A list line as a path: relative to ``void_release`` (the published form), to the density
    folder, or to the folder above ``void_release``. Absolute paths and ``..`` are refused."""
    listed_path(NAME, dens.parent, listing, line)  # relative, not leaving the folder
    for base in (dens.parent, dens, dens.parent.parent):
        p = base / line
        if p.is_file():
            return p
    raise layout_error(NAME, listing, f"listed file {line!r} not found")


def scan(src: Path, split: str | None, options: dict) -> list[SourceFrame]:
    split = split or "test"
    depth_range = VALID_RANGE.from_options(NAME, options)
    dens = _density_dir(src, split, options)
    lists = {}
    for key in LISTS:
        path = dens / f"{split}_{key}.txt"
        if not path.is_file():
            if key == "absolute_pose":
                continue
            raise layout_error(NAME, path, "list file not found")
        lists[key] = (
            path,
            [ln.strip() for ln in read_text(NAME, path, path.name).splitlines() if ln.strip()],
        )
    n = len(lists["image"][1])
    for path, lines in lists.values():
        if len(lines) != n:
            raise layout_error(NAME, path, f"{len(lines)} lines, {dens / f'{split}_image.txt'} has {n}")
    frames = []
    for i in range(n):
        files = {key: str(_resolve(dens, path, lines[i])) for key, (path, lines) in lists.items()}
        source_id = str(Path(files["image"]).relative_to(dens.parent).with_suffix(""))
        frames.append(SourceFrame(source_id, files, {"depth_range_m": depth_range}))
    return frames


def load(src: SourceFrame) -> FrameData:
    rgb = read_image(NAME, src.files["image"], "image")
    layers = {role: f"{role} PNG" for role in ("ground_truth", "sparse_depth", "validity_map")}
    gt, sparse, validity = read_png_layers(NAME, src, rgb.shape[:2], layers, label="")
    K = read_matrix_text(NAME, src.files["intrinsics"], (3, 3), "K.txt")
    z = png_depth_m(gt, DEPTH_SCALE)
    pose = None
    if "absolute_pose" in src.files:
        path = Path(src.files["absolute_pose"])
        n = len(read_text(NAME, path, "absolute_pose").split())
        M = read_matrix_text(NAME, path, (4, 4) if n == 16 else (3, 4), "absolute_pose")
        pose = np.vstack([M[:3], [0.0, 0.0, 0.0, 1.0]])
    native = sparse_png_input(
        sparse, DEPTH_SCALE, "VOID sparse points (XIVO visual-inertial odometry)", validity
    )
    return FrameData(
        rgb=rgb,
        z_depth=z,
        depth_range=VALID_RANGE.of_frame(src.meta),
        K=K,
        world_from_camera=pose,
        native=native,
        extra={
            "depth_encoding": "uint16 PNG, metres = value / 256",
            "ground_truth": "ground_truth",
        },
    )


FORMAT = importer_format(
    __name__,
    title="VOID (visual-inertial sparse points, RealSense ground truth)",
    layout="void_release/void_<density>/{train,test}_*.txt + data/<sequence>/"
    "{image,sparse_depth,validity_map,ground_truth}/<t>.png (uint16, m = v/256), "
    "absolute_pose/<t>.txt, K.txt",
    splits=("test", "train"),
    options=OPTIONS,
    changes=("ground truth outside the VOID evaluation range 0.2 m < depth < 5 m is invalid",),
)


# --------------------------------------------------------------------------- export


def _export_option(settings: dict, key: str, default, kind=float):
    from datasets.export import ExportError

    value = settings["options"].get(key, default)
    if isinstance(value, bool) or not isinstance(value, int | float) or value <= 0 or kind(value) != value:
        raise ExportError(f"void: option {key}={value!r} must be a positive {kind.__name__}")
    return kind(value)


def export_assign(frames: list, settings: dict) -> list[dict]:
    from datasets.export import check_rigid, frame_timestamp, group_by_camera, split_frames

    density = _export_option(settings, "density", 1500, int)
    fps = _export_option(settings, "fps", 30.0)
    splits = split_frames(frames, settings, "test")
    groups = group_by_camera(frames, splits)
    out = []
    for info, split, group in zip(frames, splits, groups):
        check_rigid(info, NAME)
        seq = f"void_{density}/data/dtof_{split}_{group:03d}"
        stamp = f"{frame_timestamp(info.index, fps):.4f}"
        out.append(
            {
                "split": split,
                "density": density,
                "sequence": seq,
                "image": f"{seq}/image/{stamp}.png",
                "sparse_depth": f"{seq}/sparse_depth/{stamp}.png",
                "validity_map": f"{seq}/validity_map/{stamp}.png",
                "ground_truth": f"{seq}/ground_truth/{stamp}.png",
                "absolute_pose": f"{seq}/absolute_pose/{stamp}.txt",
                "intrinsics": f"{seq}/K.txt",
                "K": np.asarray(info.K).tolist(),
            }
        )
    return out


def export_write(files, frame, target: dict, settings: dict) -> dict:
    from datasets.export import encode_depth_png, matrix_text

    gt, gt_dropped = encode_depth_png(frame.z_depth, 1.0 / DEPTH_SCALE)
    sparse, sparse_dropped = encode_depth_png(frame.sparse, 1.0 / DEPTH_SCALE)
    validity = np.where(sparse > 0, VALID_VALUE, 0).astype(np.uint16)
    files.rgb_png(target["image"], frame.rgb)
    files.png16(target["sparse_depth"], sparse)
    files.png16(target["validity_map"], validity)
    files.png16(target["ground_truth"], gt)
    files.text(target["absolute_pose"], matrix_text(frame.world_from_camera))
    n = int(np.count_nonzero(sparse))
    warnings = []
    if n == 0 or n == sparse.size:
        warnings.append("validity maps without both 0 and 256: data_utils.load_validity_map asserts both")
    return {
        "counts": {
            "gt_pixels": int(np.count_nonzero(gt)),
            "gt_beyond_range": gt_dropped,
            "sparse_points": n,
            "sparse_beyond_range": sparse_dropped,
        },
        "warnings": warnings,
    }


def export_finish(files, targets: list[dict], records: list[dict], settings: dict) -> None:
    from datasets.export import matrix_text

    seen = {}
    for t in targets:
        seen.setdefault(t["intrinsics"], t["K"])
    for path, K in sorted(seen.items()):
        files.text(path, matrix_text(np.asarray(K)))
    density = targets[0]["density"]
    for split in ("train", "test"):
        chosen = [t for t in targets if t["split"] == split]
        for key in LISTS:
            files.text(f"void_{density}/{split}_{key}.txt", "".join(t[key] + "\n" for t in chosen))


EXPORT = exporter_format(
    __name__,
    title="VOID (VOICED / ScaffNet / KBNet data_utils and setup_dataset_void.py)",
    layout="void_<density>/data/dtof_<split>_<NNN>/{image,sparse_depth,validity_map,ground_truth}/"
    "<t>.png, absolute_pose/<t>.txt, K.txt + void_<density>/{train,test}_*.txt",
    holds=("sparse",),
    needs=("sparse",),
    eval_split="test",
    eval_fraction=0.1,
    options=EXPORT_OPTIONS,
)
