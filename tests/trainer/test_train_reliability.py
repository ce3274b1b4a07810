"""Training reliability: SIGTERM / SIGINT to `dtof train` at random moments writes a final checkpoint and
exits 0, and the resumed run reproduces the uninterrupted loss curve; a full or read-only run folder
keeps the previous checkpoint; the graceful-stop handler itself."""

from __future__ import annotations

import errno
import os
import random
import re
import signal
import subprocess
import sys
import threading
import time
from pathlib import Path

import numpy as np
import pytest

pytestmark = pytest.mark.trainer

import torch  # noqa: E402

from frameio import OutputError  # noqa: E402
from trainer.checkpoint import load_checkpoint, save_checkpoint  # noqa: E402
from trainer.stopping import GracefulStop  # noqa: E402

ROOT = Path(__file__).resolve().parents[2]


def test_first_signal_sets_the_flag_second_interrupts():
    # what the process had before: a test run started in the background by a shell without job
    # control inherits SIGINT ignored, so the handler to restore is not always Python's default
    before = {s: signal.getsignal(s) for s in (signal.SIGTERM, signal.SIGINT)}
    with GracefulStop() as stop:
        assert not stop.requested
        os.kill(os.getpid(), signal.SIGTERM)
        time.sleep(0.05)
        assert stop.requested and stop.signum == signal.SIGTERM
        assert stop.agreed(False, torch.device("cpu"))
        with pytest.raises(KeyboardInterrupt, match="second signal"):
            os.kill(os.getpid(), signal.SIGINT)
            time.sleep(0.05)
    assert {s: signal.getsignal(s) for s in before} == before


def _payload(step: int) -> dict:
    return {"model_config": {"name": "x"}, "model": {"w": torch.full((4096,), float(step))}, "step": step}


@pytest.fixture
def small_tmpfs(mount_tmpfs):
    return mount_tmpfs(96)


def test_a_full_disk_keeps_the_previous_checkpoint(small_tmpfs):
    ckpt = small_tmpfs / "run" / "checkpoint.pt"
    save_checkpoint(ckpt, _payload(1))  # ~17 KB
    (small_tmpfs / "run" / "filler.bin").write_bytes(b"\0" * 60_000)
    msg = r"checkpoint\.pt: cannot write the checkpoint \(no space left"
    with pytest.raises(OutputError, match=msg) as info:
        save_checkpoint(ckpt, {**_payload(2), "big": torch.zeros(40_000)})
    assert "previous checkpoint" in str(info.value)
    assert load_checkpoint(ckpt)["step"] == 1
    assert sorted(p.name for p in ckpt.parent.iterdir()) == ["checkpoint.pt", "filler.bin"]
    subprocess.run(["mount", "-o", "remount,ro", str(small_tmpfs)], check=True)
    with pytest.raises(OutputError, match=r"checkpoint\.pt: cannot write the checkpoint \(read-only file"):
        save_checkpoint(ckpt, _payload(3))
    assert load_checkpoint(ckpt)["step"] == 1


def test_a_simulated_full_disk_keeps_the_previous_checkpoint(tmp_path, monkeypatch):
    import trainer.checkpoint as ck

    ckpt = save_checkpoint(tmp_path / "checkpoint.pt", _payload(1))

    def torch_full(obj, f):  # what torch's zip writer does on ENOSPC: a bare RuntimeError
        f.write(b"partial")
        raise RuntimeError("[enforce fail at inline_container.cc:672] . unexpected pos 704 vs 598")

    def probe_full(folder, nbytes):
        err = OutputError(f"{folder}: cannot write (no space left on the device)")
        err.errno = errno.ENOSPC
        raise err

    monkeypatch.setattr(ck.torch, "save", torch_full)
    monkeypatch.setattr(ck, "probe_writable", probe_full)
    with pytest.raises(OutputError, match=r"checkpoint\.pt: cannot write the checkpoint \(no space"):
        save_checkpoint(ckpt, _payload(2))
    monkeypatch.undo()
    assert load_checkpoint(ckpt)["step"] == 1
    assert [p.name for p in tmp_path.iterdir()] == ["checkpoint.pt"]
    # a RuntimeError on a disk with room is an internal error and stays one
    monkeypatch.setattr(ck.torch, "save", torch_full)
    with pytest.raises(RuntimeError, match="enforce fail"):
        save_checkpoint(ckpt, _payload(2))


# --------------------------------------------------------------------------- SIGTERM to dtof train


@pytest.fixture(scope="module")
def data_dir(tmp_path_factory):
    from trainer.data import write_synthetic_dataset

    root = tmp_path_factory.mktemp("stop_data") / "synth"
    write_synthetic_dataset(root, 4, 56, 42, seed=2)
    return root


STEPS = 30


def _train_cmd(data_dir: Path, out: Path) -> list[str]:
    return [
        sys.executable,
        "-m",
        "dtof.cli",
        "train",
        "--data",
        str(data_dir),
        "--model",
        "dtof_tiny",
        "--out",
        str(out),
        "--iterations",
        str(STEPS),
        "--batch-size",
        "2",
        "--workers",
        "0",
        "--crop-pixels",
        "900,1600",
        "--lr-halving-steps",
        "10",
        "--seed",
        "7",
        "--device",
        "cpu",
        "--checkpoint-every",
        "1000",
        "--image-every",
        "0",
        "--log-every",
        "5",
    ]


