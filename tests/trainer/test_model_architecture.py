"""Dual-branch ViT, masked joint attention, DINOv2 loading, decoder and registry (issue 6)."""

from __future__ import annotations

import json

import numpy as np
import pytest
import torch
import torch.nn.functional as F

from trainer.models.attention import (
    directional_mask,
    joint_attention,
    masked_joint_attention_reference,
)
from trainer.models.decoder import Upsample2x, view_plane_uv
from trainer.models.dinov2 import load_dinov2, synthetic_dinov2_state_dict
from trainer.models.model import token_grid
from trainer.models.registry import MODEL_NAMES, build_model
from trainer.models.vit import ViTBranch, ViTConfig, interpolate_pos_embed

pytestmark = [pytest.mark.trainer, pytest.mark.usefixtures("one_thread")]


# Parameters that exist for the checkpoint layout but cannot receive a gradient: DINOv2's
# mask_token (masked-image pretraining only) and, without depth taps, the depth branch's last block
# tail and final norm (the image tokens read the depth keys/values *entering* that block).
_DEPTH_TAIL = ("attn.proj", "ls1", "norm2", "mlp", "ls2")


def _expected_unused(name: str, model) -> bool:
    if name.endswith("mask_token"):
        return True
    if model.cfg.fusion == "prompt":
        return False
    last = max(model.cfg.taps)
    if name.startswith("encoder.depth.norm."):
        return True
    prefix = f"encoder.depth.blocks.{last}."
    return name.startswith(prefix) and name[len(prefix) :].startswith(_DEPTH_TAIL)


_CACHE: dict[str, torch.nn.Module] = {}


def _cached_vits() -> torch.nn.Module:
    """One ViT-S dtof model shared by the structural tests (building one costs seconds on CPU)."""
    if "dtof_vits" not in _CACHE:
        _CACHE["dtof_vits"] = build_model("dtof_vits")
    return _CACHE["dtof_vits"]


def _small_overrides(name: str) -> dict:
    # ViT-B / ViT-L at their real width and heads but two blocks, so the numeric check stays fast;
    # the full-depth architecture is checked on the meta device below.
    return {"depth": 2, "taps": (0, 1)} if name in ("dtof_vitb", "dtof_vitl") else {}


@pytest.mark.parametrize("name", MODEL_NAMES)
def test_every_registry_entry_forward_backward(name):
    torch.manual_seed(0)
    model = _cached_vits() if name == "dtof_vits" else build_model(name, **_small_overrides(name))
    model.zero_grad(set_to_none=True)
    image = torch.randn(2, 3, 30, 44)
    depth_input = torch.rand(2, 3, 17, 23) * 2 - 1  # other size than the image: resized inside
    out = model(image, depth_input)
    assert set(out) == {"depth", "mask_logits"}
    for key in ("depth", "mask_logits"):
        assert out[key].shape == (2, 1, 30, 44)
        assert out[key].dtype == torch.float32
        assert torch.isfinite(out[key]).all()
    (out["depth"].square().mean() + out["mask_logits"].mean()).backward()
    for pname, p in model.named_parameters():
        if _expected_unused(pname, model):
            # frozen, so optimisers and DDP do not wait for a gradient that never comes
            assert not p.requires_grad and p.grad is None, pname
        else:
            assert p.requires_grad, pname
            assert p.grad is not None, f"{name}: no gradient reaches {pname}"
            assert torch.isfinite(p.grad).all(), pname
    # The depth input must reach the output in every variant (prompt: through the neck). Give
    # LayerScale and the zero-initialised prompt projections trained-like magnitudes first.
    with torch.no_grad():
        for pname, p in model.named_parameters():
            if pname.endswith("gamma"):
                p.fill_(1.0)
        if model.decoder.prompt_projections is not None:
            for conv in model.decoder.prompt_projections:
                conv.weight.normal_(std=0.1)
        a = model(image, depth_input)["depth"]
        b = model(image, -depth_input)["depth"]
    assert (a - b).abs().max() > 1e-5  # float noise is ~1e-7 here; random-init mixing is weak


@pytest.mark.parametrize("name", ["dtof_vitb", "dtof_vitl"])
def test_full_size_backbones_shapes_on_meta(name):
    with torch.device("meta"):
        model = build_model(name)
        out = model(torch.empty(1, 3, 28, 42), torch.empty(1, 3, 28, 42))
    assert out["depth"].shape == (1, 1, 28, 42)
    expected = {"dtof_vitb": (768, 12, 12), "dtof_vitl": (1024, 24, 16)}[name]
    cfg = model.cfg
    assert (cfg.embed_dim, cfg.depth, cfg.num_heads) == expected
    assert model.encoder.rgb.pos_embed.shape == (1, 1370, expected[0])
    assert len(model.encoder.depth.blocks) == expected[1]


