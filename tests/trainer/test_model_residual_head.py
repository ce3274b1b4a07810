"""dtof_tiny's residual depth head and full-resolution guidance (issue 7: the demo model must be
able to beat nearest-neighbour fill), and train/eval consistency of the prediction path."""

from __future__ import annotations

import numpy as np
import pytest
import torch
from scipy import ndimage

from trainer.losses import l1_loss
from trainer.models.model import CUE_GAIN, GUIDANCE_SIGMAS_PX, smooth_cues
from trainer.models.registry import build_model
from trainer.preprocess import denormalize, normalize_image, prepare_depth

pytestmark = [pytest.mark.trainer, pytest.mark.usefixtures("one_thread")]


def _plane_scene(rng: np.random.Generator, H: int = 36, W: int = 44, n_points: int = 60):
    """A tilted plane (z-depth 1.5..3.5 m) with random texture and random sparse samples."""
    v, u = np.mgrid[:H, :W].astype(np.float32)
    a, b = rng.uniform(-0.04, 0.04, size=2)
    z = (2.5 + a * (u - W / 2) + b * (v - H / 2)).astype(np.float32)
    sparse = np.zeros_like(z)
    idx = rng.choice(H * W, size=n_points, replace=False)
    sparse.flat[idx] = z.flat[idx]
    rgb = rng.integers(0, 256, size=(H, W, 3), dtype=np.uint8)
    return rgb, z, sparse


def test_untrained_residual_model_equals_nearest_fill():
    torch.manual_seed(0)
    model = build_model("dtof_tiny", residual_depth=True, guidance=True).eval()
    rgb, _, sparse = _plane_scene(np.random.default_rng(1))
    image = normalize_image(torch.from_numpy(rgb.transpose(2, 0, 1).copy())[None])
    # sparse input at half the image resolution: the residual base must be read at the image size
    low = np.zeros((18, 22), np.float32)
    low[::3, ::2] = sparse[::6, ::4] + 1.0
    depth_in = prepare_depth(torch.from_numpy(low)[None, None], (36, 44))
    with torch.no_grad():
        out = model(image, depth_in.input, rgb_tokens=12, depth_tokens=8)
    pred = denormalize(out["depth"], depth_in.alpha, depth_in.beta)
    np.testing.assert_allclose(pred.numpy(), depth_in.filled.numpy(), rtol=1e-5)


def test_linear_fill_is_exact_on_a_plane_and_the_untrained_model_outputs_it():
    """``depth_fill="linear"``: inside the points' convex hull the filled depth of a plane is the
    plane (nearest fill is off by up to a few cm); with ``residual_depth`` the untrained model
    outputs exactly that fill, i.e. linear interpolation (``trainer.baselines.linear_interp_map``)."""
    from scipy.spatial import Delaunay

    from trainer.baselines import linear_interp_map

    rgb, z, sparse = _plane_scene(np.random.default_rng(4), n_points=80)
    t = torch.from_numpy(sparse)[None, None]
    lin, near = prepare_depth(t, z.shape, fill="linear"), prepare_depth(t, z.shape)
    vy, vx = np.nonzero(sparse)
    v, u = np.mgrid[: z.shape[0], : z.shape[1]]
    inside = Delaunay(np.stack([vx, vy], 1)).find_simplex(np.stack([u.ravel(), v.ravel()], 1)) >= 0
    inside = inside.reshape(z.shape)
    np.testing.assert_allclose(lin.filled[0, 0].numpy()[inside], z[inside], rtol=1e-5)
    assert np.abs(near.filled[0, 0].numpy() - z)[inside].max() > 0.01
    np.testing.assert_array_equal(lin.filled[0, 0].numpy(), linear_interp_map(sparse))
    assert torch.equal(lin.valid, near.valid) and torch.equal(lin.alpha, near.alpha)
    torch.manual_seed(0)
    model = build_model("dtof_tiny", residual_depth=True, guidance=True, depth_fill="linear").eval()
    image = normalize_image(torch.from_numpy(rgb.transpose(2, 0, 1).copy())[None])
    with torch.no_grad():
        out = model(image, lin.input, rgb_tokens=12, depth_tokens=8)
    pred = denormalize(out["depth"], lin.alpha, lin.beta)
    np.testing.assert_allclose(pred.numpy(), lin.filled.numpy(), rtol=1e-5)
    with pytest.raises(ValueError, match="depth_fill"):
        build_model("dtof_tiny", depth_fill="cubic")
    with pytest.raises(ValueError, match="fill"):
        prepare_depth(t, z.shape, fill="cubic")


