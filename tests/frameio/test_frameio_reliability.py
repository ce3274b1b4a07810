"""frameio reliability: frame claims among concurrent processes (O_EXCL locks, stale-lock reclaim),
full or read-only outputs as OutputError with finished files intact, confined output paths, and
hand-edited spec.json files refused with the key named."""

from __future__ import annotations

import errno
import json
import multiprocessing as mp
import os
import subprocess
import sys

import pytest

from frameio import (
    FrameError,
    OutputError,
    UserError,
    atomic_write_text,
    claim,
    claim_frame,
    confined,
    frame_lock_path,
    write_json,
)
from frameio import locks as locks_mod
from frameio.atomic import append_line, probe_writable, run_writes
from scenes.spec import read_spec

pytestmark = pytest.mark.core


# --------------------------------------------------------------------------- claims


def test_a_claim_is_exclusive_and_released(tmp_path):
    first = claim_frame(tmp_path, 7)
    assert first.held and frame_lock_path(tmp_path, 7).is_file()
    second = claim_frame(tmp_path, 7)
    assert not second.held and second.owner.pid == os.getpid()
    assert "pid" in second.owner.describe()
    first.release()
    first.release()  # idempotent
    assert not frame_lock_path(tmp_path, 7).exists()
    with claim_frame(tmp_path, 7) as again:
        assert again.held
    assert not frame_lock_path(tmp_path, 7).exists()


def test_the_stale_lock_of_a_dead_process_is_reclaimed(tmp_path):
    proc = subprocess.run(
        [sys.executable, "-c", "import os; print(os.getpid())"], capture_output=True, text=True
    )
    dead_pid = int(proc.stdout)
    lock = frame_lock_path(tmp_path, 3)
    lock.write_text(json.dumps({"pid": dead_pid, "host": os.uname().nodename, "start_time": 1, "since": 0.0}))
    c = claim_frame(tmp_path, 3)
    assert c.held and c.reclaimed_from is not None and c.reclaimed_from.pid == dead_pid
    assert json.loads(lock.read_text())["pid"] == os.getpid()
    c.release()


def test_a_reused_pid_does_not_keep_a_lock_alive(tmp_path):
    # our own pid with another start time: the process that took the lock is gone, its pid reused
    lock = frame_lock_path(tmp_path, 4)
    me = locks_mod._start_time(os.getpid())
    lock.write_text(
        json.dumps({"pid": os.getpid(), "host": os.uname().nodename, "start_time": me + 1, "since": 0.0})
    )
    assert claim_frame(tmp_path, 4).held


def test_an_unreadable_lock_is_fresh_for_a_while_then_stale(tmp_path):
    lock = frame_lock_path(tmp_path, 5)
    lock.write_text("")  # its writer is between create and write, or died there
    assert not claim_frame(tmp_path, 5).held
    old = lock.stat().st_mtime - locks_mod.UNREADABLE_GRACE_S - 1
    os.utime(lock, (old, old))
    assert claim_frame(tmp_path, 5).held


def test_a_live_lock_on_another_host_is_respected(tmp_path):
    lock = frame_lock_path(tmp_path, 6)
    lock.write_text(json.dumps({"pid": 1, "host": "some-other-node", "start_time": None, "since": 0.0}))
    c = claim_frame(tmp_path, 6)
    assert not c.held and c.owner.host == "some-other-node"


def _race(folder, index, queue, go, done):
    go.wait(10)
    c = claim(frame_lock_path(folder, index))
    queue.put(c.held)
    done.wait(30)  # stay alive: a winner that exited would leave a stale lock, fairly reclaimable


def test_many_processes_racing_for_a_stale_lock_one_wins(tmp_path):
    lock = frame_lock_path(tmp_path, 9)
    lock.write_text(
        json.dumps({"pid": 2**22 + 12345, "host": os.uname().nodename, "start_time": 1, "since": 0.0})
    )
    ctx = mp.get_context("fork")
    q, go, done = ctx.Queue(), ctx.Event(), ctx.Event()
    procs = [ctx.Process(target=_race, args=(tmp_path, 9, q, go, done)) for _ in range(6)]
    for p in procs:
        p.start()
    go.set()
    held = [q.get(timeout=30) for _ in procs]
    done.set()
    for p in procs:
        p.join(30)
    assert sum(held) == 1, held


