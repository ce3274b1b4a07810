"""The small-cpu recipe at toy size (reusing synthetic frames), the real-frame readers and the
linear-interpolation baseline (issue 17)."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from trainer.baselines import linear_interp
from trainer.real_eval import REAL_ROOT, load_rgbd_open3d, random_points

pytestmark = pytest.mark.trainer


def test_linear_interpolation_is_exact_on_a_plane_and_fills_outside_the_hull():
    H, W = 30, 40
    v, u = np.mgrid[0:H, 0:W]
    z = (2.0 + 0.01 * u + 0.02 * v).astype(np.float32)
    sparse = np.zeros_like(z)
    rng = np.random.default_rng(0)
    idx = rng.choice(H * W, 60, replace=False)
    sparse.flat[idx] = z.flat[idx]
    sparse[0, 0], sparse[0, -1], sparse[-1, 0], sparse[-1, -1] = z[0, 0], z[0, -1], z[-1, 0], z[-1, -1]
    out = linear_interp(np.zeros((H, W, 3), np.uint8), sparse)
    np.testing.assert_allclose(out, z, rtol=1e-5)
    one = np.zeros_like(z)
    one[3, 4] = 1.5
    assert (linear_interp(np.zeros((H, W, 3), np.uint8), one) == 1.5).all()


def test_random_points_are_valid_pixels():
    z = np.zeros((5, 5), np.float32)
    z[1:4, 1:4] = 2.0
    sparse, chosen = random_points(z, 4, 0)
    assert chosen.sum() == 4 and (sparse[chosen] == 2.0).all()


@pytest.mark.skipif(not REAL_ROOT.is_dir(), reason="real samples not present")
def test_real_frames_load_with_plausible_depth():
    frames = load_rgbd_open3d()
    assert [f.name for f in frames][-3:] == ["nyu_raw", "sun_rgbd", "tum"] and len(frames) == 8
    for f in frames:
        valid = f.z_depth > 0
        assert f.rgb.shape == (480, 640, 3) and valid.mean() > 0.5, f.name
        assert 0.3 < np.median(f.z_depth[valid]) < 8, f.name


@pytest.mark.skipif(not REAL_ROOT.is_dir(), reason="real samples not present")
def test_small_cpu_recipe_smoke(tmp_path):
    from trainer.data import write_synthetic_dataset
    from trainer.recipes import RECIPES, run_recipe

    root = tmp_path / "synth"
    write_synthetic_dataset(root, 5, 64, 48, seed=0)
    train = dict(RECIPES["small-cpu"].train, batch_size=2, num_workers=0, checkpoint_every=10**6)
    data = dict(RECIPES["small-cpu"].data, crop_pixels=(1500, 2500))
    s = run_recipe(
        "small-cpu",
        out_dir=str(tmp_path / "run"),
        data_dirs=[root],
        iterations=2,
        real_frames=1,
        progress=False,
        held_out=2,
        train=train,
        data=data,
        real_max_side=96,
    )
    assert Path(s["checkpoint"]).is_file() and s["steps"] == 2
    from trainer.checkpoint import load_checkpoint

    weights = load_checkpoint(s["weights"])  # the weights-only export the eval used
    assert "optimizer" not in weights and weights["step"] == 2
    assert Path(s["weights"]).stat().st_size < 0.6 * Path(s["checkpoint"]).stat().st_size
    ev = tmp_path / "run" / "eval"
    assert (ev / "real.md").is_file() and (ev / "eval.md").is_file() and (ev / "real.json").is_file()
    methods = s["real"]["methods"]
    assert set(methods) == {"dtof_tiny (ours, small-cpu)", "linear interpolation", "IP-Basic", "nearest fill"}
    for m in methods.values():
        assert 0 < m["mean"]["rel"] < 1
    assert s["train_config"]["model_overrides"] == {
        "residual_depth": True,
        "guidance": True,
        "depth_fill": "linear",
    }