def test_vits_is_the_paper_configuration():
    model = _cached_vits()
    cfg = model.cfg
    assert (cfg.embed_dim, cfg.depth, cfg.num_heads, cfg.patch_size) == (384, 12, 6, 14)
    assert cfg.taps == (5, 11)
    assert cfg.decoder_widths == (384, 256, 64, 32, 16)
    assert cfg.fusion == "masked"
    assert model.encoder.rgb.blocks[0].norm1.eps == 1e-6
    assert model.encoder.rgb.blocks[0].mlp.fc1.out_features == 4 * 384
    # Issue 17: normalisation where MoGe-2 has it (the version-1 layout had none), with group
    # counts that divide every width down to 16 channels, and a trunk of its own per head.
    norms = [m for m in model.decoder.modules() if isinstance(m, torch.nn.GroupNorm)]
    assert norms and all(m.num_channels % m.num_groups == 0 for m in norms)
    assert {m.num_channels for m in norms} == {384, 256, 64, 32, 16}
    assert cfg.decoder_norm == "moge2" and cfg.head_blocks == 1 and cfg.config_version == 2
    assert model.decoder.depth_head.blocks is not None and model.decoder.mask_head.blocks is not None


def test_config_round_trip_rebuilds_the_same_architecture():
    model = build_model("dtof_tiny", num_register_tokens=4)
    config = json.loads(json.dumps(model.config))
    assert config["name"] == "dtof_tiny"
    again = build_model(**config)
    assert again.config == model.config
    a = {k: v.shape for k, v in model.state_dict().items()}
    b = {k: v.shape for k, v in again.state_dict().items()}
    assert a == b
    enc = {id(p) for p in model.encoder_parameters()}
    dec = {id(p) for p in model.decoder_parameters()}
    assert enc.isdisjoint(dec)
    trainable = [p for p in model.parameters() if p.requires_grad]
    assert (
        len(enc) + len(dec)
        == len(trainable)
        == len(list(model.parameters())) - len(model.unused_parameters())
    )
    with pytest.raises(ValueError, match="unknown config keys"):
        build_model("dtof_tiny", embed_dimm=3)
    with pytest.raises(ValueError, match="unknown model name"):
        build_model("dtof_vitz")


# --- masked joint attention ---------------------------------------------------------------------


def _qkv(n: int, seed: int, b: int = 2, h: int = 3, d: int = 16):
    g = torch.Generator().manual_seed(seed)
    return tuple(torch.randn(b, h, n, d, generator=g) for _ in range(3))


@pytest.mark.parametrize("fusion,use_mask", [("masked", True), ("joint", False)])
def test_fast_attention_equals_explicit_masked_formula(fusion, use_mask):
    qi, ki, vi = _qkv(37, 1)
    qd, kd, vd = _qkv(23, 2)
    fast_i, fast_d = joint_attention(qi, ki, vi, qd, kd, vd, fusion)
    ref_i, ref_d = masked_joint_attention_reference((qi, ki, vi), (qd, kd, vd), use_mask=use_mask)
    torch.testing.assert_close(fast_i, ref_i, atol=1e-5, rtol=0)
    torch.testing.assert_close(fast_d, ref_d, atol=1e-5, rtol=0)


def test_directional_mask_layout():
    g = directional_mask(3, 2)
    assert g[:3].all()  # image queries: every key
    assert not g[3:, :3].any()  # depth queries: no image key
    assert g[3:, 3:].all()


def _encoder_with_strong_residuals(name: str):
    torch.manual_seed(3)
    model = build_model(name)
    with torch.no_grad():  # gamma 1 instead of 1e-5, so that every block changes the tokens visibly
        for n, p in model.named_parameters():
            if n.endswith("gamma"):
                p.fill_(1.0)
    return model.encoder.eval()


def test_depth_tokens_bit_identical_when_the_image_changes():
    enc = _encoder_with_strong_residuals("dtof_tiny")
    g = torch.Generator().manual_seed(0)
    img_a = torch.randn(1, 3, 28, 42, generator=g)
    img_b = torch.randn(1, 3, 28, 42, generator=g)
    dep = torch.randn(1, 3, 42, 28, generator=g)
    with torch.no_grad():
        ti_a, td_a = enc.token_outputs(img_a, dep)
        ti_b, td_b = enc.token_outputs(img_b, dep)
    # bit for bit by construction: one process and thread count, the same depth input and weights;
    # any leak of the image into the depth branch would show, however small
    assert torch.equal(td_a, td_b)
    assert (ti_a - ti_b).abs().max() > 1e-2


