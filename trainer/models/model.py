"""The depth-guided dual-branch model: two DINOv2-layout ViTs with masked joint attention in every
block, and the MoGe-2-style DPT decoder on the image branch (paper sections 3.2 and 3.3)."""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass

import torch
import torch.nn.functional as F
from torch import nn
from torch.profiler import record_function

from frameio.errors import ConfigError
from trainer.models.attention import FUSION_MODES, joint_attention
from trainer.models.decoder import DECODER_NORMS, DPTDecoder
from trainer.models.stages import STAGES
from trainer.models.vit import ViTBranch, ViTConfig
from trainer.preprocess import DEPTH_FILLS, DEPTH_NORMS


@dataclass(frozen=True)
class DtofModelConfig(ViTConfig):
    """Architecture of a depth-completion model; JSON-able (flat) via ``as_dict``.

    The fields of :class:`~trainer.models.vit.ViTConfig` (``embed_dim``, ``depth``, ``num_heads``,
    ``mlp_ratio``, ``patch_size``, ``pos_grid``, ``pos_interp_offset``, ``num_register_tokens``,
    ``layerscale_init``, ``in_chans``) are inherited: both branches share that layout (``in_chans``
    must stay 3: RGB, and the 3-channel depth input). The fields below are the model's own."""

    name: str = "dtof_vits"
    """Registry name this configuration was built from."""
    taps: tuple[int, ...] = (5, 11)
    """Block indices whose (final-normed) image tokens feed the decoder; "layers 6 and 12" = (5, 11)."""
    decoder_widths: tuple[int, ...] = (384, 256, 64, 32, 16)
    """Residual widths of the decoder's scales, token grid first; each later scale is 2x larger."""
    fusion: str = "masked"
    """Encoder fusion: "masked" (paper), "joint" (no directional mask) or "prompt" (independent
    branches, depth features added into the decoder neck as PromptDA)."""
    default_rgb_tokens: int | None = None
    """Token count of the image grid when the caller gives none (None = from the input size)."""
    default_depth_tokens: int | None = None
    """Token count of the depth grid when the caller gives none (None = from the input size)."""
    residual_depth: bool = False
    """Predict D_hat as a correction of the nearest-filled input: ``D_hat = head + Z_hat_filled``
    (the depth input's first channel mapped back to [0, 1]), with the depth head zero-initialised so
    that the untrained model equals nearest-neighbour fill. Not in the paper; for from-scratch
    training of small models (``dtof_tiny`` in the demo), where a ViT without DINOv2 weights must
    otherwise learn to route sparse depth through the attention before it can use it at all."""
    guidance: bool = False
    """Also feed the full-resolution inputs into the decoder's last scale through a small conv stack
    (``decoder.GuidanceStem``): ImageNet-normalised RGB, the 3-channel depth input and, per scale of
    ``GUIDANCE_SIGMAS_PX``, a weight-free normalised convolution of the sparse Z_hat (Gaussian
    weighted mean of the measurements, as its difference to the nearest-filled Z_hat) and its
    weight sum (see :func:`smooth_cues`). Not in the paper; the token grid is 14x coarser than the
    image, and at the demo's 128x96 with ~500 points the samples are ~5 px apart, finer than
    anything the tokens can express; the smooth cues let a small model learn where to interpolate
    between samples rather than copy the nearest one."""
    decoder_norm: str = "moge2"
    """Decoder normalisation (``decoder.DECODER_NORMS``): "moge2" = layer norm + group norm in every
    residual block as MoGe-2, with group counts that work at 16 channels; "none" = config version 1."""
    head_blocks: int = 1
    """Residual blocks in each of the two heads' own trunks (depth, mask); 0 = config version 1
    (both heads a conv3x3-ReLU-conv1x1 on the shared last scale)."""
    depth_resize: str = "pool"
    """How the depth input reaches its token grid: "pool" = filled depth by nearest, validity by
    (adaptive) max-pooling when shrinking, so every token whose area holds a measurement stays
    marked; "bilinear" = config version 1 (all channels bilinear, antialiased: blurs validity)."""
    depth_norm: str = "minmax"
    """Log-depth normalisation of the input (``preprocess.DEPTH_NORMS``): "minmax" = the paper's
    Zmin / Zmax; "robust" = quantiles ``preprocess.ROBUST_QUANTILE`` / 1 - that, so a few outliers
    do not stretch the range (they saturate at -1 / 1 in the input channel)."""
    depth_fill: str = "nearest"
    """How the depth input is filled between measurements (``preprocess.DEPTH_FILLS``): "nearest" =
    the paper; "linear" = Delaunay linear interpolation (nearest outside the convex hull). With
    ``residual_depth`` the filled depth is the base the head corrects, so an untrained model
    outputs linear interpolation (docs/model.md)."""
    config_version: int = 2
    """Layout version of this configuration (``CONFIG_VERSION``); older dicts are migrated by
    :func:`migrate_config`."""

    def __post_init__(self) -> None:
        super().__post_init__()  # the branch layout (dims divisible, grid sizes >= 1, ...)
        if self.in_chans != 3:
            raise ConfigError(
                f"DtofModelConfig: in_chans must be 3 (RGB and the 3-channel depth input), "
                f"got {self.in_chans}"
            )
        object.__setattr__(self, "taps", tuple(int(t) for t in self.taps))
        object.__setattr__(self, "decoder_widths", tuple(int(w) for w in self.decoder_widths))
        if self.fusion not in ("masked", "joint", "prompt"):
            raise ConfigError(
                f"DtofModelConfig: fusion must be 'masked', 'joint' or 'prompt', got {self.fusion!r}"
            )
        if self.config_version != CONFIG_VERSION:
            raise ConfigError(
                f"DtofModelConfig: config_version {self.config_version} is not this code's "
                f"{CONFIG_VERSION}; pass the dict through migrate_config first"
            )
        if self.decoder_norm not in DECODER_NORMS:
            raise ConfigError(
                f"DtofModelConfig: decoder_norm must be one of {DECODER_NORMS}, got {self.decoder_norm!r}"
            )
        if self.depth_resize not in ("pool", "bilinear"):
            raise ConfigError(
                f"DtofModelConfig: depth_resize must be 'pool' or 'bilinear', got {self.depth_resize!r}"
            )
        if self.depth_norm not in DEPTH_NORMS:
            raise ConfigError(
                f"DtofModelConfig: depth_norm must be one of {DEPTH_NORMS}, got {self.depth_norm!r}"
            )
        if self.depth_fill not in DEPTH_FILLS:
            raise ConfigError(
                f"DtofModelConfig: depth_fill must be one of {DEPTH_FILLS}, got {self.depth_fill!r}"
            )
        if int(self.head_blocks) < 0:
            raise ConfigError(f"DtofModelConfig: head_blocks must be >= 0, got {self.head_blocks}")
        if not self.taps or any(not 0 <= t < self.depth for t in self.taps):
            raise ConfigError(f"DtofModelConfig: taps {self.taps} must be block indices in [0, {self.depth})")

    def vit_config(self) -> ViTConfig:
        """The layout of one branch (the inherited fields)."""
        return ViTConfig(**{f.name: getattr(self, f.name) for f in dataclasses.fields(ViTConfig)})

    def as_dict(self) -> dict:
        d = dataclasses.asdict(self)
        d["taps"] = list(self.taps)
        d["decoder_widths"] = list(self.decoder_widths)
        return d


