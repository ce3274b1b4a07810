"""Reliability of `dtof render` batches (64x48, 1 spp, in subprocesses): two renders on one folder
at once, SIGTERM at random moments then resume, a disk that fills up mid-batch, a read-only folder,
and ``--spec`` replay with the flags it applies or refuses.

"Identical" frames (rendered by other processes than the reference's): the same spec, scene files,
camera and ids exactly; the float maps to the tolerances of ``tests/helpers/tolerances.py`` (Cycles'
multi-threaded normals differ by < 1e-5) and the RGB pixels to one code value (PNG bytes differ by
their metadata).
"""

from __future__ import annotations

import json
import os
import random
import signal
import subprocess
import time
from pathlib import Path

import numpy as np
import pytest
from studio_runs import ROOT, dataset_args, render_command, run_render
from tolerances import (
    EXPOSURE_ATOL_EV,
    GEOMETRY_ATOL_M,
    PHOTO_RTOL,
    UNIT_ATOL,
    assert_codes_close,
    assert_maps_close,
)

from frameio import is_finished_frame, read_camera, read_exr, read_json, read_png16, read_rgb

pytestmark = pytest.mark.blender

W, H, SEED = 64, 48, 11


def _args(out: Path, count: int, samples: int = 1) -> list[str]:
    return dataset_args(out, "tabletop", count, SEED, W, H, samples)


def _frames(folder: Path) -> list[str]:
    return sorted(p.name for p in folder.iterdir() if is_finished_frame(p))


def _assert_camera_equal(a: dict, b: dict, name: str) -> None:
    """camera.json of two renders of one frame: equal, except that what the photo pipeline measured
    on the render (metered luminance, the exposure it chose) may differ in the last digits between
    processes, as Cycles' float render does (tolerances.PHOTO_RTOL, EXPOSURE_ATOL_EV); the 8-bit
    rgb.png is held to one code value below."""
    photo_a, photo_b = a.pop("photo", None), b.pop("photo", None)
    assert a == b, name
    assert (photo_a is None) == (photo_b is None), name
    if photo_a is not None:
        assert photo_a.keys() == photo_b.keys(), name
        for key, value in photo_a.items():
            if isinstance(value, float):
                atol = EXPOSURE_ATOL_EV if key.endswith("_ev") else 1e-9
                assert value == pytest.approx(photo_b[key], rel=PHOTO_RTOL, abs=atol), (name, key)
            else:
                assert value == photo_b[key], (name, key)


def _assert_identical(ref: Path, out: Path, names: list[str]) -> None:
    for name in names:
        a, b = ref / name, out / name
        for f in ("spec.json", "scene/scene.xml", "scene/materials.json"):
            assert (a / f).read_bytes() == (b / f).read_bytes(), (name, f)
        _assert_camera_equal(read_json(a / "camera.json"), read_json(b / "camera.json"), name)
        for f, atol in (
            ("z_depth.exr", GEOMETRY_ATOL_M),
            ("ray_distance.exr", GEOMETRY_ATOL_M),
            ("nir_reflectance.exr", UNIT_ATOL),
            ("normal.exr", UNIT_ATOL),
        ):
            assert_maps_close(read_exr(b / f), read_exr(a / f), f"{name}/{f}", atol=atol)
        for f in ("instance.png", "material_id.png"):  # labels (one off is another object): exact
            assert np.array_equal(read_png16(a / f), read_png16(b / f)), (name, f)
        assert_codes_close(read_rgb(b / "rgb.png"), read_rgb(a / "rgb.png"), f"{name}/rgb.png")


def _ok_records(out: Path) -> dict[str, int]:
    counts: dict[str, int] = {}
    for line in (out / "manifest.jsonl").read_text().splitlines():
        rec = json.loads(line)
        if rec["status"] == "ok":
            counts[rec["frame"]] = counts.get(rec["frame"], 0) + 1
    return counts


def _no_leftovers(out: Path) -> None:
    assert not list(out.glob(".*tmp*")), list(out.glob(".*tmp*"))
    assert not list(out.glob(".*.lock")), list(out.glob(".*.lock"))


@pytest.fixture(scope="module")
def reference(tmp_path_factory) -> Path:
    out = tmp_path_factory.mktemp("reliability") / "reference"
    proc = run_render(_args(out, 6))
    assert proc.returncode == 0, proc.stderr
    return out


@pytest.mark.slow
def test_two_renders_on_one_folder_at_once(reference, tmp_path):
    out = tmp_path / "shared"
    env = {**os.environ, "PYTHONUNBUFFERED": "1"}
    procs = [
        subprocess.Popen(
            render_command(_args(out, 6)),
            cwd=ROOT,
            env=env,
            stdout=subprocess.DEVNULL,
            stderr=subprocess.PIPE,
            text=True,
        )
        for _ in range(2)
    ]
    errs = [p.communicate(timeout=300)[1] for p in procs]
    assert [p.returncode for p in procs] == [0, 0], errs
    assert _frames(out) == [f"{i:06d}" for i in range(6)]
    # every frame rendered exactly once between the two processes, and each says what it left
    assert _ok_records(out) == {f"{i:06d}": 1 for i in range(6)}
    pids = {json.loads(line)["pid"] for line in (out / "manifest.jsonl").read_text().splitlines()}
    assert pids == {p.pid for p in procs}, "both processes rendered frames"
    said = "".join(errs)
    assert "left to it" in said or "was finished by another process" in said, said
    _no_leftovers(out)
    _assert_identical(reference, out, _frames(out))