def test_image_tokens_change_when_the_depth_changes():
    enc = _encoder_with_strong_residuals("dtof_tiny")
    g = torch.Generator().manual_seed(1)
    img = torch.randn(1, 3, 28, 42, generator=g)
    dep_a = torch.randn(1, 3, 28, 28, generator=g)
    dep_b = torch.randn(1, 3, 28, 28, generator=g)
    with torch.no_grad():
        ti_a, _ = enc.token_outputs(img, dep_a)
        ti_b, _ = enc.token_outputs(img, dep_b)
    assert (ti_a - ti_b).abs().max() > 1e-2


def test_depth_prompting_keeps_the_image_branch_free_of_depth():
    enc = _encoder_with_strong_residuals("dtof_tiny")
    enc.attention_fusion = "none"  # what fusion="prompt" builds
    assert build_model("depth_prompting").encoder.attention_fusion == "none"
    g = torch.Generator().manual_seed(5)
    img = torch.randn(1, 3, 28, 42, generator=g)
    dep_a = torch.randn(1, 3, 28, 28, generator=g)
    dep_b = torch.randn(1, 3, 28, 28, generator=g)
    with torch.no_grad():
        ti_a, td_a = enc.token_outputs(img, dep_a)
        ti_b, td_b = enc.token_outputs(img, dep_b)
    assert torch.equal(ti_a, ti_b)  # by construction, as in the test of the depth tokens above
    assert (td_a - td_b).abs().max() > 1e-2


def test_encoder_taps_are_the_token_outputs_of_those_blocks():
    enc = _encoder_with_strong_residuals("dtof_tiny")
    g = torch.Generator().manual_seed(6)
    img, dep = torch.randn(1, 3, 28, 42, generator=g), torch.randn(1, 3, 28, 28, generator=g)
    with torch.no_grad():
        taps, _ = enc(img, dep)
        final_img, _ = enc.token_outputs(img, dep)
    assert enc.taps == (1, 3) and len(taps) == 2
    assert taps[1].shape == (1, 96, 2, 3)
    # the last tap is the final-normed patch tokens after the last block
    torch.testing.assert_close(taps[1], final_img[:, 1:].transpose(1, 2).reshape(1, 96, 2, 3))


def test_without_the_mask_depth_tokens_see_the_image():
    enc = _encoder_with_strong_residuals("dtof_tiny")
    enc.attention_fusion = "joint"  # the joint_attention ablation at tiny size
    g = torch.Generator().manual_seed(2)
    img_a = torch.randn(1, 3, 28, 42, generator=g)
    img_b = torch.randn(1, 3, 28, 42, generator=g)
    dep = torch.randn(1, 3, 28, 28, generator=g)
    with torch.no_grad():
        _, td_a = enc.token_outputs(img_a, dep)
        _, td_b = enc.token_outputs(img_b, dep)
    assert (td_a - td_b).abs().max() > 1e-2
    assert build_model("joint_attention").encoder.attention_fusion == "joint"


# --- token grids and position embeddings ------------------------------------------------------


def test_token_grid_keeps_aspect_and_count():
    assert token_grid((476, 630), None, 14) == (34, 45)  # 1530 tokens, the benchmark size
    for tokens in (800, 1000, 1200, 2000):
        for hw in ((476, 630), (480, 640), (375, 1242), (640, 480)):
            gh, gw = token_grid(hw, tokens, 14)
            assert abs(gh * gw - tokens) / tokens < 0.06
            assert abs(gw / gh - hw[1] / hw[0]) / (hw[1] / hw[0]) < 0.06


def test_model_uses_the_requested_token_counts():
    model = build_model("dtof_tiny")
    seen = []
    hook = model.encoder.rgb.patch_embed.register_forward_hook(
        lambda m, i, o: seen.append(("rgb", o.shape[1]))
    )
    hook2 = model.encoder.depth.patch_embed.register_forward_hook(
        lambda m, i, o: seen.append(("dep", o.shape[1]))
    )
    out = model(torch.randn(1, 3, 60, 80), torch.randn(1, 3, 15, 20), rgb_tokens=48, depth_tokens=12)
    hook.remove()
    hook2.remove()
    assert seen == [("rgb", 6 * 8), ("dep", 3 * 4)]
    assert out["depth"].shape == (1, 1, 60, 80)