def test_smooth_cues_are_a_normalised_convolution():
    rng = np.random.default_rng(2)
    H, W = 30, 40
    z = rng.uniform(1.0, 4.0, size=(H, W)).astype(np.float32)
    z[rng.random((H, W)) > 0.15] = 0.0
    depth_in = prepare_depth(torch.from_numpy(z)[None, None], (H, W))
    cues = smooth_cues(depth_in.input)[0].numpy()
    filled = 0.5 * (depth_in.input[0, 0].numpy() + 1.0)
    valid = (z > 0).astype(np.float64)
    for k, s in enumerate(GUIDANCE_SIGMAS_PX):
        # independent computation: scipy's Gaussian with zero padding, same 3-sigma support
        num = ndimage.gaussian_filter(filled * valid, s, mode="constant", truncate=np.ceil(3 * s) / s)
        den = ndimage.gaussian_filter(valid, s, mode="constant", truncate=np.ceil(3 * s) / s)
        np.testing.assert_allclose(cues[2 * k + 1], den, atol=2e-6)
        ok = den > 1e-4
        nc = num[ok] / den[ok]
        np.testing.assert_allclose(cues[2 * k][ok], CUE_GAIN * (nc - filled[ok]), atol=5e-5)


def test_guidance_decoder_refuses_a_missing_guidance_input():
    model = build_model("dtof_tiny", guidance=True)
    feats = [torch.zeros(1, 96, 2, 3)] * 2
    with pytest.raises(ValueError, match="guidance"):
        model.decoder(feats, (28, 42))


def test_residual_guided_model_learns_to_beat_nearest_fill_on_planes():
    """A few Adam steps on tilted planes: interpolating between samples beats copying the nearest
    one, and the guided residual model must find that (the plain from-scratch model does not)."""
    torch.manual_seed(0)
    rng = np.random.default_rng(3)
    model = build_model("dtof_tiny", residual_depth=True, guidance=True)
    opt = torch.optim.Adam([p for p in model.parameters() if p.requires_grad], lr=2e-3)

    def batch(n=4):
        scenes = [_plane_scene(rng) for _ in range(n)]
        rgb = torch.from_numpy(np.stack([s[0].transpose(2, 0, 1) for s in scenes]))
        gt = torch.from_numpy(np.stack([s[1] for s in scenes]))[:, None]
        sparse = torch.from_numpy(np.stack([s[2] for s in scenes]))[:, None]
        return normalize_image(rgb), gt, prepare_depth(sparse, tuple(gt.shape[-2:]))

    for _ in range(60):
        image, gt, depth_in = batch()
        out = model(image, depth_in.input, rgb_tokens=8, depth_tokens=8)
        loss = l1_loss(denormalize(out["depth"], depth_in.alpha, depth_in.beta), gt, gt > 0)
        opt.zero_grad()
        loss.backward()
        opt.step()
    image, gt, depth_in = batch(8)
    with torch.no_grad():
        out = model(image, depth_in.input, rgb_tokens=8, depth_tokens=8)
    valid = gt > 0
    model_l1 = float(l1_loss(denormalize(out["depth"], depth_in.alpha, depth_in.beta), gt, valid))
    nearest_l1 = float(l1_loss(depth_in.filled, gt, valid))
    assert model_l1 < 0.8 * nearest_l1, (model_l1, nearest_l1)


def test_eval_path_equals_the_training_forward_on_the_same_input():
    """DepthCompleter (evaluation / inference) and the training loop compute the same metric depth
    from the same RGB, sparse input and token counts."""
    from trainer.infer import DepthCompleter

    torch.manual_seed(0)
    model = build_model("dtof_tiny", residual_depth=True, guidance=True)
    with torch.no_grad():
        model.decoder.depth_head.conv2.weight.normal_(0, 0.1)  # not the identity: a real check
        model.decoder.guidance.direct.weight.normal_(0, 0.1)
    model.eval()
    rgb, _, sparse = _plane_scene(np.random.default_rng(4), H=42, W=56)
    completer = DepthCompleter(model, rgb_tokens=12, depth_tokens=12)
    # the completer caps tokens at one per native 14x14 patch: 42x56 has 12
    assert completer._tokens(42, 56) == (12, 12)
    z_eval = completer(rgb, sparse)
    image = normalize_image(torch.from_numpy(rgb.transpose(2, 0, 1).copy())[None])
    depth_in = prepare_depth(torch.from_numpy(sparse)[None, None], (42, 56))
    with torch.no_grad():
        out = model(image, depth_in.input, rgb_tokens=12, depth_tokens=12)
    z_train = denormalize(out["depth"], depth_in.alpha, depth_in.beta)[0, 0].numpy()
    np.testing.assert_allclose(z_eval, z_train, rtol=1e-6)
    assert np.abs(z_eval - depth_in.filled[0, 0].numpy()).max() > 1e-3