def _env() -> dict:
    return {**os.environ, "PYTHONPATH": str(ROOT), "OMP_NUM_THREADS": "1", "PYTHONUNBUFFERED": "1"}


@pytest.fixture(scope="module")
def uninterrupted(data_dir, tmp_path_factory) -> list[float]:
    out = tmp_path_factory.mktemp("stop_full") / "run"
    proc = subprocess.run(
        _train_cmd(data_dir, out), cwd=ROOT, env=_env(), capture_output=True, text=True, timeout=600
    )
    assert proc.returncode == 0, proc.stderr
    losses = load_checkpoint(out / "checkpoint.pt")["losses"]
    assert len(losses) == STEPS
    return losses


class _Progress:
    """Reads a run's stderr in a thread and knows the last step its progress bar showed
    (``n/STEPS``): the stops below land after a chosen step whatever the CPU's speed."""

    def __init__(self, stream):
        self.text, self._lock = "", threading.Lock()
        self._thread = threading.Thread(target=self._read, args=(stream,), daemon=True)
        self._thread.start()

    def _read(self, stream) -> None:
        for chunk in iter(lambda: stream.read(64), ""):
            with self._lock:
                self.text += chunk

    def step(self) -> int:
        with self._lock:
            done = re.findall(rf"(\d+)/{STEPS} \[", self.text)
        return int(done[-1]) if done else 0

    def wait_for_step(self, proc: subprocess.Popen, step: int) -> None:
        deadline = time.time() + 300
        while time.time() < deadline and self.step() < step and proc.poll() is None:
            time.sleep(0.005)

    def finish(self) -> str:
        self._thread.join(timeout=60)
        return self.text


@pytest.mark.slow
@pytest.mark.parametrize("sig", [signal.SIGTERM, signal.SIGINT])
def test_signal_at_random_moments_checkpoints_exits_0_and_resumes_exactly(
    data_dir, uninterrupted, tmp_path, sig
):
    out = tmp_path / "run"
    rng = random.Random(int(sig))
    stops = []
    for _ in range(2):  # two stops at random moments, then run to the end
        proc = subprocess.Popen(
            _train_cmd(data_dir, out),
            cwd=ROOT,
            env=_env(),
            stdout=subprocess.PIPE,
            stderr=subprocess.PIPE,
            text=True,
        )
        # a random moment: after a random step of what is left, then a random part of a step
        progress = _Progress(proc.stderr)
        first = min((stops[-1] if stops else 0) + 1, STEPS)
        progress.wait_for_step(proc, rng.randint(first, max(first, STEPS - 8)))
        time.sleep(rng.uniform(0.0, 0.05))
        proc.send_signal(sig)
        # (how fast it stops is a benchmark's figure, not a test's: the timeout only keeps a run
        # that ignores the signal from hanging the suite; its stdout is one line, so no pipe fills)
        proc.wait(timeout=60)
        stdout, stderr = proc.stdout.read(), progress.finish()
        assert proc.returncode == 0, stderr
        step = load_checkpoint(out / "checkpoint.pt")["step"]
        stops.append(step)
        if step < STEPS:
            assert f"stopped by signal {int(sig)} at step {step}" in stdout, stdout
        assert not [p for p in out.iterdir() if p.name.startswith(".")], list(out.iterdir())
    proc = subprocess.run(
        _train_cmd(data_dir, out), cwd=ROOT, env=_env(), capture_output=True, text=True, timeout=600
    )
    assert proc.returncode == 0, proc.stderr
    payload = load_checkpoint(out / "checkpoint.pt")
    assert payload["step"] == STEPS and stops == sorted(stops), stops
    assert any(0 < s < STEPS for s in stops), f"no stop landed mid-run: {stops}"
    # the loss curve of the stopped-and-resumed run is the uninterrupted one
    np.testing.assert_allclose(payload["losses"], uninterrupted, rtol=1e-5, atol=1e-7)


class _Evil:
    """Unpickling this would run code (create a file); a safe loader must refuse it."""

    def __init__(self, path):
        self.path = str(path)

    def __reduce__(self):
        return (Path.touch, (Path(self.path),))


def test_checkpoints_and_npz_never_execute_pickled_code(tmp_path):
    from frameio import FrameError, decode_npz
    from trainer.checkpoint import CheckpointError, model_from_checkpoint

    marker = tmp_path / "code_ran"
    bad = tmp_path / "evil.pt"
    torch.save(
        {
            "format": "dtof-studio-checkpoint",
            "format_version": 1,
            "model_config": {"name": "dtof_tiny"},
            "model": {},
            "payload": _Evil(marker),
        },
        bad,
    )
    with pytest.raises(CheckpointError, match=r"evil\.pt: not a readable dtof-studio checkpoint"):
        load_checkpoint(bad)
    with pytest.raises(CheckpointError):
        model_from_checkpoint(bad)
    assert not marker.exists()
    import io

    buf = io.BytesIO()
    np.savez(buf, depth=np.array([_Evil(marker)], dtype=object))
    with pytest.raises(FrameError, match="not a readable .npz"):
        decode_npz(buf.getvalue(), "shard-000000.tar:frame.dtof.x.npz")
    assert not marker.exists()
