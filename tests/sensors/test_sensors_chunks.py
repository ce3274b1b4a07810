"""Blocks of zones on threads (``sensors.chunks``): the sensor model's results do not depend on
the thread count (exact: each block does the same arithmetic on its own rows, whichever thread
runs it), and a failing block fails the call."""

from __future__ import annotations

import dataclasses
import math
from types import SimpleNamespace

import numpy as np
import pytest

from sensors import estimate as est
from sensors import spad
from sensors.chunks import cpu_threads, map_blocks
from sensors.preset import get_preset
from sensors.simulate import measure_signal

pytestmark = pytest.mark.core


def _wall_returns(p, azimuth_step_deg: float):
    """VLP-16 beams on a cylinder wall of radius 30 m, 4 sub-rays per beam: (OPL m, amplitude)."""
    g = p.geometry
    dirs = g.beam_directions(np.arange(0.0, 360.0, azimuth_step_deg))  # (A, 16, 3)
    cos_el = np.sqrt(dirs[..., 0] ** 2 + dirs[..., 1] ** 2)
    spread = np.linspace(-0.5, 0.5, 4) * math.radians(g.beam_divergence_deg) * 30.0
    opl = 2 * (30.0 / cos_el[..., None] + spread * np.tan(np.arcsin(dirs[..., 2]))[..., None])
    return opl, spad.lambertian_amplitude(0.2, cos_el[..., None], opl / 2)


def test_map_blocks_keeps_the_order_and_raises_a_blocks_error():
    blocks = list(range(37))
    assert map_blocks(lambda b: b * b, blocks, threads=3) == [b * b for b in blocks]
    assert map_blocks(lambda b: b + 1, blocks, threads=1) == [b + 1 for b in blocks]
    assert map_blocks(lambda b: b, [], threads=4) == []

    def fails_at_5(b):
        if b == 5:
            raise ValueError("block 5")
        return b

    with pytest.raises(ValueError, match="block 5"):
        map_blocks(fails_at_5, blocks, threads=2)


def test_cpu_threads_follows_the_workers_share(monkeypatch):
    monkeypatch.setenv("OMP_NUM_THREADS", "3")
    assert cpu_threads() == 3
    monkeypatch.setenv("OMP_NUM_THREADS", "")
    assert cpu_threads() >= 1


def test_estimation_is_the_same_on_one_and_on_several_threads():
    p = get_preset("vlp16")
    opl, amp = _wall_returns(p, 3.0)  # 1920 beams
    sig = spad.signal_from_returns(opl, amp, p)
    hist, _ = spad.simulate(p, np.random.default_rng(12), signal=sig, ambient_rate_hz=2e7)
    one = est.estimate_targets(hist, p, chunk_zones=128, threads=1)  # 15 blocks
    several = est.estimate_targets(hist, p, chunk_zones=128, threads=3)
    assert one.valid.mean() > 0.99  # a real measurement, not an empty one
    for f in dataclasses.fields(one):
        a, b = getattr(one, f.name), getattr(several, f.name)
        if isinstance(a, np.ndarray):
            assert np.array_equal(a, b, equal_nan=True), f.name


def test_ray_mode_signal_is_the_same_on_one_and_on_several_threads(monkeypatch):
    p = get_preset("vlp16")
    opl, amp = _wall_returns(p, 1.0)  # 5760 beams: three blocks of measure_signal
    rows, cols = opl.shape[:2]
    returns = SimpleNamespace(
        ray_energy=amp.reshape(rows * cols, -1) / opl.shape[-1],
        ray_opl_m=opl.reshape(rows * cols, -1),
        rig=SimpleNamespace(
            pattern=SimpleNamespace(cell_count=rows * cols),
            footprints=SimpleNamespace(grid_shape=(rows, cols)),
        ),
    )
    monkeypatch.setenv("OMP_NUM_THREADS", "1")
    one = measure_signal(returns, p)
    monkeypatch.setenv("OMP_NUM_THREADS", "2")
    two = measure_signal(returns, p)
    assert one.shape == (rows, cols, p.timing.n_bins) and one.sum() > 0
    assert np.array_equal(one, two)
