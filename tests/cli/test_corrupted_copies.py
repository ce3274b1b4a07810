"""Every subcommand on a corrupted copy of each input file it reads (issue 31): the systematic sweep
beside the hand-picked corpora of ``test_cli_errors.py`` and ``test_no_tracebacks.py``.

For each (subcommand, input) a valid input is built once (tiny frame folders, shards packed from
them, a dtof_tiny checkpoint, preset files, depth files, published dataset layouts from
``shared/real-samples``, a recipe with an asset library); each case copies it and corrupts ONE
file with a generic corruption: cut to half its bytes, emptied, its first 64 bytes overwritten with
garbage (not UTF-8, a NUL inside), and for text files a value of the wrong type. The command then
runs in-process through ``dtof.cli.main`` (``dtof render`` in a subprocess: bpy does not share a
process with torch and mitsuba) and must exit 2 with exactly one stderr line ``dtof <cmd>: error:
...`` that names the corrupted file, without a traceback, or exit 0 where that is the documented
behaviour (``dtof train --bad-shards skip``: a broken shard is named on stderr and left out).
Every input also runs uncorrupted (exit 0), so that the corruption is what each case tests.

Inputs a command does not read are not listed for it: ``sparsify`` of a frame folder reads
``camera.json`` and ``z_depth.exr``, ``preview`` draws no mask by default, ``simulate`` reads the
frame's camera and ``scene/`` (not its ground-truth maps). ``render`` model files: OBJ is a text
format without an end marker, and Blender's importer skips lines it does not parse, so a cut or a
wrong value in an ``.obj`` is not detectable; only an empty file and binary garbage are refused.
"""

from __future__ import annotations

import csv
import dataclasses
import io
import json
import re
import shutil
import subprocess
import sys
import tarfile
from collections.abc import Callable
from pathlib import Path

import numpy as np
import pytest

from frameio import write_camera, write_exr, write_mask, write_png, write_rgb
from frameio.measurement import write_measurement

ROOT = Path(__file__).resolve().parents[2]
_SHARED = [p / "real-samples" for p in (ROOT / "shared", ROOT.parent / "shared")]
REAL = next((p for p in _SHARED if (p / "formats").is_dir()), None)
W, H = 56, 42
PROGRESS = re.compile(r"\d+%\|.*\| *\d+/\d+ \[")
GARBAGE = (b"\xa5\x00GARBAGE\xff" * 8)[:64]

# --------------------------------------------------------------------------- corruptions


