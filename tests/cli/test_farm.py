"""Execution engines (farm/): a local process pool and Ray, with retries of lost and failed tasks.

The fast tests run the stand-in worker ``tests/helpers/farm_fake_worker.py`` (frames without
Blender; the worker processes find it through ``PYTHONPATH``); the Blender test
renders a tiny batch on a 2-CPU local Ray cluster, kills a worker mid-task and compares the result
with a single-process render of the same seeds.
"""

from __future__ import annotations

import argparse
import json
import os
import signal
import threading
import time
from pathlib import Path

import numpy as np
import pytest
from farm_fake_worker import frame_value
from tolerances import assert_maps_close

from farm import EngineError, render_job, run_job
from farm.engine import task_size
from frameio import list_frames, read_exr, read_json, read_manifest

HELPERS = Path(__file__).resolve().parents[1] / "helpers"


@pytest.fixture(autouse=True)
def _workers_find_the_fake(monkeypatch):
    """Worker processes inherit the environment: put the stand-in worker's folder on their path."""
    monkeypatch.setenv(
        "PYTHONPATH", os.pathsep.join(p for p in (str(HELPERS), os.environ.get("PYTHONPATH")) if p)
    )


def _fake_args(out: Path, count: int = 6, **kw) -> dict:
    return dict(
        out=str(out), recipe="fake", count=count, start=0, shard=[0, 1], seed=3, spec=None, frames=None, **kw
    )


def _fake_job(args: dict):
    i, n = args["shard"]
    indices = [k for k in range(args["count"]) if k % n == i]
    return render_job(args, indices, module="farm_fake_worker")


def _check_fake(out: Path, indices) -> None:
    frames = list_frames(out)
    assert [int(f.name) for f in frames] == list(indices)
    for f in frames:
        assert read_json(f / "value.json") == frame_value(3, int(f.name))
    assert not list(out.glob(".*.tmp-*")), "a temporary frame folder was left behind"


@pytest.mark.core
def test_task_size():
    assert task_size(1000, 4) == 16 and task_size(10, 2) == 2 and task_size(1, 8) == 1


@pytest.mark.core
def test_local_engine_retries_a_crashed_worker_and_records_a_failed_frame(tmp_path):
    out = tmp_path / "fake"
    job = _fake_job(_fake_args(out, crash_once=[2], fail=[4]))
    counts = run_job(job, engine="local", workers=2, retries=1, frames_per_task=2, progress=False)
    assert counts["ok"] == 5 and counts["failed"] == 1 and counts["retried"] >= 2
    _check_fake(out, [0, 1, 2, 3, 5])
    last = read_manifest(out)
    assert last["000004"]["status"] == "failed" and last["000004"]["attempts"] == 2
    assert "gave up after 2 attempt(s)" in last["000004"]["error"]
    assert all(last[f"{i:06d}"]["status"] == "ok" for i in (0, 1, 2, 3, 5))
    # a rerun finds everything but the failed frame finished and retries only that one
    job = _fake_job(_fake_args(out))
    assert job.frames == [4] and job.skipped == 5
    assert run_job(job, engine="local", workers=2, progress=False)["ok"] == 1
    _check_fake(out, range(6))


@pytest.mark.core
def test_local_engine_honours_the_shard_of_the_command(tmp_path):
    out = tmp_path / "fake"
    args = _fake_args(out, count=10) | {"shard": [1, 3]}
    counts = run_job(_fake_job(args), workers=2, frames_per_task=2, progress=False)
    assert counts["ok"] == 3
    _check_fake(out, [1, 4, 7])


@pytest.mark.core
def test_bad_engine_settings_are_one_line_errors(tmp_path):
    job = _fake_job(_fake_args(tmp_path / "x", count=1))
    with pytest.raises(EngineError, match="--engine 'slurm'"):
        run_job(job, engine="slurm", progress=False)
    with pytest.raises(EngineError, match="--workers 0"):
        run_job(job, engine="local", workers=0, progress=False)
    with pytest.raises(EngineError, match="--address is only for --engine ray"):
        run_job(job, engine="local", address="127.0.0.1:6379", progress=False)


@pytest.mark.core
def test_ray_unreachable_address_suggests_the_local_engine(tmp_path):
    pytest.importorskip("ray")
    job = _fake_job(_fake_args(tmp_path / "x", count=1))
    with pytest.raises(EngineError, match=r"cannot reach the Ray cluster at '127\.0\.0\.1:9'.*engine local"):
        run_job(job, engine="ray", address="127.0.0.1:9", progress=False)
    with pytest.raises(EngineError, match=r"--address 'nowhere': expected HOST:PORT"):
        run_job(job, engine="ray", address="nowhere", progress=False)


@pytest.mark.core
def test_ray_missing_gives_a_clear_error(tmp_path, monkeypatch):
    import builtins

    real_import = builtins.__import__

    def no_ray(name, *a, **kw):
        if name == "ray" or name.startswith("ray."):
            raise ImportError("No module named 'ray'")
        return real_import(name, *a, **kw)

    monkeypatch.setattr(builtins, "__import__", no_ray)
    job = _fake_job(_fake_args(tmp_path / "x", count=1))
    with pytest.raises(EngineError, match=r"Ray is not installed .*use --engine local"):
        run_job(job, engine="ray", progress=False)