CONFIG_VERSION = 2
"""Current layout version of ``DtofModelConfig``. Version 1 (configs without ``config_version``,
e.g. the demo checkpoints before issue 17) had no decoder normalisation, heads directly on the
shared last scale, and bilinear resizing of the depth input."""
LEGACY_FIELDS: dict[int, dict] = {
    1: {"decoder_norm": "none", "head_blocks": 0, "depth_resize": "bilinear", "depth_norm": "minmax"},
}
"""Per old version: the values of the fields added since, as that version behaved."""


def migrate_config(config: dict) -> dict:
    """A stored model config dict at this code's ``CONFIG_VERSION``.

    Version-1 dicts get the ``LEGACY_FIELDS`` (so they rebuild their own layout); a dict of the
    current version is returned as is. A dict of a newer version is kept when every key is known
    to this code (the layout is compatible) and refused otherwise, naming the unknown keys."""
    d = dict(config)
    version = int(d.get("config_version", 1))
    known = {f.name for f in dataclasses.fields(DtofModelConfig)}
    if version > CONFIG_VERSION:
        unknown = sorted(set(d) - known)
        if unknown:
            raise ConfigError(
                f"model config version {version} is newer than this code ({CONFIG_VERSION}) and has "
                f"keys it does not know: {', '.join(unknown)}"
            )
    for v in range(version, CONFIG_VERSION):
        for k, val in LEGACY_FIELDS.get(v, {}).items():
            d.setdefault(k, val)
    d["config_version"] = CONFIG_VERSION
    return d