# --------------------------------------------------------------------------- full / read-only outputs


def test_enospc_mid_write_is_an_output_error_and_the_old_file_stays(tmp_path, monkeypatch):
    target = write_json(tmp_path / "state.json", {"step": 1})
    real_write = os.write

    def full(fd, data):
        raise OSError(errno.ENOSPC, "No space left on device")

    monkeypatch.setattr(os, "write", full)
    with pytest.raises(OutputError, match=r"manifest\.jsonl: cannot append \(no space left"):
        append_line(tmp_path / "manifest.jsonl", "{}")
    monkeypatch.setattr(os, "write", real_write)

    import builtins

    real_open = builtins.open

    class FullFile:
        def __init__(self, f):
            self.f = f

        def write(self, data):
            raise OSError(errno.ENOSPC, "No space left on device")

        def __getattr__(self, k):
            return getattr(self.f, k)

        def __enter__(self):
            return self

        def __exit__(self, *a):
            self.f.close()

    monkeypatch.setattr(
        builtins,
        "open",
        lambda p, m="r", *a, **k: (
            FullFile(real_open(p, m, *a, **k)) if "w" in m else real_open(p, m, *a, **k)
        ),
    )
    with pytest.raises(OutputError, match=r"state\.json: cannot write \(no space left") as info:
        write_json(target, {"step": 2})
    monkeypatch.setattr(builtins, "open", real_open)
    assert isinstance(info.value, UserError) and info.value.errno == errno.ENOSPC
    assert json.loads(target.read_text()) == {"step": 1}
    assert sorted(p.name for p in tmp_path.iterdir()) == ["manifest.jsonl", "state.json"]
    assert (tmp_path / "manifest.jsonl").read_bytes() == b""  # created, but no torn line