@pytest.mark.parametrize("offset", [0.0, 0.1])
def test_position_embedding_interpolation(offset):
    C = 8
    pos = torch.randn(1, 1 + 37 * 37, C)
    assert torch.equal(interpolate_pos_embed(pos, (37, 37), 37, offset), pos)
    out = interpolate_pos_embed(pos, (20, 31), 37, offset)
    assert out.shape == (1, 1 + 20 * 31, C)
    assert torch.equal(out[:, 0], pos[:, 0])  # class token untouched
    # Independent check: separable Keys cubic convolution (a = -0.75, clamped borders, half-pixel
    # centres) at DINOv2's scale (g + offset) / 37.
    grid = pos[0, 1:].reshape(37, 37, C).double().numpy()
    expected = _keys_bicubic_axis(_keys_bicubic_axis(grid, 20, 0, offset), 31, 1, offset)
    got = out[0, 1:].reshape(20, 31, C).double().numpy()
    np.testing.assert_allclose(got, expected, atol=5e-5)  # float32 arithmetic in torch


def _keys_bicubic_axis(x: np.ndarray, n_out: int, axis: int, offset: float, a: float = -0.75) -> np.ndarray:
    def kernel(t):
        t = np.abs(t)
        return np.where(
            t <= 1,
            (a + 2) * t**3 - (a + 3) * t**2 + 1,
            np.where(t < 2, a * t**3 - 5 * a * t**2 + 8 * a * t - 4 * a, 0.0),
        )

    x = np.moveaxis(x, axis, 0)
    n_in = x.shape[0]
    out = np.zeros((n_out,) + x.shape[1:])
    for o in range(n_out):
        src = (o + 0.5) * n_in / (n_out + offset) - 0.5
        base = int(np.floor(src))
        for j in range(base - 1, base + 3):
            out[o] += kernel(src - j) * x[min(max(j, 0), n_in - 1)]
    return np.moveaxis(out, 0, axis)


# --- DINOv2 checkpoint layout -------------------------------------------------------------------


@pytest.fixture(scope="module")
def vits_and_state_dict():
    return _cached_vits(), synthetic_dinov2_state_dict()


def test_synthetic_dinov2_state_dict_loads_strictly_into_both_branches(vits_and_state_dict, tmp_path):
    model, sd = vits_and_state_dict
    assert sd["pos_embed"].shape == (1, 1370, 384)
    path = tmp_path / "dinov2_vits14_pretrain.pth"
    torch.save(sd, path)
    keys = load_dinov2(model, path)
    assert set(keys) == set(sd)
    for branch in (model.encoder.rgb, model.encoder.depth):
        own = branch.state_dict()
        for k, v in sd.items():
            assert torch.equal(own[k], v), k
    # A loaded model still runs, and the two branches are independent copies.
    assert model.encoder.rgb.cls_token.data_ptr() != model.encoder.depth.cls_token.data_ptr()
    out = model(torch.randn(1, 3, 28, 28), torch.randn(1, 3, 28, 28))
    assert torch.isfinite(out["depth"]).all()


def test_a_wrong_key_or_shape_fails_loudly(vits_and_state_dict):
    model, sd = vits_and_state_dict
    renamed = dict(sd)
    renamed["blocks.0.attn.qkv.weights"] = renamed.pop("blocks.0.attn.qkv.weight")
    with pytest.raises(KeyError, match="qkv.weights"):
        load_dinov2(model, renamed)
    missing = {k: v for k, v in sd.items() if k != "blocks.11.ls2.gamma"}
    with pytest.raises(KeyError, match="missing.*blocks.11.ls2.gamma"):
        load_dinov2(model, missing)
    bad_shape = dict(sd, pos_embed=torch.zeros(1, 1 + 16 * 16, 384))
    with pytest.raises(ValueError, match="pos_embed"):
        load_dinov2(model, bad_shape)
    with_registers = dict(sd, register_tokens=torch.zeros(1, 4, 384))
    with pytest.raises(KeyError, match="num_register_tokens=4"):
        load_dinov2(model, with_registers)
    vitb = synthetic_dinov2_state_dict(embed_dim=768, depth=1)
    with pytest.raises((KeyError, ValueError)):
        load_dinov2(model, vitb)


