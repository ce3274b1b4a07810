"""bench/gpu_check.sh in CPU mode at toy sizes: runs, skips the CUDA parts with a message, one JSON."""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import pytest

pytestmark = pytest.mark.trainer

ROOT = Path(__file__).resolve().parents[2]


def test_gpu_check_runs_on_cpu_and_skips_cuda_parts(tmp_path):
    out = tmp_path / "gpu_check.json"
    env = dict(os.environ, PYTHON=sys.executable, CUDA_VISIBLE_DEVICES="", PYTHONPATH=str(ROOT))
    proc = subprocess.run(
        ["bash", str(ROOT / "bench" / "gpu_check.sh"), "--tiny", "--cpu", "--steps", "3", "--out", str(out)],
        capture_output=True,
        text=True,
        env=env,
        timeout=300,
    )
    assert proc.returncode == 0, proc.stdout[-3000:] + proc.stderr[-3000:]
    assert "CUDA is not available" in proc.stdout
    r = json.loads(out.read_text())
    assert r["cuda"] is False and r["tiny"] is True
    assert "not rendered" in r["mitsuba"]["skipped"]
    assert r["latency"]["cpu_smoke"] and r["latency"]["rows"][0]["latency_ms"] > 0
    assert r["train"]["steps"] == 3 and all(k in r["train"] for k in ("loss_first_mean", "loss_last_mean"))
    methods = r["eval"]["random500"]
    assert {"nearest fill", "IP-Basic"} <= set(methods) and any("(ours)" in m for m in methods)
    assert all(0 < m["rel"] < 10 for m in methods.values())
    assert r["latency"]["stages_ms"]["dtof_tiny"]["encoder.attention"] > 0
    studio = r["studio"]
    assert studio["device"] == "cpu" and studio["frames"] == 2
    for recipe in ("indoor_room", "street"):
        row = studio[recipe]
        assert row["ok"] == 2 and row["render_s_per_frame"] > 0 and row["fixed_s_per_frame"] > 0
    assert studio["simulate_vl53l5cx_8x8"]["wall_s_per_frame"] > 0