def truncate(data: bytes, kind: str) -> bytes:
    return data[: len(data) // 2]


def empty(data: bytes, kind: str) -> bytes:
    return b""


def garbage(data: bytes, kind: str) -> bytes:
    head = GARBAGE[: max(16, min(64, len(data)))]
    return head + data[len(head) :]


def wrong_type(data: bytes, kind: str) -> bytes:
    """A value of the wrong type: JSON's first value swapped (a number or list becomes a string,
    a string a list), TOML's first ``key = <number>`` a string, elsewhere (CSV, text tables, index
    files, XML) the first number a word."""
    text = data.decode()
    if kind == "json":
        d = json.loads(text)
        key = next(iter(d))
        d[key] = [1, 2] if isinstance(d[key], str) else "not-a-number"
        out = json.dumps(d)
    elif kind == "toml":
        out = re.sub(r"(?m)^(\w+\s*=\s*)-?\d[\d.e+-]*\s*$", r'\1"oops"', text, count=1)
    else:
        out = re.sub(r"(?<![\w.])-?\d+(\.\d+)?(e[-+]?\d+)?(?!\w)", "oops", text, count=1)
    assert out != text, f"wrong_type changed nothing in this {kind} file"
    return out.encode()


BINARY = (truncate, empty, garbage)
TEXT = (truncate, empty, garbage, wrong_type)
TEXT_KINDS = ("json", "toml", "csv", "txt", "xml")

# --------------------------------------------------------------------------- valid inputs


def _frames(folder: Path, n: int = 2) -> Path:
    """``n`` frames of one camera: rgb.png, z_depth.exr, mask.png, camera.json, dtof/native.npz."""
    rng = np.random.default_rng(1)
    K = [[40.0, 0.0, W / 2 - 0.5], [0.0, 40.0, H / 2 - 0.5], [0.0, 0.0, 1.0]]
    for i in range(n):
        f = folder / f"{i:06d}"
        f.mkdir(parents=True)
        write_rgb(f / "rgb.png", rng.integers(0, 255, (H, W, 3), dtype=np.uint8))
        write_exr(f / "z_depth.exr", rng.uniform(1.0, 3.0, (H, W)).astype(np.float32))
        write_mask(f / "mask.png", np.ones((H, W), bool))
        sparse = np.zeros((H, W), np.float32)
        sparse[3::7, 3::7] = 2.0
        write_measurement(
            f / "dtof" / "native.npz", {"depth": sparse, "confidence": (sparse > 0).astype(np.float32)}, {}
        )
        pose = np.eye(4)
        pose[0, 3] = 0.1 * i
        write_camera(f, {"K": K, "width": W, "height": H, "world_from_camera": pose.tolist()})
    return folder


def _import_layouts(root: Path) -> dict[str, Path]:
    """Published layouts of real files: TartanAir (3 frames + poses), Redwood (3 frames + rgbd.match),
    the Open3D sample's TUM/SUN/NYU files, one Hypersim frame with its camera-table row."""
    formats, open3d = REAL / "formats", REAL / "rgbd-open3d"
    out = {"tartanair": root / "tartanair", "redwood": root / "redwood", "open3d": root / "open3d"}
    shutil.copytree(formats / "tartanair", out["tartanair"])
    red = out["redwood"]
    for i in range(3):
        for sub, ext in (("color", "jpg"), ("depth", "png")):
            (red / sub).mkdir(parents=True, exist_ok=True)
            shutil.copy(open3d / sub / f"{i:05d}.{ext}", red / sub)
    (red / "rgbd.match").write_text("".join(f"depth/{i:05d}.png color/{i:05d}.jpg\n" for i in range(3)))
    shutil.copytree(open3d / "other_formats", out["open3d"] / "other_formats")
    hs = out["hypersim"] = root / "hypersim"
    images = hs / "ai_037_002" / "images"
    (images / "scene_cam_00_geometry_hdf5").mkdir(parents=True)
    depth = "scene_cam_00_geometry_hdf5/frame.0000.depth_meters.hdf5"
    shutil.copy(formats / "hypersim" / "ai_037_002" / "images" / depth, images / depth)
    (images / "scene_cam_00_final_preview").mkdir()  # the sample has no colour image: a grey one
    write_rgb(
        images / "scene_cam_00_final_preview" / "frame.0000.tonemap.jpg",
        np.full((768, 1024, 3), 128, np.uint8),
    )
    with open(formats / "hypersim" / "metadata" / "metadata_camera_parameters.csv", newline="") as f:
        row = next(r for r in csv.DictReader(f) if r["scene_name"] == "ai_037_002")
    (hs / "metadata").mkdir()
    with open(hs / "metadata" / "cameras.csv", "w", newline="") as f:  # the scene's row only
        writer = csv.DictWriter(f, list(row))
        writer.writeheader()
        writer.writerow(row)
    for p in root.rglob("*"):
        p.chmod(0o755 if p.is_dir() else 0o644)  # the shared copies are read-only
    return out


@pytest.fixture(scope="module")
def good(tmp_path_factory) -> dict[str, Path]:
    """The valid inputs (numpy and frameio only; torch, mitsuba and bpy come with their fixtures)."""
    from dtof.cli import main
    from sensors.preset import get_preset, preset_to_toml

    root = tmp_path_factory.mktemp("corrupted_copies_good")
    frames = _frames(root / "frames")
    write_rgb(root / "rgb.png", np.full((H, W, 3), 100, np.uint8))
    sparse = np.zeros((H, W), np.float32)
    sparse[3::7, 3::7] = 2.0
    np.save(root / "sparse.npy", sparse)
    np.savez(root / "sparse.npz", depth=sparse)
    write_exr(root / "depth.exr", np.full((H, W), 2.0, np.float32))
    write_png(root / "depth.png", np.full((H, W), 2000, np.uint16))
    preset = get_preset("vl53l5cx_4x4")
    (root / "preset.toml").write_text(preset_to_toml(preset))
    (root / "preset.json").write_text(json.dumps(preset.to_dict()))
    assert main(["pack", str(frames), "--out", str(root / "shards")]) == 0
    assert main(["pack", str(frames), "--out", str(root / "shards2"), "--shard-size", "1"]) == 0
    return {
        "frames": frames,
        "shards": root / "shards",
        "shards2": root / "shards2",
        **{p.stem.replace(".", "_") + "_" + p.suffix[1:]: p for p in root.iterdir() if p.is_file()},
    }


@pytest.fixture(scope="module")
def checkpoint(good) -> Path:
    from trainer.checkpoint import save_checkpoint
    from trainer.models.registry import build_model

    tiny = build_model("dtof_tiny")
    state = tiny.state_dict()
    # an untrained model marks a random share of pixels valid, some draws none (which dtof infer
    # refuses): the mask head's last bias at +10 marks every pixel valid
    state["decoder.mask_head.conv2.bias"].fill_(10.0)
    path = good["frames"].parent / "tiny" / "checkpoint.pt"
    path.parent.mkdir()
    save_checkpoint(path, {"model_config": dict(tiny.config), "model": state, "train_config": {}})
    return path


@pytest.fixture(scope="module")
def run_checkpoint(good) -> Path:
    """The checkpoint of a one-step ``dtof train`` run with the cases' settings (so a rerun resumes)."""
    from dtof.cli import main

    out = good["frames"].parent / "run"
    argv = [a.format(out=out) for a in TRAIN]
    assert main(["train", "--data", str(good["frames"]), *argv]) == 0
    return out / "checkpoint.pt"


@pytest.fixture(scope="module")
def scene_frames(good) -> Path:
    """One frame ``dtof simulate`` can measure: camera.json and scene/ (scene.xml, meshes/wall.ply)."""
    from sensors_mitsuba_fixtures import make_frame

    ds = good["frames"].parent / "scene_frames"
    make_frame(ds)
    return ds


@pytest.fixture(scope="module")
def layouts(good) -> dict[str, Path]:
    if REAL is None:
        pytest.skip(f"shared/real-samples not found (looked in {', '.join(map(str, _SHARED))})")
    return _import_layouts(good["frames"].parent / "layouts")


@pytest.fixture(scope="module")
def library(good) -> Path:
    """A 64x48 tabletop recipe with textures, an HDRI and a model (``tests/helpers/asset_library``)."""
    from asset_library import LIB_KEYS, write_library, write_recipe

    root = good["frames"].parent / "library"
    write_library(root)
    write_recipe(root, "lib", LIB_KEYS + 'hdris = "hdris"\n')
    return root


# --------------------------------------------------------------------------- the matrix


@dataclasses.dataclass(frozen=True)
class Case:
    """``cmd`` run with ``argv`` on a copy of input ``source`` whose ``member`` (a path inside the
    copied folder; ``TAR!MEMBER`` for a member of a tar shard; "" for the copied file itself) is
    corrupted. ``{src}`` in ``argv`` is the copy, ``{out}`` a fresh output folder, other
    ``{names}`` the valid inputs. ``skipped``: the documented exit-0 cases (the corruptions for
    which the command leaves the file out and names it on stderr)."""

    cmd: str
    source: str
    member: str
    kind: str
    argv: tuple[str, ...]
    layer: str = "core"
    skipped: tuple[Callable, ...] = ()
    by_name: bool = False  # the message may name the file without its folder (Mitsuba's own text)

    @property
    def id(self) -> str:
        what = self.member.replace("!", ":") or self.source
        return f"{self.cmd}-{self.source}-{what}"

    @property
    def corruptions(self) -> tuple[Callable, ...]:
        if self.source == "library" and self.member.endswith(".obj"):
            return (empty, garbage)  # see the module docstring
        return TEXT if self.kind in TEXT_KINDS else BINARY


FRAME = [("000000/camera.json", "json"), ("000000/rgb.png", "png"), ("000000/z_depth.exr", "exr")]
MASK = [("000000/mask.png", "png")]
NATIVE = [("000000/dtof/native.npz", "npz")]
TRAIN = (
    *("--iterations", "1", "--batch-size", "1", "--workers", "0", "--device", "cpu", "--model", "dtof_tiny"),
    *("--rgb-tokens", "20,30", "--depth-tokens", "10,20", "--crop-pixels", "500,1000", "--out", "{out}"),
)
EVAL = ("--out", "{out}", "--device", "cpu")
INFER = ("--device", "cpu", "--out", "{out}")
SIM = ("--mode", "ray", "--spp", "1")


def _cases() -> list[Case]:
    c: list[Case] = []
    # sparsify: a frame folder (its camera and depth), depth files of each format
    sparsify = ("--pattern", "random500", "--out", "{out}/p.npy")
    for m, k in FRAME[::2]:
        c.append(Case("sparsify", "frames", m, k, ("{src}/000000", *sparsify)))
    for name in ("depth_exr", "sparse_npy", "sparse_npz", "depth_png"):
        scale = ("--depth-scale", "0.001") if name == "depth_png" else ()
        c.append(Case("sparsify", name, "", name.split("_")[1], ("{src}", *sparsify, *scale)))
    # preview: frames (the default panels), the measurement of --sensor
    for m, k in FRAME:
        c.append(Case("preview", "frames", m, k, ("{src}", "--width", "64", "--out", "{out}")))
    for m, k in NATIVE:
        c.append(
            Case(
                "preview", "frames", m, k, ("{src}", "--width", "64", "--sensor", "native", "--out", "{out}")
            )
        )
    # pack: every file of a frame that a training sample decodes
    for m, k in FRAME + MASK + NATIVE:
        c.append(Case("pack", "frames", m, k, ("{src}", "--out", "{out}")))
    # export: frames into TUM (one camera), the measurement into KITTI-DC's velodyne_raw
    for m, k in FRAME:
        c.append(Case("export", "frames", m, k, ("tum", "{src}", "--out", "{out}")))
    for m, k in NATIVE:
        c.append(
            Case("export", "frames", m, k, ("kitti-dc", "{src}", "--sparse", "dtof/native", "--out", "{out}"))
        )
    # sensors: preset files
    for name in ("preset_toml", "preset_json"):
        c.append(Case("sensors", name, "", name.split("_")[1], ("{src}",)))
    # import: published layouts, one file of each kind
    tartan = ("tartanair", "{src}", "--out", "{out}", "--limit", "1")
    for m, k in [
        ("P000/image_left/000000_left.png", "png"),
        ("P000/depth_left/000000_left_depth.npy", "npy"),
        ("P000/pose_left.txt", "txt"),
    ]:
        c.append(Case("import", "tartanair", m, k, tartan))
    for m, k in [("color/00000.jpg", "jpg"), ("depth/00000.png", "png"), ("rgbd.match", "txt")]:
        c.append(Case("import", "redwood", m, k, ("redwood", "{src}", "--out", "{out}", "--limit", "1")))
    for m, k in [
        ("other_formats/TUM_depth.png", "png"),
        ("other_formats/SUN_color.jpg", "jpg"),
        ("other_formats/NYU_depth.pgm", "pgm"),
        ("other_formats/NYU_color.ppm", "ppm"),
    ]:
        c.append(Case("import", "open3d", m, k, ("rgbd_open3d", "{src}", "--out", "{out}")))
    hypersim = ("hypersim", "{src}", "--out", "{out}", "--option", "camera_table={src}/metadata/cameras.csv")
    for m, k in [
        ("ai_037_002/images/scene_cam_00_geometry_hdf5/frame.0000.depth_meters.hdf5", "hdf5"),
        ("ai_037_002/images/scene_cam_00_final_preview/frame.0000.tonemap.jpg", "jpg"),
        ("metadata/cameras.csv", "csv"),
    ]:
        c.append(Case("import", "hypersim", m, k, hypersim))
    # simulate / experiment (Mitsuba): the preset file, the frame's camera and scene
    c.append(
        Case("simulate", "preset_toml", "", "toml", ("{scene_frames}", "--sensor", "{src}", *SIM), "mitsuba")
    )
    simulate = ("{src}", "--sensor", "vl53l5cx_4x4", *SIM)
    for m, k in [("000000/camera.json", "json"), ("000000/scene/scene.xml", "xml")]:
        c.append(Case("simulate", "scene_frames", m, k, simulate, "mitsuba"))
    # a mesh scene.xml refers to: Mitsuba's message names it as scene.xml does, "wall.ply"
    c.append(
        Case(
            "simulate",
            "scene_frames",
            "000000/scene/meshes/wall.ply",
            "ply",
            simulate,
            "mitsuba",
            by_name=True,
        )
    )
    quick = ("--out", "{out}", "--studies", "ranging", "--quick")
    c.append(Case("experiment", "preset_toml", "", "toml", ("--sensor", "{src}", *quick), "mitsuba"))
    # eval / infer / train (torch): frames, measurements, shards and their members, checkpoints
    for m, k in FRAME + MASK:
        c.append(
            Case("eval", "frames", m, k, ("--data", "{src}", "--protocol", "random500", *EVAL), "trainer")
        )
    for m, k in NATIVE:
        c.append(Case("eval", "frames", m, k, ("--data", "{src}", "--protocol", "native", *EVAL), "trainer"))
    for m, k in [
        ("shard-000000.tar", "tar"),
        ("index.json", "json"),
        ("shard-000000.tar!frames-000000.rgb.png", "png"),
        ("shard-000000.tar!frames-000000.mask.png", "png"),
    ]:
        c.append(
            Case("eval", "shards", m, k, ("--data", "{src}", "--protocol", "random500", *EVAL), "trainer")
        )
    c.append(
        Case("eval", "checkpoint", "", "pt", ("--ckpt", "{src}", "--data", "{frames}", *EVAL), "trainer")
    )
    c.append(
        Case(
            "infer",
            "checkpoint",
            "",
            "pt",
            ("--rgb", "{rgb_png}", "--sparse", "{sparse_npy}", "--ckpt", "{src}", *INFER),
            "trainer",
        )
    )
    c.append(
        Case(
            "infer",
            "rgb_png",
            "",
            "png",
            ("--rgb", "{src}", "--sparse", "{sparse_npy}", "--ckpt", "{checkpoint}", *INFER),
            "trainer",
        )
    )
    for name in ("sparse_npy", "sparse_npz", "depth_exr", "depth_png"):
        c.append(
            Case(
                "infer",
                name,
                "",
                name.split("_")[1],
                ("--rgb", "{rgb_png}", "--sparse", "{src}", "--ckpt", "{checkpoint}", *INFER),
                "trainer",
            )
        )
    for m, k in FRAME + MASK:
        c.append(Case("train", "frames", m, k, ("--data", "{src}", "--frames", "0:1", *TRAIN), "trainer"))
    for m, k in NATIVE:
        physical = ("--sensor", "native", "--physical-ratio", "1")
        c.append(
            Case(
                "train", "frames", m, k, ("--data", "{src}", "--frames", "0:1", *physical, *TRAIN), "trainer"
            )
        )
    for m, k in [
        ("shard-000000.tar", "tar"),
        ("index.json", "json"),
        ("shard-000000.tar!frames-000000.camera.json", "json"),
        ("shard-000000.tar!frames-000000.z_depth.exr", "exr"),
    ]:
        c.append(Case("train", "shards", m, k, ("--data", "{src}", *TRAIN), "trainer"))
    # --bad-shards skip (the default): a broken shard of two is left out, named, and the run goes on
    c.append(
        Case("train", "shards2", "shard-000001.tar", "tar", ("--data", "{src}", *TRAIN), "trainer", BINARY)
    )
    resume = ("--data", "{frames}", *TRAIN[:-1], "{src_dir}")  # --out: the folder of the corrupted copy
    c.append(Case("train", "run_checkpoint", "", "pt", resume, "trainer"))
    # render (Blender, a subprocess): the recipe and the asset files it checks before any frame
    for m, k in [
        ("lib.toml", "toml"),
        ("textures/Bricks076_1K-PNG/Bricks076_1K-PNG_Color.png", "png"),
        ("hdris/sky.exr", "exr"),
        ("models/toy/cube.obj", "obj"),
    ]:
        c.append(
            Case(
                "render",
                "library",
                m,
                k,
                ("--recipe", "{src}/lib.toml", "--count", "1", "--out", "{out}"),
                "blender",
            )
        )
    return c


CASES = _cases()
RUNS = [
    pytest.param(
        case, corruption, marks=getattr(pytest.mark, case.layer), id=f"{case.id}-{corruption.__name__}"
    )
    for case in CASES
    for corruption in case.corruptions
]
CONTROLS = {}
for _case in CASES:  # one clean run per distinct command line (not experiment: ~5 s, render: a frame)
    if _case.cmd not in ("experiment", "render"):  # infer: ~2 s each, its depth files are sparsify's
        CONTROLS.setdefault(
            (_case.cmd,) if _case.cmd == "infer" else (_case.cmd, _case.source, _case.argv), _case
        )

# --------------------------------------------------------------------------- running


def _corrupt_tar_member(tar_path: Path, member: str, corrupt: Callable, kind: str) -> None:
    """Rewrite the shard with one member's bytes corrupted (the tar itself stays well-formed)."""
    with tarfile.open(tar_path) as tar:
        items = [(m.name, tar.extractfile(m).read()) for m in tar.getmembers()]
    assert member in dict(items), (member, [n for n, _ in items])
    with tarfile.open(tar_path, "w", format=tarfile.USTAR_FORMAT) as tar:
        for name, data in items:
            data = corrupt(data, kind) if name == member else data
            info = tarfile.TarInfo(name)
            info.size = len(data)
            tar.addfile(info, io.BytesIO(data))


def _prepare(case: Case, corruption: Callable | None, request, tmp_path: Path) -> tuple[list[str], list[str]]:
    """Copy the case's input, corrupt its member; returns the command line and the strings of
    which the error line must hold one (the corrupted file's path, or its name)."""
    values = {k: str(v) for k, v in request.getfixturevalue("good").items()}
    for name in ("checkpoint", "scene_frames"):  # built only for the cases that use them
        if case.source == name or f"{{{name}}}" in " ".join(case.argv):
            values[name] = str(request.getfixturevalue(name))
    source = (
        request.getfixturevalue(case.source)
        if case.source in ("checkpoint", "run_checkpoint", "scene_frames", "library")
        else request.getfixturevalue("layouts")[case.source]
        if case.source in ("tartanair", "redwood", "open3d", "hypersim")
        else Path(values[case.source])
    )
    work = tmp_path / "src"
    work.mkdir()
    copy = work / source.name  # checkpoints: checkpoint.pt, which dtof train resumes from in {src_dir}
    (shutil.copytree if source.is_dir() else shutil.copy)(source, copy)
    names = []
    if corruption is not None:
        tar_name, _, tar_member = case.member.partition("!")
        target = copy / tar_name if tar_name else copy
        if tar_member:
            _corrupt_tar_member(target, tar_member, corruption, case.kind)
            names = [f"{target}:{tar_member}"]
        else:
            target.write_bytes(corruption(target.read_bytes(), case.kind))
            names = [str(target), f'"{target.name}"'] if case.by_name else [str(target)]
    values.update(src=str(copy), src_dir=str(work), out=str(tmp_path / "out"))
    argv = [case.cmd, *(a.format(**values) for a in case.argv)]
    return argv, names


def _run(argv: list[str], capsys) -> tuple[int, str, list[str]]:
    from dtof.cli import main

    if argv[0] == "render":  # bpy: its own process
        proc = subprocess.run(
            [sys.executable, "-m", "dtof.cli", *argv, "--samples", "1", "--no-mitsuba", "--threads", "2"],
            cwd=ROOT,
            capture_output=True,
            text=True,
            errors="backslashreplace",
            timeout=300,
        )
        code, out, err = proc.returncode, proc.stdout, proc.stderr
    else:
        code = main(argv)
        out, err = capsys.readouterr()
    lines = [line for line in err.splitlines() if line.strip() and not PROGRESS.search(line)]
    return code, out + err, lines


@pytest.mark.parametrize("case, corruption", RUNS)
def test_a_corrupted_copy_is_one_line_naming_the_file(case: Case, corruption, request, tmp_path, capsys):
    argv, names = _prepare(case, corruption, request, tmp_path)
    code, text, lines = _run(argv, capsys)
    assert "Traceback" not in text, text
    if corruption in case.skipped:  # documented: left out, named on stderr, the run goes on
        assert code == 0, text
        assert any(any(n in line for n in names) for line in lines), (names, lines)
        return
    assert code == 2, (code, text)
    assert len(lines) == 1, lines
    line = lines[0]
    assert line.startswith(f"dtof {case.cmd}: error: "), line
    assert any(n in line for n in names), (names, line)
    assert len(line) < 600, line  # a reason, not a dumped table or a paragraph of advice


@pytest.mark.parametrize(
    "case", [pytest.param(c, marks=getattr(pytest.mark, c.layer), id=c.id) for c in CONTROLS.values()]
)
def test_the_uncorrupted_input_runs_cleanly(case: Case, request, tmp_path, capsys):
    argv, _ = _prepare(case, None, request, tmp_path)
    code, text, _ = _run(argv, capsys)
    assert code == 0, text
    assert "Traceback" not in text


@pytest.mark.core
def test_the_sweep_covers_every_subcommand_that_reads_files():
    from dtof.cli import COMMANDS

    covered = {c.cmd for c in CASES}
    assert set(COMMANDS) - covered == {"demo", "bench"}, set(COMMANDS) - covered  # they read no file
    kinds = {c.kind for c in CASES}
    assert {"json", "toml", "csv", "txt", "xml", "png", "exr", "npz", "npy", "tar", "pt", "hdf5"} <= kinds
    assert len(RUNS) >= 200, len(RUNS)