def test_register_variant_loads_and_inserts_registers_after_positions():
    cfg = ViTConfig(embed_dim=384, depth=1, num_heads=6, num_register_tokens=4)
    branch = ViTBranch(cfg)
    sd = synthetic_dinov2_state_dict(depth=1, num_register_tokens=4)
    load_dinov2(branch, sd)
    tokens, grid = branch.tokens(torch.zeros(1, 3, 28, 42))
    assert grid == (2, 3)
    assert tokens.shape == (1, 1 + 4 + 6, 384)
    torch.testing.assert_close(tokens[0, 1:5], sd["register_tokens"][0])  # no position added
    torch.testing.assert_close(tokens[0, 0], sd["cls_token"][0, 0] + sd["pos_embed"][0, 0])


# --- decoder --------------------------------------------------------------------------------------


def test_transposed_conv_upsampling_starts_nearest_like():
    up = Upsample2x(6, 4).up
    x = torch.randn(1, 6, 5, 7)
    y = up(x)
    expected = F.conv2d(
        F.interpolate(x, scale_factor=2, mode="nearest"), up.weight[:, :, :1, :1].transpose(0, 1), up.bias
    )
    torch.testing.assert_close(y, expected, atol=1e-5, rtol=1e-5)


def test_view_plane_uv_spans_the_half_diagonal():
    uv = view_plane_uv(48, 64, 64 / 48)
    assert uv.shape == (1, 2, 48, 64)
    span_u, span_v = (64 / 48) / (1 + (64 / 48) ** 2) ** 0.5, 1 / (1 + (64 / 48) ** 2) ** 0.5
    torch.testing.assert_close(uv[0, 0, 0, -1], torch.tensor(span_u * 63 / 64))
    torch.testing.assert_close(uv[0, 1, -1, 0], torch.tensor(span_v * 47 / 48))
    torch.testing.assert_close(uv.mean(dim=(2, 3)), torch.zeros(1, 2), atol=1e-6, rtol=0)


def test_mixed_precision_autocast_gives_finite_float32_outputs():
    model = build_model("dtof_tiny").eval()
    with torch.inference_mode(), torch.autocast("cpu", dtype=torch.bfloat16):
        out = model(torch.randn(1, 3, 28, 42), torch.randn(1, 3, 28, 42))
    assert out["depth"].dtype == torch.float32
    assert torch.isfinite(out["depth"]).all() and torch.isfinite(out["mask_logits"]).all()


def test_bench_model_cli_prints_one_json_line_per_model(capsys):
    from dtof.cli import main

    argv = ["bench", "model", "--models", "dtof_tiny", "dtof_tiny", "--size", "28x42", "--repeats", "2"]
    assert main(argv + ["--warmup", "0", "--depth-tokens", "4", "--in-process", "--threads", "1"]) == 0
    out = capsys.readouterr().out.splitlines()
    lines = [json.loads(line) for line in out if line.startswith("{")]
    assert len(lines) == 2
    for r in lines:
        assert r["model"] == "dtof_tiny" and r["size"] == "28x42" and r["dtype"] == "fp32"
        assert r["latency_ms"] > 0 and r["latency_min_ms"] <= r["latency_ms"]
        assert r["peak_mem_mb"] >= 0 and r["params_m"] == pytest.approx(1.65, abs=0.01)
        assert r["gflops"] > 0
    (ratio,) = [line for line in out if line.startswith("latency ")]
    assert ratio.startswith("latency dtof_tiny / dtof_tiny: median ") and "(GFLOP 1.000)" in ratio


def test_bench_model_profile_splits_the_forward_pass_into_its_stages(capsys):
    from dtof.cli import main
    from trainer.bench_model import BenchSettings, stage_profile
    from trainer.models.stages import STAGES

    s = BenchSettings(model="dtof_tiny", height=28, width=42, depth_tokens=4, warmup=0, threads=1)
    prof = stage_profile(["dtof_tiny", "depth_prompting"], s, rounds=1)
    for name, stages in prof.items():
        expected = [v for k, v in STAGES.items() if k != "guidance"]  # no model here has guidance cues
        assert list(stages) == [*expected, "other", "total"], name
        assert all(v >= 0 for v in stages.values())
        assert sum(v for k, v in stages.items() if k != "total") == pytest.approx(stages["total"], rel=0.02)
        assert stages["encoder.attention"] > 0 and stages["decoder.scales"] > 0
    argv = ["bench", "model", "--models", "dtof_tiny", "--size", "28x42", "--repeats", "1", "--warmup", "0"]
    assert main(argv + ["--depth-tokens", "4", "--in-process", "--threads", "1", "--profile"]) == 0
    table = capsys.readouterr().out.splitlines()
    header = next(i for i, line in enumerate(table) if line.startswith("stage (ms per pass)"))
    assert [line.split()[0] for line in table[header + 1 :]] == list(prof["dtof_tiny"])