# --------------------------------------------------------------------------- Blender on Ray


def _children_running(module_arg: str, out: Path) -> list[tuple[int, int]]:
    """(pid, parent pid) of farm workers for ``out`` (from /proc)."""
    found = []
    for d in Path("/proc").iterdir():
        if not d.name.isdigit():
            continue
        try:
            cmd = (d / "cmdline").read_bytes().split(b"\0")
            stat = (d / "stat").read_text()
        except OSError:
            continue
        if b"farm.worker" in cmd and module_arg.encode() in cmd and str(out).encode() in b" ".join(cmd):
            found.append((int(d.name), int(stat.rsplit(")", 1)[1].split()[1])))
    return found


def _kill_first_worker_mid_task(out: Path, killed: list, deadline_s: float = 240.0) -> None:
    t0 = time.time()
    while time.time() - t0 < deadline_s:
        running = _children_running("studio.options", out)
        # mid-task: the worker has started a frame (its temporary folder exists)
        if running and list(out.glob(".*.tmp-*")):
            pid, ppid = running[0]
            os.kill(ppid, signal.SIGKILL)  # the Ray worker process that runs the task
            killed.append((pid, ppid))
            return
        time.sleep(0.2)


@pytest.mark.blender
@pytest.mark.slow
def test_ray_render_survives_a_killed_worker_and_matches_a_local_run(tmp_path_factory):
    pytest.importorskip("ray")
    from studio_runs import dataset_args, ensure_dataset

    from dtof import render as cli

    base = tmp_path_factory.getbasetemp()
    count, seed = 4, 5
    local = ensure_dataset(base / "farm_local", "tabletop", count, seed, 64, 48, 1)
    out = base / "farm_ray"
    parser = argparse.ArgumentParser()
    cli.add_arguments(parser)
    args = vars(parser.parse_args(dataset_args(out, "tabletop", count, seed, 64, 48, 1)))
    args["threads"] = 1
    killed: list = []
    killer = threading.Thread(target=_kill_first_worker_mid_task, args=(out, killed), daemon=True)
    killer.start()
    counts = run_job(
        render_job(args, list(range(count)), engine="ray"),
        engine="ray",
        workers=2,
        retries=2,
        frames_per_task=2,
        progress=False,
    )
    killer.join(timeout=5)
    assert killed, "no worker was caught mid-task to kill"
    assert counts["ok"] == count and counts["failed"] == 0 and counts["retried"] >= 1
    names = sorted(p.name for p in out.iterdir() if p.is_dir())
    assert names == [f"{i:06d}" for i in range(count)], names  # every frame once, no temp folder
    records = [json.loads(line) for line in (out / "manifest.jsonl").read_text().splitlines()]
    oks = sorted(r["frame"] for r in records if r["status"] == "ok")
    assert oks == [f"{i:06d}" for i in range(count)], oks  # no orphan wrote a frame twice
    assert (
        not Path(f"/proc/{killed[0][0]}").exists()
        or b"farm.worker" not in Path(f"/proc/{killed[0][0]}/cmdline").read_bytes()
    ), "the killed worker's render process lives on"
    last = read_manifest(out)
    assert all(last[f"{i:06d}"]["status"] == "ok" for i in range(count))
    for i in range(count):  # other processes and --threads 1 (local: 2): depth to the tolerance
        a, b = local / f"{i:06d}", out / f"{i:06d}"
        assert (a / "spec.json").read_bytes() == (b / "spec.json").read_bytes()
        assert_maps_close(read_exr(b / "z_depth.exr"), read_exr(a / "z_depth.exr"), f"{i:06d} z_depth")


def _dtof(*args: str, timeout: float = 300):
    import subprocess
    import sys

    root = Path(__file__).resolve().parents[2]
    env = {**os.environ, "PYTHONPATH": f"{root}{os.pathsep}{os.environ.get('PYTHONPATH', '')}"}
    return subprocess.run(
        [sys.executable, "-m", "dtof.cli", *args],
        cwd=root,
        env=env,
        capture_output=True,
        text=True,
        timeout=timeout,
    )


@pytest.mark.core
def test_cli_unreachable_ray_address_exits_2_with_one_line(tmp_path):
    proc = _dtof(
        "render",
        "--recipe",
        "scenes/tabletop.toml",
        "--count",
        "1",
        "--out",
        str(tmp_path / "x"),
        "--engine",
        "ray",
        "--address",
        "127.0.0.1:9",
    )
    assert proc.returncode == 2, proc.stderr
    line = proc.stderr.strip().splitlines()[-1]
    assert line.startswith("dtof render: error: --engine ray: cannot reach") and "--engine local" in line


