"""`dtof import` stopped by SIGTERM at a random moment: the frame in flight is discarded, the
finished ones are recorded, and a rerun completes the dataset with every frame imported once and
identical to an uninterrupted import."""

from __future__ import annotations

import json
import os
import random
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from frameio import list_frames, load_frame, read_json

pytestmark = pytest.mark.core

ROOT = Path(__file__).resolve().parents[2]
N = 40


@pytest.mark.slow
@pytest.mark.parametrize("seed", [0, 1])
def test_sigterm_during_import_then_rerun_is_identical(tmp_path, seed):
    from test_importers import _kitti

    from datasets import import_dataset

    _kitti(tmp_path / "src", n=N)
    ref = tmp_path / "ref"
    import_dataset("kitti_dc", tmp_path / "src", ref, progress=False)
    out = tmp_path / "out"
    cmd = [sys.executable, "-m", "dtof.cli", "import", "kitti_dc", str(tmp_path / "src"), "--out", str(out)]
    env = {**os.environ, "PYTHONPATH": str(ROOT)}
    proc = subprocess.Popen(cmd, cwd=ROOT, env=env, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    deadline = time.time() + 60
    while time.time() < deadline and not (out / "000000").is_dir() and proc.poll() is None:
        time.sleep(0.002)
    time.sleep(random.Random(seed).uniform(0, 0.2))
    proc.send_signal(signal.SIGTERM)
    _, err = proc.communicate(timeout=60)
    if proc.returncode != 0:
        assert proc.returncode == 128 + signal.SIGTERM, err
        last = err.strip().splitlines()[-1]
        assert last.startswith("dtof import: interrupted by signal 15") and "Traceback" not in err, err
    assert not list(out.glob(".*tmp*"))
    finished = [f.name for f in list_frames(out, allow_empty=True)]
    recorded = (
        [json.loads(x)["frame"] for x in (out / "manifest.jsonl").read_text().splitlines()]
        if (out / "manifest.jsonl").is_file()
        else []
    )
    assert sorted(recorded) == finished  # every finished frame is in the manifest, nothing else
    done = subprocess.run(cmd, cwd=ROOT, env=env, capture_output=True, text=True, timeout=120)
    assert done.returncode == 0, done.stderr
    lines = [json.loads(x) for x in (out / "manifest.jsonl").read_text().splitlines()]
    assert sorted(r["frame"] for r in lines) == [f"{i:06d}" for i in range(N)]  # each once
    for fa, fb in zip(list_frames(ref), list_frames(out), strict=True):
        assert np.array_equal(load_frame(fa, ("z_depth",)).z_depth, load_frame(fb, ("z_depth",)).z_depth)
        assert read_json(fa / "spec.json") == read_json(fb / "spec.json")


def test_an_interrupt_just_after_a_frame_is_renamed_leaves_it_recorded(tmp_path, monkeypatch):
    """The window the SIGTERM test above once hit by chance (CI, seed 1): the frame folder renamed
    into place, its manifest line not yet written. Hit here on purpose, at the third frame."""
    from interrupts import sigint_after_rename
    from test_importers import _kitti

    from datasets import import_dataset

    _kitti(tmp_path / "src", n=6)
    out = tmp_path / "out"
    with sigint_after_rename(monkeypatch, nth=3), pytest.raises(KeyboardInterrupt):
        import_dataset("kitti_dc", tmp_path / "src", out, progress=False)
    finished = [f.name for f in list_frames(out)]
    recorded = [json.loads(x)["frame"] for x in (out / "manifest.jsonl").read_text().splitlines()]
    assert finished == recorded == ["000000", "000001", "000002"]