def test_a_short_append_counts_as_a_full_disk(tmp_path, monkeypatch):
    monkeypatch.setattr(os, "write", lambda fd, data: len(data) // 2)
    with pytest.raises(OutputError, match="no space left"):
        append_line(tmp_path / "log.jsonl", '{"a": 1}')


def test_an_output_path_through_a_file_is_an_output_error(tmp_path):
    (tmp_path / "run").write_text("not a folder")
    with pytest.raises(OutputError, match=r"run/config\.json: cannot write \(a file is in the way"):
        write_json(tmp_path / "run" / "config.json", {})


def test_other_os_errors_stay_internal(tmp_path, monkeypatch):
    def broken(tmp):
        raise OSError(errno.EIO, "Input/output error")

    from frameio import atomic_write

    with pytest.raises(OSError) as info:
        atomic_write(tmp_path / "x.bin", broken)
    assert not isinstance(info.value, UserError) and info.value.errno == errno.EIO


# --------------------------------------------------------------------------- concurrent writes


def test_concurrent_writes_give_the_same_files_as_sequential_ones(tmp_path):
    import functools

    import numpy as np

    from frameio import write_exr, write_png

    rng = np.random.default_rng(0)
    maps = {f"m{i}": rng.random((48, 64, 3)).astype(np.float32) for i in range(5)}
    ids = rng.integers(0, 65535, (48, 64)).astype(np.uint16)
    for folder, workers in (("seq", 1), ("par", 2)):
        out = tmp_path / folder
        run_writes(
            [functools.partial(write_exr, out / f"{k}.exr", v) for k, v in maps.items()]
            + [functools.partial(write_png, out / "ids.png", ids)],
            workers=workers,
        )
    names = sorted(p.name for p in (tmp_path / "seq").iterdir())
    assert names == ["ids.png", *(f"m{i}.exr" for i in range(5))]
    assert names == sorted(p.name for p in (tmp_path / "par").iterdir())
    for name in names:
        assert (tmp_path / "seq" / name).read_bytes() == (tmp_path / "par" / name).read_bytes(), name


def test_write_fields_writes_each_field_as_its_own_writer_does(tmp_path):
    import numpy as np

    from frameio import FIELDS, write_exr, write_fields, write_mask, write_png16

    rng = np.random.default_rng(1)
    hit = rng.random((6, 8)) > 0.3
    maps = {
        "z_depth": np.where(hit, rng.random((6, 8)) + 1.0, 0.0).astype(np.float32),
        "normal": rng.random((6, 8, 3)).astype(np.float32),
        "instance": rng.integers(0, 65535, (6, 8)).astype(np.uint16),
        "mask": np.where(hit, 255, 0).astype(np.uint8),  # 0/255 as the studio keeps it, or bool
    }
    write_fields(tmp_path / "frame", maps)
    write_exr(tmp_path / "z.exr", maps["z_depth"])
    write_exr(tmp_path / "n.exr", maps["normal"])
    write_png16(tmp_path / "i.png", maps["instance"])
    write_mask(tmp_path / "m.png", hit)
    for field, single in (
        ("z_depth", "z.exr"),
        ("normal", "n.exr"),
        ("instance", "i.png"),
        ("mask", "m.png"),
    ):
        assert (tmp_path / "frame" / FIELDS[field][0]).read_bytes() == (tmp_path / single).read_bytes(), field
    with pytest.raises(ValueError, match=r"unknown frame field\(s\) 'depth'"):
        write_fields(tmp_path / "other", {"z_depth": maps["z_depth"], "depth": maps["z_depth"]})
    assert not (tmp_path / "other").exists()  # refused before anything was written


def test_a_failing_write_is_raised_after_every_other_write_ended(tmp_path):
    import threading
    import time

    ended = []

    def slow(name):
        time.sleep(0.3)
        atomic_write_text(tmp_path / name, name)
        ended.append(name)

    def broken():
        raise ValueError(f"{tmp_path / 'bad.exr'}: refusing to write NaN/inf")

    with pytest.raises(ValueError, match=r"bad\.exr: refusing"):
        run_writes([broken, lambda: slow("a.txt"), lambda: slow("b.txt")], workers=2)
    # no writer outlives the call: both slow files are complete, no thread is left, no temp file
    assert sorted(ended) == ["a.txt", "b.txt"]
    assert sorted(p.name for p in tmp_path.iterdir()) == ["a.txt", "b.txt"]
    assert not [t for t in threading.enumerate() if t.name.startswith("frameio-write")]


def test_interrupts_while_waiting_still_wait_for_the_writers(tmp_path):
    """Three KeyboardInterrupts (0.2, 0.3, 0.4 s) while two 0.6 s writers run: both files are complete
    when the first interrupt comes out, and no writer thread is left. (A second interrupt landing
    in a thread join would, on Python 3.11, mark a running writer as ended: bpo-45274.)"""
    import signal
    import threading
    import time

    ended, fired = [], []

    def slow(name):
        time.sleep(0.6)
        atomic_write_text(tmp_path / name, name)
        ended.append(name)

    def interrupt(signum, frame):
        if len(fired) < 3:
            fired.append(signum)
            raise KeyboardInterrupt

    old = signal.signal(signal.SIGALRM, interrupt)
    try:
        signal.setitimer(signal.ITIMER_REAL, 0.2, 0.1)  # arrive while the main thread waits for the writers
        with pytest.raises(KeyboardInterrupt):
            run_writes([lambda: slow("a.txt"), lambda: slow("b.txt")], workers=2)
    finally:
        signal.setitimer(signal.ITIMER_REAL, 0)
        signal.signal(signal.SIGALRM, old)
    assert len(fired) == 3
    assert sorted(ended) == ["a.txt", "b.txt"]
    assert sorted(p.read_text() for p in tmp_path.iterdir()) == ["a.txt", "b.txt"]
    assert not [t for t in threading.enumerate() if t.name.startswith("frameio-write")]


@pytest.fixture
def small_tmpfs(mount_tmpfs):
    return mount_tmpfs(64)


def test_a_real_full_tmpfs_and_a_read_only_one(small_tmpfs):
    keep = atomic_write_text(small_tmpfs / "keep.txt", "finished\n")
    with pytest.raises(OutputError, match=r"big\.bin: cannot write \(no space left on the device\)"):
        atomic_write_text(small_tmpfs / "big.bin", "x" * 200_000)
    with pytest.raises(OutputError, match="no space left"):
        probe_writable(small_tmpfs, 200_000)
    assert keep.read_text() == "finished\n"
    assert sorted(p.name for p in small_tmpfs.iterdir()) == ["keep.txt"]
    subprocess.run(["mount", "-o", "remount,ro", str(small_tmpfs)], check=True)
    with pytest.raises(OutputError, match=r"read-only file system"):
        atomic_write_text(small_tmpfs / "more.txt", "x")
    with pytest.raises(OutputError, match=r"read-only file system"):
        claim_frame(small_tmpfs, 0)
    assert keep.read_text() == "finished\n"


# --------------------------------------------------------------------------- confinement


@pytest.mark.parametrize("name", ["../x.ply", "a/../../x.ply", "/etc/passwd", "..", "sub/../../../y"])
def test_confined_refuses_paths_out_of_the_folder(tmp_path, name):
    with pytest.raises(FrameError, match="outside the output folder"):
        confined(tmp_path / "scene", name, "object name")


def test_confined_follows_symlinks(tmp_path):
    (tmp_path / "scene").mkdir()
    (tmp_path / "scene" / "link").symlink_to(tmp_path.parent)
    with pytest.raises(FrameError, match="object name 'link/x.ply'"):
        confined(tmp_path / "scene", "link/x.ply", "object name")
    assert confined(tmp_path / "scene", "o0001_floor.ply") == tmp_path / "scene" / "o0001_floor.ply"
    # a plain file name is taken without resolving it, unless it is a link: then it is followed
    (tmp_path / "scene" / "o0002_wall.ply").symlink_to(tmp_path.parent / "elsewhere.ply")
    with pytest.raises(FrameError, match="object name 'o0002_wall.ply'"):
        confined(tmp_path / "scene", "o0002_wall.ply", "object name")


def test_preset_names_cannot_be_paths():
    from sensors.preset import PresetError, get_preset

    p = get_preset("vl53l5cx_8x8")
    for name in ("../../evil", "a/b", ".hidden", ""):
        with pytest.raises(PresetError, match="name"):
            p.replace_fields({"name": name})


# --------------------------------------------------------------------------- hand-edited spec.json


@pytest.fixture(scope="module")
def spec_dict():
    from studio_runs import ROOT

    from scenes.recipe import load_recipe
    from scenes.sample import sample
    from scenes.spec import spec_to_json

    return json.loads(spec_to_json(sample(load_recipe(ROOT / "scenes" / "tabletop.toml"), 0, 0)))


def _edit(d, path, value):
    node = d
    for k in path[:-1]:
        node = node[k]
    if value is _DELETE:
        del node[path[-1]]
    else:
        node[path[-1]] = value


_DELETE = object()
SPEC_CASES = [
    (("camera", "width"), 4, "spec.camera.width: expected a value in [8, 8192], got 4"),
    (("camera", "width"), "64", "spec.camera.width: expected an integer"),
    (("camera", "hfov_deg"), float("nan"), "spec.camera.hfov_deg: expected a finite number"),
    (("camera", "clip_end_m"), 0.001, "spec.camera.clip_end_m: expected more than clip_start_m"),
    (("camera", "world_from_camera", 3), [0, 0, 1, 1], "spec.camera.world_from_camera[3]"),
    (("camera", "world_from_camera", 0, 0), 2.0, "a rigid transform"),
    (("camera", "height"), _DELETE, "missing key 'height'"),
    (("camera", "zoom"), 2, "unknown key(s) ['zoom']"),
    (("materials", 0, "roughness"), 1.5, "spec.materials[0].roughness: expected a value in [0, 1]"),
    (("materials", 1, "base_color"), [0.5, 0.5], "spec.materials[1].base_color: expected a list of 3"),
    (("materials", 0, "material_id"), 5, "spec.materials[0].material_id: expected 1"),
    (("objects", 1, "shape"), "teapot", "spec.objects[1].shape: expected one of box"),
    (("objects", 1, "material_id"), 999, "spec.objects[1].material_id: expected a material id in 1.."),
    (("objects", 2, "size_m"), [0.1, -1, 0.1], "spec.objects[2].size_m"),
    (("objects", 2, "name"), "../../escape", "spec.objects[2].name: expected a plain name"),
    (("objects", 3, "name"), "o0001_floor", "spec.objects[3].name: expected a name not used"),
    (("objects", 0, "subdivision"), 9, "spec.objects[0].subdivision: expected a value in [0, 3]"),
    (("lights", 0, "kind"), "laser", "spec.lights[0].kind: expected one of sun"),
    (("lights",), {"a": 1}, "spec.lights: expected a list"),
    (("index",), -1, "spec.index: expected a value in [0, 999999]"),
    (("spec_version",), 99, "spec.spec_version: expected 1"),
]


@pytest.mark.parametrize(
    "path, value, message", SPEC_CASES, ids=[".".join(map(str, c[0])) for c in SPEC_CASES]
)
def test_hand_edited_spec_json_names_the_key(tmp_path, spec_dict, path, value, message):
    d = json.loads(json.dumps(spec_dict))
    _edit(d, path, value)
    f = tmp_path / "spec.json"
    f.write_text(json.dumps(d))
    with pytest.raises(FrameError) as info:
        read_spec(f)
    assert str(f) in str(info.value) and message in str(info.value), str(info.value)


def test_an_unedited_spec_reads_back(tmp_path, spec_dict):
    f = tmp_path / "spec.json"
    f.write_text(json.dumps(spec_dict))
    assert read_spec(f).to_dict()["index"] == 0


# --------------------------------------------------------------------------- pack: stop and resume


def _frames_for_pack(root, n):
    import numpy as np

    from frameio import write_camera, write_exr, write_mask, write_rgb

    rng = np.random.default_rng(0)
    for i in range(n):
        f = root / f"{i:06d}"
        z = rng.uniform(1, 4, (96, 128)).astype(np.float32)
        write_rgb(f / "rgb.png", rng.integers(0, 255, (96, 128, 3), dtype=np.uint8))
        write_exr(f / "z_depth.exr", z)
        write_mask(f / "mask.png", z > 0)
        write_camera(
            f,
            {
                "K": [[100, 0, 63.5], [0, 100, 47.5], [0, 0, 1]],
                "width": 128,
                "height": 96,
                "world_from_camera": np.eye(4).tolist(),
            },
        )
    return root


@pytest.mark.parametrize("sig", ["SIGTERM", "SIGKILL"])
def test_pack_stopped_at_a_random_moment_resumes_to_identical_shards(tmp_path, sig):
    import random
    import signal
    import time

    from studio_runs import ROOT

    from frameio import pack, read_index

    data = _frames_for_pack(tmp_path / "rooms", 24)
    reference = pack([data], tmp_path / "ref", shard_size=1)
    out = tmp_path / "shards"
    cmd = [sys.executable, "-m", "dtof.cli", "pack", str(data), "--out", str(out), "--shard-size", "1"]
    env = {**os.environ, "PYTHONPATH": str(ROOT)}
    proc = subprocess.Popen(cmd, cwd=ROOT, env=env, stdout=subprocess.PIPE, stderr=subprocess.PIPE)
    deadline = time.time() + 60
    while time.time() < deadline and not (out / "index.json").is_file():
        time.sleep(0.002)
    time.sleep(random.Random(sig).uniform(0, 0.05))
    proc.send_signal(getattr(signal, sig))
    proc.communicate(timeout=60)
    assert proc.returncode != 0 or len(read_index(out)["shards"]) == 24
    done = subprocess.run(cmd, cwd=ROOT, env=env, capture_output=True, text=True, timeout=120)
    assert done.returncode == 0, done.stderr
    assert read_index(out)["shards"] == reference["shards"]  # same files, same SHA-256: identical
    assert sorted(p.name for p in out.iterdir()) == sorted(p.name for p in (tmp_path / "ref").iterdir())


def test_a_creator_killed_between_write_and_link_leaves_nothing_behind(tmp_path):
    proc = subprocess.run(
        [sys.executable, "-c", "import os; print(os.getpid())"], capture_output=True, text=True
    )
    lock = frame_lock_path(tmp_path, 2)
    orphan = lock.with_name(f"{lock.name}.tmp-{int(proc.stdout)}")
    orphan.write_text("{}")
    with claim_frame(tmp_path, 2) as c:
        assert c.held and not orphan.exists()
    assert list(tmp_path.iterdir()) == []


# ----------------------------------------------------------------------------- frame-folder commit


def _camera(folder):
    import numpy as np

    from frameio import Camera, write_camera

    write_camera(folder, Camera(K=np.eye(3), width=1, height=1, world_from_camera=np.eye(4)))


def test_a_committed_frame_appears_whole_and_stale_temp_folders_go(tmp_path):
    from frameio import commit_frame_dir, is_finished_frame, list_frames

    stale = tmp_path / ".000003.tmp-999999"  # a killed writer's half frame
    stale.mkdir()
    (stale / "rgb.png").write_bytes(b"half")
    with commit_frame_dir(tmp_path, 3) as tmp:
        assert tmp.parent == tmp_path and tmp.name.startswith(".000003.tmp-")
        assert not stale.exists() and not (tmp_path / "000003").exists()
        _camera(tmp)
        assert list_frames(tmp_path, allow_empty=True) == []  # nothing under a frame name yet
    assert is_finished_frame(tmp_path / "000003")
    assert sorted(p.name for p in tmp_path.iterdir()) == ["000003"]


@pytest.mark.parametrize("exc", [ValueError("bad spec"), KeyboardInterrupt()])
def test_a_failed_frame_leaves_no_folder_and_the_finished_one_untouched(tmp_path, exc):
    from frameio import commit_frame_dir

    with commit_frame_dir(tmp_path, 1) as tmp:
        (tmp / "value.txt").write_text("old")
        _camera(tmp)
    with pytest.raises(type(exc)):
        with commit_frame_dir(tmp_path, 1, if_finished="replace") as tmp:
            (tmp / "value.txt").write_text("new")
            raise exc
    assert sorted(p.name for p in tmp_path.iterdir()) == ["000001"]
    assert (tmp_path / "000001" / "value.txt").read_text() == "old"


def test_a_frame_already_finished_is_kept_replaced_or_refused(tmp_path):
    from frameio import commit_frame_dir

    def write(value, mode):
        with commit_frame_dir(tmp_path, 0, if_finished=mode) as tmp:
            (tmp / "value.txt").write_text(value)
            _camera(tmp)

    write("first", "error")
    write("second", "keep")
    assert (tmp_path / "000000" / "value.txt").read_text() == "first"
    with pytest.raises(FrameError, match=r"000000: a finished frame folder is already there"):
        write("third", "error")
    assert (tmp_path / "000000" / "value.txt").read_text() == "first"
    write("fourth", "replace")
    assert (tmp_path / "000000" / "value.txt").read_text() == "fourth"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["000000"]


def test_a_frame_folder_that_cannot_be_created_is_an_output_error(tmp_path, monkeypatch):
    import pathlib

    from frameio import commit_frame_dir

    def read_only(self, *args, **kwargs):
        raise OSError(errno.EROFS, os.strerror(errno.EROFS), str(self))

    monkeypatch.setattr(pathlib.Path, "mkdir", read_only)
    with pytest.raises(OutputError, match=r"\.000000\.tmp-\d+: cannot create the frame folder \(read-only"):
        with commit_frame_dir(tmp_path, 0):
            pass


@pytest.mark.parametrize("mode", ["error", "replace"])
def test_a_signal_at_the_rename_lands_after_the_frame_is_recorded(tmp_path, monkeypatch, mode):
    """Ctrl-C right after the rename (the window where a killed import once left a finished frame
    without its manifest line): the commit callback still runs, then the interrupt goes on."""
    from interrupts import sigint_after_rename

    from frameio import commit_frame_dir, is_finished_frame

    if mode == "replace":
        with commit_frame_dir(tmp_path, 0) as tmp:
            _camera(tmp)
    recorded = []
    with sigint_after_rename(monkeypatch), pytest.raises(KeyboardInterrupt):
        with commit_frame_dir(tmp_path, 0, if_finished=mode, on_commit=lambda: recorded.append(0)) as tmp:
            _camera(tmp)
    assert recorded == [0] and is_finished_frame(tmp_path / "000000")
    assert sorted(p.name for p in tmp_path.iterdir()) == ["000000"]