@pytest.mark.blender
@pytest.mark.slow
def test_cli_render_with_two_local_workers_matches_one_process(tmp_path_factory):
    from studio_runs import dataset_args, ensure_dataset

    base = tmp_path_factory.getbasetemp()
    local = ensure_dataset(base / "farm_local", "tabletop", 4, 5, 64, 48, 1)
    out = base / "farm_cli_workers"
    args = dataset_args(out, "tabletop", 4, 5, 64, 48, 1)
    proc = _dtof("render", *args, "--frames", "1:4", "--workers", "2")
    assert proc.returncode == 0, proc.stderr[-3000:]
    assert "3 ok, 0 failed" in proc.stderr
    assert sorted(p.name for p in out.iterdir() if p.is_dir()) == ["000001", "000002", "000003"]
    for i in (1, 2, 3):  # rendered by other processes: depth to the tolerance, not bit for bit
        a, b = local / f"{i:06d}", out / f"{i:06d}"
        assert (a / "spec.json").read_bytes() == (b / "spec.json").read_bytes()
        assert_maps_close(read_exr(b / "z_depth.exr"), read_exr(a / "z_depth.exr"), f"{i:06d} z_depth")


@pytest.mark.mitsuba
@pytest.mark.slow
def test_cli_simulate_on_two_workers_matches_one_process_and_writes_its_manifest(tmp_path):
    import shutil

    from sensors_mitsuba_fixtures import make_frame

    from frameio import read_measurement, sensor_path

    one = make_frame(tmp_path / "one").parent
    shutil.copytree(one / "000000", one / "000001")
    two = tmp_path / "two"
    shutil.copytree(one, two)
    flags = [
        "--sensor",
        "vl53l5cx_4x4",
        "--mode",
        "ray",
        "--subpixels",
        "2",
        "--ambient-w-m2",
        "0.1",
        "--seed",
        "4",
    ]
    a = _dtof("simulate", str(one), *flags)
    b = _dtof("simulate", str(two), *flags, "--workers", "2", "--frames", "0:2")
    assert a.returncode == 0 and b.returncode == 0, (a.stderr[-2000:], b.stderr[-2000:])
    assert "2 ok, 0 failed" in b.stderr
    for i in (0, 1):
        x = read_measurement(sensor_path(one / f"{i:06d}", "vl53l5cx_4x4"))
        y = read_measurement(sensor_path(two / f"{i:06d}", "vl53l5cx_4x4"))
        # exact by construction: --mode ray is per-ray Dr.Jit kernels (no sum across threads) of one
        # build on this machine, then numpy binning and draws from the seeded Generator in each
        # process; a tolerance would not help (a rate that moved changes the draws, not one count)
        assert np.array_equal(x["depth"], y["depth"]) and np.array_equal(x["histogram"], y["histogram"])
    last = read_manifest(two, stage="simulate-vl53l5cx_4x4")
    assert sorted(last) == ["000000", "000001"] and all(r["status"] == "ok" for r in last.values())
    assert not (one / "manifest-simulate-vl53l5cx_4x4.jsonl").exists()  # one process: as before


@pytest.mark.core
def test_farm_imports_no_backend():
    import subprocess
    import sys

    code = (
        "import sys, farm, farm.engine, farm.jobs, farm.worker\n"
        "heavy = {'bpy', 'torch', 'mitsuba', 'drjit', 'cv2', 'ray'} & set(sys.modules)\n"
        "assert not heavy, heavy\n"
    )
    root = Path(__file__).resolve().parents[2]
    proc = subprocess.run(
        [sys.executable, "-c", code],
        cwd=root,
        capture_output=True,
        text=True,
        env={**os.environ, "PYTHONPATH": str(root)},
    )
    assert proc.returncode == 0, proc.stderr


@pytest.mark.core
def test_workers_share_the_cores_instead_of_each_taking_all(tmp_path, monkeypatch):
    """--workers N on C cores: each worker gets C // N threads (its --threads and the OpenMP/BLAS
    pools), so that together they run C threads; an explicit --threads is kept."""
    from farm.engine import THREAD_ENV, worker_threads

    for name in THREAD_ENV:
        monkeypatch.delenv(name, raising=False)
    monkeypatch.setattr(os, "cpu_count", lambda: 6)
    assert [worker_threads(n) for n in (1, 2, 3, 4, 6, 12)] == [6, 3, 2, 1, 1, 1]
    out = tmp_path / "shared"
    counts = run_job(_fake_job(_fake_args(out, count=4)), workers=2, progress=False)
    assert counts["ok"] == 4 and counts["workers"] == 2 and counts["threads_per_worker"] == 3
    seen = [read_json(f / "threads.json") for f in list_frames(out)]
    assert seen == [{"threads": 3, "omp": "3"}] * 4  # 2 workers x 3 threads = the 6 cores
    out = tmp_path / "explicit"
    run_job(_fake_job(_fake_args(out, count=2, threads=5)), workers=2, progress=False)
    assert [read_json(f / "threads.json")["threads"] for f in list_frames(out)] == [5, 5]
    monkeypatch.setenv("OMP_NUM_THREADS", "1")  # the user's own setting is kept
    out = tmp_path / "user_env"
    run_job(_fake_job(_fake_args(out, count=2)), workers=2, progress=False)
    assert [read_json(f / "threads.json")["omp"] for f in list_frames(out)] == ["1", "1"]