GUIDANCE_SIGMAS_PX: tuple[float, ...] = (1.5, 3.0)
"""Gaussian sigmas (pixels of the depth input) of the normalised-convolution guidance cues."""
CUE_GAIN = 10.0
"""Gain on the ``nc - filled`` cues: their natural size is ~0.01 Z_hat units; x10 brings them to the
order of the other inputs, so that Adam-sized steps on the weights reading them are not tiny."""


def _gaussian_blur(x: torch.Tensor, sigma: float) -> torch.Tensor:
    """Separable Gaussian blur of (B, C, H, W), zero padding (so weight sums fall at the border)."""
    r = max(1, int(math.ceil(3 * sigma)))
    t = torch.arange(-r, r + 1, device=x.device, dtype=x.dtype)
    k = torch.exp(-0.5 * (t / sigma) ** 2)
    k = k / k.sum()
    C = x.shape[1]
    x = F.conv2d(x, k.view(1, 1, 1, -1).expand(C, 1, 1, -1), padding=(0, r), groups=C)
    return F.conv2d(x, k.view(1, 1, -1, 1).expand(C, 1, -1, 1), padding=(r, 0), groups=C)


def smooth_cues(depth_input: torch.Tensor, sigmas: tuple[float, ...] = GUIDANCE_SIGMAS_PX) -> torch.Tensor:
    """Weight-free interpolation cues from ``DepthInput.input`` (B, 3, H, W) -> (B, 2 * len(sigmas), H, W).

    Per sigma: ``CUE_GAIN * (nc - filled)`` (normalised convolution of the measured Z_hat minus the
    nearest-filled Z_hat, both in Z_hat units, 0 where no measurement is within reach) and
    ``weight`` (the Gaussian weight sum of the measurements, 0..1, a local density)."""
    filled = 0.5 * (depth_input[:, :1] + 1.0)
    valid = (depth_input[:, 2:3] > 0).to(depth_input.dtype)
    out = []
    for s in sigmas:
        num = _gaussian_blur(filled * valid, s)
        den = _gaussian_blur(valid, s)
        nc = torch.where(den > 1e-4, num / den.clamp_min(1e-4), filled)
        out += [CUE_GAIN * (nc - filled), den]
    return torch.cat(out, dim=1)


def token_grid(hw: tuple[int, int], tokens: int | None, patch_size: int) -> tuple[int, int]:
    """Token grid (gh, gw) for an input of size hw: about ``tokens`` tokens with the aspect kept,
    or, with tokens None, round(H / patch), round(W / patch) (at least 1 x 1)."""
    H, W = hw
    if tokens is None:
        return max(1, round(H / patch_size)), max(1, round(W / patch_size))
    if tokens < 1:
        raise ConfigError(f"token count must be >= 1, got {tokens}")
    gh = max(1, round(math.sqrt(tokens * H / W)))
    gw = max(1, round(math.sqrt(tokens * W / H)))
    return gh, gw