@pytest.mark.slow
def test_sigterm_at_random_moments_then_resume_is_identical(reference, tmp_path):
    out = tmp_path / "stopped"
    rng = random.Random(14)
    env = {**os.environ, "PYTHONUNBUFFERED": "1"}
    for attempt in range(3):  # stop the batch three times at random moments, then let it finish
        proc = subprocess.Popen(
            render_command(_args(out, 6)),
            cwd=ROOT,
            env=env,
            stdout=subprocess.DEVNULL,
            stderr=subprocess.PIPE,
            text=True,
        )
        deadline = time.time() + 120
        while time.time() < deadline and not list(out.glob(".*.tmp-*")) and proc.poll() is None:
            time.sleep(0.005)
        time.sleep(rng.uniform(0.0, 1.0))
        proc.send_signal(signal.SIGTERM)
        _, err = proc.communicate(timeout=60)
        if proc.returncode == -signal.SIGTERM:  # arrived after the batch, while Blender shut down
            assert "done: " in err, (attempt, err)
        else:
            assert proc.returncode in (0, 128 + signal.SIGTERM), (attempt, err)
        _no_leftovers(out)
        for name in _frames(out):  # whatever looks finished is complete
            assert (out / name / "camera.json").is_file() and (out / name / "rgb.png").is_file()
    done = run_render(_args(out, 6))
    assert done.returncode == 0, done.stderr
    assert _frames(out) == [f"{i:06d}" for i in range(6)]
    assert _ok_records(out) == {f"{i:06d}": 1 for i in range(6)}, "nothing rendered twice"
    _no_leftovers(out)
    _assert_identical(reference, out, _frames(out))


def _mount_tmpfs(path: Path, size_k: int) -> bool:
    path.mkdir(parents=True, exist_ok=True)
    r = subprocess.run(
        ["mount", "-t", "tmpfs", "-o", f"size={size_k}k", "tmpfs", str(path)], capture_output=True
    )
    return r.returncode == 0


