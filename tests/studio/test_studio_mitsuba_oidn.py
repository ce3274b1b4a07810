"""studio/mitsuba/oidn.py: Open Image Denoise on a noisy image with known truth (no rendering)."""

from __future__ import annotations

import subprocess
import sys

import numpy as np
import pytest

from studio.mitsuba import oidn

pytestmark = pytest.mark.mitsuba

H, W = 96, 128


def _scene(seed: int = 0):
    """A smooth lit image of two albedo regions (its truth), its Monte Carlo-like noisy render
    (gamma noise, mean 1: HDR, non-negative) and the guides."""
    rng = np.random.default_rng(seed)
    y, x = np.mgrid[0:H, 0:W] / np.array([H, W])[:, None, None]
    albedo = np.where((x > 0.5)[..., None], [0.7, 0.5, 0.3], [0.2, 0.3, 0.6]).astype(np.float32)
    shading = (0.3 + 1.5 * y)[..., None]
    truth = (albedo * shading).astype(np.float32)
    noisy = (truth * rng.gamma(4.0, 0.25, truth.shape)).astype(np.float32)  # 50 % relative noise
    normal = np.broadcast_to(np.array([0.0, 0.0, 1.0], np.float32), truth.shape).copy()
    return truth, noisy, albedo, normal


@pytest.mark.parametrize("prefilter", ["ACCURATE", "FAST", "NONE"])
def test_the_denoised_image_is_much_closer_to_the_truth(prefilter):
    truth, noisy, albedo, normal = _scene()
    out = oidn.denoise(noisy, albedo, normal, "HIGH", prefilter)
    assert out.shape == truth.shape and out.dtype == np.float32 and np.isfinite(out).all()
    mse_noisy = float(np.mean((noisy - truth) ** 2))
    mse_out = float(np.mean((out - truth) ** 2))
    assert mse_out < mse_noisy / 10, (mse_out, mse_noisy)
    # the albedo edge survives: the two halves keep their own colour
    left, right = out[:, : W // 2 - 4].mean(axis=(0, 1)), out[:, W // 2 + 4 :].mean(axis=(0, 1))
    assert left[2] > left[0] and right[0] > right[2]


def test_qualities_and_bad_settings():
    truth, noisy, albedo, normal = _scene(1)
    for quality in ("balanced", "FAST"):  # case-insensitive, as dtof render's flags
        out = oidn.denoise(noisy, albedo, normal, quality, "ACCURATE")
        assert np.mean((out - truth) ** 2) < np.mean((noisy - truth) ** 2) / 5
    with pytest.raises(ValueError, match="quality 'ULTRA'"):
        oidn.denoise(noisy, albedo, normal, "ULTRA")
    with pytest.raises(ValueError, match="prefilter 'SLOW'"):
        oidn.denoise(noisy, albedo, normal, "HIGH", "SLOW")


def test_the_denoiser_does_not_import_torch():
    code = (
        "import sys, numpy as np\n"
        "from studio.mitsuba.oidn import denoise\n"
        "a = np.full((8, 8, 3), 0.5, np.float32)\n"
        "denoise(a, a, a)\n"
        "print('torch' in sys.modules)\n"
    )
    proc = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120)
    assert proc.returncode == 0, proc.stderr
    assert proc.stdout.strip() == "False"