def resize_to_grid(x: torch.Tensor, grid: tuple[int, int], patch_size: int) -> torch.Tensor:
    """Resize (B, C, H, W) bilinearly (antialiased when shrinking) to (gh * patch, gw * patch)."""
    size = (grid[0] * patch_size, grid[1] * patch_size)
    if tuple(x.shape[-2:]) == size:
        return x
    shrink = size[0] < x.shape[-2] or size[1] < x.shape[-1]
    return F.interpolate(x, size=size, mode="bilinear", align_corners=False, antialias=shrink)


def resize_depth_to_grid(depth_input: torch.Tensor, grid: tuple[int, int], patch_size: int) -> torch.Tensor:
    """Resize ``DepthInput.input`` (B, 3, h, w) to (gh * patch, gw * patch) without blurring it.

    Channels 0-1 (nearest-filled Z_hat) by nearest neighbour; channel 2 (validity, -1 / 1) by
    adaptive max-pooling when a dimension shrinks (output pixel i covers input rows
    floor(i h / H) .. ceil((i + 1) h / H) - 1, so every input pixel is in some window and every
    token whose area holds a measurement keeps a marked pixel), by nearest when it grows."""
    size = (grid[0] * patch_size, grid[1] * patch_size)
    if tuple(depth_input.shape[-2:]) == size:
        return depth_input
    z = F.interpolate(depth_input[:, :2], size=size, mode="nearest-exact")
    v = depth_input[:, 2:3]
    h, w = int(v.shape[-2]), int(v.shape[-1])
    if size[0] < h or size[1] < w:
        # Pool to the smaller size per dimension first, then nearest to the exact target.
        pooled = (min(size[0], h), min(size[1], w))
        v = F.adaptive_max_pool2d(v, pooled)
    if tuple(v.shape[-2:]) != size:
        v = F.interpolate(v, size=size, mode="nearest-exact")
    return torch.cat([z, v], dim=1)


class DualViTEncoder(nn.Module):
    """Two isomorphic ViT branches (``rgb`` and ``depth``) run block by block with joint attention."""

    def __init__(self, cfg: DtofModelConfig) -> None:
        super().__init__()
        vit = cfg.vit_config()
        self.rgb = ViTBranch(vit)
        self.depth = ViTBranch(vit)
        self.attention_fusion = "none" if cfg.fusion == "prompt" else cfg.fusion
        assert self.attention_fusion in FUSION_MODES
        self.taps = cfg.taps

    def blocks(self, image: torch.Tensor, depth_input: torch.Tensor, n_blocks: int, update_last_depth: bool):
        """Run the first ``n_blocks`` joint blocks; yields (block index, image tokens, depth tokens,
        image grid, depth grid) after each. With ``update_last_depth`` False the depth tokens'
        own update in the last block is skipped (nothing reads it unless depth is tapped)."""
        with record_function(STAGES["tokens"]):
            t_img, g_img = self.rgb.tokens(image)
            t_dep, g_dep = self.depth.tokens(depth_input)
        for i in range(n_blocks):
            b_img, b_dep = self.rgb.blocks[i], self.depth.blocks[i]
            with record_function(STAGES["qkv"]):
                q_i, k_i, v_i = b_img.attn.heads(b_img.norm1(t_img))
                q_d, k_d, v_d = b_dep.attn.heads(b_dep.norm1(t_dep))
            with record_function(STAGES["attention"]):
                o_i, o_d = joint_attention(q_i, k_i, v_i, q_d, k_d, v_d, self.attention_fusion)
            with record_function(STAGES["mlp"]):
                t_img = b_img.attn_residual(t_img, o_i)
                if i < n_blocks - 1 or update_last_depth:
                    t_dep = b_dep.attn_residual(t_dep, o_d)
            yield i, t_img, t_dep, g_img, g_dep

    def forward(
        self, image: torch.Tensor, depth_input: torch.Tensor, return_depth_taps: bool = False
    ) -> tuple[list[torch.Tensor], list[torch.Tensor]]:
        """image, depth_input: already at patch-multiple sizes. Returns (image taps, depth taps);
        depth taps are filled only when asked for (the prompting variant)."""
        img_taps, dep_taps = [], []
        # Blocks after the last tap feed nothing; in the last tapped block the depth tokens' own
        # update feeds nothing either (image tokens read the depth keys/values entering the block).
        n_blocks = max(self.taps) + 1
        for i, t_img, t_dep, g_img, g_dep in self.blocks(image, depth_input, n_blocks, return_depth_taps):
            if i in self.taps:
                with record_function(STAGES["taps"]):
                    img_taps.append(self.rgb.patch_map(t_img, g_img))
                    if return_depth_taps:
                        dep_taps.append(self.depth.patch_map(t_dep, g_dep))
        return img_taps, dep_taps

    def token_outputs(
        self, image: torch.Tensor, depth_input: torch.Tensor
    ) -> tuple[torch.Tensor, torch.Tensor]:
        """Final-normed tokens (prefix + patches) of both branches after all blocks (tests, analysis)."""
        *_, (_, t_img, t_dep, _, _) = self.blocks(image, depth_input, len(self.rgb.blocks), True)
        return self.rgb.norm(t_img), self.depth.norm(t_dep)