@pytest.mark.slow
def test_disk_full_during_a_render_keeps_finished_frames(reference, tmp_path):
    sizes = [
        sum(f.stat().st_size for f in (reference / n).rglob("*") if f.is_file()) // 1024 + 40
        for n in ("000000", "000001", "000002")
    ]
    mnt = tmp_path / "small"
    if not _mount_tmpfs(mnt, sizes[0] + sizes[1] + sizes[2] // 2):
        pytest.skip("cannot mount a tmpfs here (needs root); test_frameio_reliability simulates ENOSPC")
    try:
        out = mnt / "data"
        proc = run_render(_args(out, 6))
        assert proc.returncode == 2, proc.stderr
        last = proc.stderr.strip().splitlines()[-1]
        assert "no space left on the device" in last and "intact" in last, last
        assert "Traceback" not in proc.stderr
        finished = _frames(out)
        assert 1 <= len(finished) < 6, finished
        _no_leftovers(out)
        _assert_identical(reference, out, finished)
        # make room: the same command resumes and completes the dataset
        subprocess.run(["mount", "-o", "remount,size=20m", str(mnt)], check=True)
        done = run_render(_args(out, 6))
        assert done.returncode == 0, done.stderr
        assert f"{len(finished)} finished" in done.stderr
        _assert_identical(reference, out, [f"{i:06d}" for i in range(6)])
        # read-only: refused with one line naming the folder, nothing finished touched
        subprocess.run(["mount", "-o", "remount,ro", str(mnt)], check=True)
        ro = run_render(_args(out, 8))
        assert ro.returncode == 2, ro.stderr
        assert "read-only file system" in ro.stderr.strip().splitlines()[-1]
        assert _frames(out) == [f"{i:06d}" for i in range(6)]
    finally:
        subprocess.run(["umount", "-l", str(mnt)], capture_output=True)


def test_spec_replay_applies_size_and_shard_and_refuses_start(reference, tmp_path):
    spec = reference / "000002" / "spec.json"
    out = tmp_path / "replay"
    proc = run_render(
        [
            "--spec",
            str(spec),
            "--out",
            str(out),
            "--width",
            "32",
            "--height",
            "24",
            "--samples",
            "1",
            "--no-denoise",
            "--no-mitsuba",
            "--threads",
            "2",
        ]
    )
    assert proc.returncode == 0, proc.stderr
    cam = read_camera(out / "000002")
    assert (cam.width, cam.height) == (32, 24)
    assert read_exr(out / "000002" / "z_depth.exr").shape == (24, 32)
    skipped = run_render(
        [
            "--spec",
            str(spec),
            "--out",
            str(tmp_path / "other"),
            "--shard",
            "1/2",
            "--no-mitsuba",
            "--samples",
            "1",
        ]
    )
    assert skipped.returncode == 0 and not (tmp_path / "other" / "000002").exists(), skipped.stderr
    refused = run_render(["--spec", str(spec), "--out", str(tmp_path / "o3"), "--start", "5"])
    assert refused.returncode == 2
    assert "--start 5" in refused.stderr.strip().splitlines()[-1]


def test_hand_edited_spec_is_refused_naming_the_key(reference, tmp_path):
    data = json.loads((reference / "000000" / "spec.json").read_text())
    data["objects"][2]["name"] = "../../escape"
    bad = tmp_path / "spec.json"
    bad.write_text(json.dumps(data))
    proc = run_render(["--spec", str(bad), "--out", str(tmp_path / "o")])
    assert proc.returncode == 2
    last = proc.stderr.strip().splitlines()[-1]
    assert str(bad) in last and "spec.objects[2].name" in last and "plain name" in last, last
    assert not (tmp_path / "o" / "000000").exists() and not (tmp_path / "escape.ply").exists()
    assert "Traceback" not in proc.stderr


RENDER_CASES = [
    ("missing-recipe", ["--recipe", "{tmp}/nope.toml", "--count", "1"], ["nope.toml", "not found"]),
    ("bad-recipe-key", ["--recipe", "{bad_recipe}", "--count", "1"], ["bad.toml", "tabletop.objects"]),
    ("spec-not-json", ["--spec", "{bad_json}"], ["bad.json", "spec.json"]),
    ("spec-missing", ["--spec", "{tmp}/nope.json"], ["nope.json", "not found"]),
    (
        "mitsuba-no-export",
        ["--recipe", "{recipe}", "--count", "1", "--renderer", "mitsuba", "--no-mitsuba"],
        ["--no-mitsuba"],
    ),
    (
        "mitsuba-cycles-flags",
        [
            "--recipe",
            "{recipe}",
            "--count",
            "1",
            "--renderer",
            "mitsuba",
            "--no-denoise",
            "--glossy-bounces",
            "2",
        ],
        ["--no-denoise", "--glossy-bounces", "Cycles-only"],
    ),
    (
        "mitsuba-denoiser-flag",
        ["--recipe", "{recipe}", "--count", "1", "--renderer", "mitsuba", "--denoise-quality", "fast"],
        ["--denoise-quality", "Cycles-only"],
    ),
    (
        "mitsuba-sampling-pattern-flag",
        ["--recipe", "{recipe}", "--count", "1", "--renderer", "mitsuba", "--sampling-pattern", "blue_noise"],
        ["--sampling-pattern", "Cycles-only"],
    ),
    (
        "mitsuba-light-tree-flag",
        ["--recipe", "{recipe}", "--count", "1", "--renderer", "mitsuba", "--light-tree", "off"],
        ["--light-tree", "Cycles-only"],
    ),
    (
        "bad-light-tree",
        ["--recipe", "{recipe}", "--count", "1", "--light-tree", "maybe"],
        ["--light-tree", "maybe"],
    ),
    (
        "bad-denoise-quality",
        ["--recipe", "{recipe}", "--count", "1", "--denoise-quality", "slow"],
        ["--denoise-quality", "SLOW"],
    ),
    (
        "bad-sampling-pattern",
        ["--recipe", "{recipe}", "--count", "1", "--sampling-pattern", "sobol"],
        ["--sampling-pattern", "SOBOL"],
    ),
    ("out-is-file", ["--recipe", "{recipe}", "--count", "1", "--out", "{bad_json}"], ["bad.json"]),
]


@pytest.mark.parametrize("argv, culprits", [c[1:] for c in RENDER_CASES], ids=[c[0] for c in RENDER_CASES])
def test_broken_render_input_exits_2_with_one_line(tmp_path, argv, culprits):
    bad = tmp_path / "bad.toml"
    bad.write_text(
        (ROOT / "scenes" / "tabletop.toml").read_text().replace("objects = {int = [4, 14]}", "objects = -3")
    )
    (tmp_path / "bad.json").write_text("{not json")
    place = {
        "tmp": str(tmp_path),
        "bad_recipe": str(bad),
        "bad_json": str(tmp_path / "bad.json"),
        "recipe": str(ROOT / "scenes" / "tabletop.toml"),
    }
    argv = [a.format(**place) for a in argv]
    if "--out" not in argv:
        argv += ["--out", str(tmp_path / "out")]
    proc = run_render(argv, timeout_s=120)
    assert proc.returncode == 2, proc.stderr
    lines = [line for line in proc.stderr.splitlines() if line.strip()]
    assert len(lines) == 1 and "error:" in lines[0], proc.stderr
    for culprit in culprits:
        assert culprit.format(**place) in lines[0], (culprit, lines[0])
    assert not (tmp_path / "out" / "000000").exists()
