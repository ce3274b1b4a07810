"""Dr.Jit's thread pool takes the process's share of the cores (issue 30): a ``--workers`` worker
(``OMP_NUM_THREADS`` set by the engine) runs that many kernel threads, not one per core of the
machine, and what it measures does not depend on the count."""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

pytestmark = pytest.mark.mitsuba

ROOT = Path(__file__).resolve().parents[3]

SIMULATE = """
import json, sys
import drjit as dr
from sensors.mitsuba.settings import RenderSettings
from sensors.simulate import SimulationOptions, simulate_frame
frame, preset, mode = sys.argv[1:4]
simulate_frame(frame, preset, SimulationOptions(render=RenderSettings(mode=mode, spp=4, subpixels=4)),
               overwrite=True, scenes={})
print(json.dumps({"threads": dr.thread_count()}))
"""


def _simulate(frame: Path, preset: str, mode: str, threads: int) -> tuple[int, dict]:
    from frameio import sensor_path

    env = {**os.environ, "PYTHONPATH": str(ROOT), "OMP_NUM_THREADS": str(threads)}
    proc = subprocess.run(
        [sys.executable, "-c", SIMULATE, str(frame), preset, mode],
        cwd=ROOT, env=env, capture_output=True, text=True, timeout=300,
    )  # fmt: skip
    assert proc.returncode == 0, proc.stderr[-3000:]
    used = json.loads(proc.stdout.strip().splitlines()[-1])["threads"]
    with np.load(sensor_path(frame, preset)) as z:
        arrays = {k: z[k] for k in z.files if z[k].dtype.kind in "fiub"}  # the JSON metadata aside
    return used, arrays


@pytest.mark.parametrize(("preset", "mode"), [("vl53l5cx_8x8", "transient"), ("vlp16", "ray")])
def test_the_kernel_threads_follow_the_workers_share_and_change_no_number(tmp_path, preset, mode):
    from test_sensors_mitsuba_kernel_reuse import studio_like_frame

    frame = studio_like_frame(tmp_path, 0, parts=5, lamps=2, seed=3)
    one_used, one = _simulate(frame, preset, mode, threads=1)
    three_used, three = _simulate(frame, preset, mode, threads=3)
    assert (one_used, three_used) == (1, 3)  # Dr.Jit alone would run os.cpu_count() in both
    assert sorted(one) == sorted(three) and len(one) > 10
    for key in one:
        assert np.array_equal(one[key], three[key], equal_nan=True), key