class DtofDepthModel(nn.Module):
    """RGB + sparse-depth -> normalised depth D_hat and mask logits, at the image's resolution.

    ``forward(image, depth_input, *, rgb_tokens=None, depth_tokens=None)``:
    image (B, 3, H, W) ImageNet-normalised; depth_input (B, 3, h, w) = ``DepthInput.input``.
    Each is resized to a patch-14 grid of about the requested token count (aspect kept; None =
    ``config.default_*_tokens`` or the input's own size). Returns {"depth": (B, 1, H, W) D_hat,
    "mask_logits": (B, 1, H, W)}; metric depth is ``preprocess.denormalize(D_hat, alpha, beta)``.
    """

    def __init__(self, cfg: DtofModelConfig) -> None:
        super().__init__()
        self.cfg = cfg
        self.encoder = DualViTEncoder(cfg)
        self.decoder = DPTDecoder(
            cfg.embed_dim,
            len(cfg.taps),
            cfg.decoder_widths,
            prompt_dim=cfg.embed_dim if cfg.fusion == "prompt" else None,
            guidance_channels=6 + 2 * len(GUIDANCE_SIGMAS_PX) if cfg.guidance else 0,
            zero_init_depth=cfg.residual_depth,
            norm=cfg.decoder_norm,
            head_blocks=int(cfg.head_blocks),
        )
        for p in self.unused_parameters():
            p.requires_grad_(False)

    def unused_parameters(self) -> list[nn.Parameter]:
        """Parameters kept for the DINOv2 checkpoint layout that no output depends on: both
        ``mask_token``s (masked-image pretraining only), the blocks after the last tap and, unless the
        depth branch is tapped (prompting), the depth branch's last-block update (attn.proj, ls1,
        norm2, mlp, ls2) and final norm: image tokens read the depth keys/values *entering* that
        block. They are frozen (requires_grad False) so that optimisers and DDP never wait for their
        gradients; they still load and save with the state dict."""
        enc = self.encoder
        out = [enc.rgb.mask_token, enc.depth.mask_token]
        last = max(self.cfg.taps)
        for branch in (enc.rgb, enc.depth):
            for blk in branch.blocks[last + 1 :]:
                out.extend(blk.parameters())
        if self.cfg.fusion != "prompt":
            blk = enc.depth.blocks[last]
            for m in (blk.attn.proj, blk.ls1, blk.norm2, blk.mlp, blk.ls2, enc.depth.norm):
                out.extend(m.parameters())
        return out

    @property
    def config(self) -> dict:
        """JSON-able architecture; ``build_model(**model.config)`` rebuilds it."""
        return self.cfg.as_dict()

    def encoder_parameters(self) -> list[nn.Parameter]:
        """Trainable parameters of both ViT branches (the pretrained part; lower learning rate)."""
        return [p for p in self.encoder.parameters() if p.requires_grad]

    def decoder_parameters(self) -> list[nn.Parameter]:
        """Trainable parameters of the decoder (trained from scratch; higher learning rate)."""
        return [p for p in self.decoder.parameters() if p.requires_grad]

    def forward(
        self,
        image: torch.Tensor,
        depth_input: torch.Tensor,
        *,
        rgb_tokens: int | None = None,
        depth_tokens: int | None = None,
    ) -> dict[str, torch.Tensor]:
        if image.ndim != 4 or image.shape[1] != 3:
            raise ValueError(f"DtofDepthModel: image must be (B, 3, H, W), got {tuple(image.shape)}")
        if depth_input.ndim != 4 or depth_input.shape[1] != 3 or depth_input.shape[0] != image.shape[0]:
            raise ValueError(
                f"DtofDepthModel: depth_input must be (B={image.shape[0]}, 3, h, w), "
                f"got {tuple(depth_input.shape)}"
            )
        p = self.cfg.patch_size
        H, W = int(image.shape[-2]), int(image.shape[-1])  # python ints (also when traced for ONNX)
        rgb_tokens = self.cfg.default_rgb_tokens if rgb_tokens is None else rgb_tokens
        depth_tokens = self.cfg.default_depth_tokens if depth_tokens is None else depth_tokens
        with record_function(STAGES["resize"]):
            img = resize_to_grid(image, token_grid((H, W), rgb_tokens, p), p)
            h, w = int(depth_input.shape[-2]), int(depth_input.shape[-1])
            d_grid = token_grid((h, w), depth_tokens, p)
            if self.cfg.depth_resize == "pool":
                dep = resize_depth_to_grid(depth_input, d_grid, p)
            else:
                dep = resize_to_grid(depth_input, d_grid, p)
        prompt = self.cfg.fusion == "prompt"
        img_taps, dep_taps = self.encoder(img, dep, return_depth_taps=prompt)
        guidance = None
        if self.cfg.guidance:
            with record_function(STAGES["guidance"]):
                d_in = _to_size(depth_input, (H, W))
                guidance = torch.cat([image, d_in, smooth_cues(d_in)], dim=1)
        out = self.decoder(img_taps, (H, W), prompt_features=dep_taps if prompt else None, guidance=guidance)
        with record_function(STAGES["finish"]):
            if self.cfg.residual_depth:
                # Channel 0 of the depth input is 2 * Z_hat - 1 of the nearest-filled sensor depth.
                out["depth"] = out["depth"] + 0.5 * (_to_size(depth_input[:, :1], (H, W)) + 1.0)
            # contiguous: the decoder works channels-last, its callers expect plain (B, 1, H, W)
            return {k: v.float().contiguous() for k, v in out.items()}


def _to_size(x: torch.Tensor, hw: tuple[int, int]) -> torch.Tensor:
    """x (B, C, h, w) at (H, W): unchanged when it already is, else nearest (keeps filled values)."""
    if tuple(x.shape[-2:]) == tuple(hw):
        return x
    return F.interpolate(x, size=tuple(hw), mode="nearest-exact")


__all__ = [
    "CONFIG_VERSION",
    "GUIDANCE_SIGMAS_PX",
    "LEGACY_FIELDS",
    "DtofDepthModel",
    "DtofModelConfig",
    "DualViTEncoder",
    "migrate_config",
    "resize_depth_to_grid",
    "resize_to_grid",
    "smooth_cues",
    "token_grid",
]