@pytest.mark.slow
def test_tiny_model_overfits_one_scene_through_the_full_pipeline():
    # preprocess -> model -> denormalise -> paper loss -> AdamW: the relative error must fall
    # several-fold, which fails if any stage breaks the gradient path or the de-normalisation.
    from trainer.losses import depth_completion_loss
    from trainer.preprocess import denormalize, normalize_image, prepare_depth

    torch.manual_seed(0)
    model = build_model("dtof_tiny")
    opt = torch.optim.AdamW(
        [
            {"params": model.encoder_parameters(), "lr": 3e-4},
            {"params": model.decoder_parameters(), "lr": 1e-3},
        ]
    )
    H, W = 56, 70
    v, u = torch.meshgrid(torch.arange(H).float(), torch.arange(W).float(), indexing="ij")
    gt = (1.0 + 2.5 * v / H + 0.5 * torch.sin(u / 8)).view(1, 1, H, W)
    image = normalize_image((gt / gt.max()).expand(1, 3, H, W))
    valid = torch.ones_like(gt, dtype=torch.bool)
    valid[..., :6, :] = False
    sparse = torch.zeros_like(gt)
    sparse[..., ::8, ::8] = gt[..., ::8, ::8]
    K = torch.tensor([[60.0, 0, 34.5], [0, 60.0, 27.5], [0, 0, 1]])
    depth = prepare_depth(sparse, (H, W))
    rel = []
    for step in range(60):
        out = model(image, depth.input)
        pred = denormalize(out["depth"], depth.alpha, depth.beta)
        total, _ = depth_completion_loss(
            pred, out["mask_logits"], gt, valid, K, torch.Generator().manual_seed(step)
        )
        opt.zero_grad()
        total.backward()
        opt.step()
        rel.append(float(((pred.detach() - gt).abs() / gt)[valid].mean()))
    assert min(rel[-5:]) < 0.1 * rel[0]  # measured: 0.49 -> 0.017


def test_fast_path_never_materialises_the_joint_mask_or_logits():
    from torch.utils._python_dispatch import TorchDispatchMode

    class ShapeRecorder(TorchDispatchMode):
        def __init__(self):
            super().__init__()
            self.shapes = []

        def __torch_dispatch__(self, func, types, args=(), kwargs=None):
            out = func(*args, **(kwargs or {}))
            for t in out if isinstance(out, (tuple, list)) else (out,):
                if isinstance(t, torch.Tensor):
                    self.shapes.append(tuple(t.shape))
            return out

    enc = build_model("dtof_tiny").encoder.eval()
    image, depth = torch.randn(1, 3, 14 * 6, 14 * 8), torch.randn(1, 3, 14 * 4, 14 * 5)
    n_img, n_dep = 1 + 6 * 8, 1 + 4 * 5
    recorder = ShapeRecorder()
    with torch.no_grad(), recorder:
        enc(image, depth)
    joint = n_img + n_dep
    assert recorder.shapes  # the recorder saw the forward
    for shape in recorder.shapes:
        assert shape[-2:] not in ((joint, joint), (n_img, joint), (n_img, n_img), (n_dep, n_dep)), shape
    # the explicit reference does build them, so the check above can fail
    recorder = ShapeRecorder()
    q = torch.randn(1, 3, n_img, 32)
    d = torch.randn(1, 3, n_dep, 32)
    with recorder:
        masked_joint_attention_reference((q, q, q), (d, d, d))
    assert (joint, joint) in {s[-2:] for s in recorder.shapes}


def test_masked_attention_costs_at_most_1p3x_depth_prompting_in_flops():
    # Load-independent counterpart of the latency target (476x630, 1530 image / 1000 depth tokens).
    from trainer.bench_model import BenchSettings, forward_gflops

    ours = forward_gflops(BenchSettings(model="dtof_vits", height=476, width=630, depth_tokens=1000))
    prompt = forward_gflops(BenchSettings(model="depth_prompting", height=476, width=630, depth_tokens=1000))
    joint = forward_gflops(BenchSettings(model="joint_attention", height=476, width=630, depth_tokens=1000))
    assert prompt < ours < joint  # masked attention skips the depth->image block of joint attention
    assert ours / prompt <= 1.3
