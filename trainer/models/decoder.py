"""MoGe-2-style multi-scale DPT decoder (paper section 3.3).

Image-branch features of the tapped blocks (after the final norm, at the token grid) are projected
by 1x1 convolutions to the first width and summed. A conv stack then runs over five scales, the
token grid and four successive 2x upsamplings, with residual widths 384, 256, 64, 32, 16 (the
paper's reduction of MoGe-2's widths). At every scale a normalised view-plane UV map (2 channels)
enters: concatenated at the first scale, added through a 1x1 conv at the others. Upsampling is a
2x2 stride-2 transposed convolution initialised nearest-like (the four taps equal), followed by a
3x3 convolution. Two separate heads read the last scale: the normalised depth D_hat and the mask
logits; both are resized bilinearly to the image size.

Normalisation (``norm``), where MoGe-2's residual blocks have it: ``"moge2"`` puts a layer norm
(GroupNorm with one group) before the first activation and a group norm before the second, with
``norm_groups(C)`` groups: MoGe-2's C // 32 groups, floored at 1 and lowered to a divisor of C, so
that the 64-, 32- and 16-channel scales work (MoGe-2's C // 32 is 0 groups at 16 channels). ``"none"``
is the layout of config version 1 (no normalisation layers). ``head_blocks`` residual blocks of
the last width give each head its own trunk (MoGe-2: separate heads for points and mask); 0 is the
version-1 layout where both heads are a conv3x3-ReLU-conv1x1 on the shared last scale.

The depth-prompting ablation (PromptDA-like) adds the depth branch's features, projected by
zero-initialised 1x1 convolutions and resized to the image token grid, into the neck (the first
scale), the only place depth enters in that variant.
"""

from __future__ import annotations

import torch
import torch.nn.functional as F
from torch import nn
from torch.profiler import record_function

from frameio.errors import ConfigError
from trainer.models.stages import STAGES


def view_plane_uv(height: int, width: int, aspect: float, device=None, dtype=torch.float32) -> torch.Tensor:
    """(1, 2, height, width) UV of pixel centres on the view plane, normalised by the half diagonal.

    aspect = image width / height (of the original image, not of this feature map), so that the
    UV maps of all scales span the same extent: u in +-aspect/sqrt(1+aspect^2), v in +-1/sqrt(1+aspect^2),
    at pixel centres.
    """
    span_u = aspect / (1.0 + aspect**2) ** 0.5
    span_v = 1.0 / (1.0 + aspect**2) ** 0.5
    u = (torch.arange(width, device=device, dtype=dtype) + 0.5) / width * 2.0 - 1.0
    v = (torch.arange(height, device=device, dtype=dtype) + 0.5) / height * 2.0 - 1.0
    vv, uu = torch.meshgrid(v * span_v, u * span_u, indexing="ij")
    return torch.stack([uu, vv], dim=0).unsqueeze(0)


DECODER_NORMS = ("none", "moge2")


def norm_groups(channels: int, channels_per_group: int = 32) -> int:
    """Groups of the hidden GroupNorm at ``channels``: ``channels // channels_per_group`` (MoGe-2),
    at least 1, lowered to the nearest divisor of ``channels`` (384 -> 12, 256 -> 8, 64 -> 2,
    32 -> 1, 16 -> 1)."""
    g = max(1, channels // channels_per_group)
    while channels % g:
        g -= 1
    return g


def _norm(kind: str, channels: int, layer: bool) -> nn.Module:
    if kind == "none":
        return nn.Identity()
    if kind != "moge2":
        raise ConfigError(f"decoder norm must be one of {DECODER_NORMS}, got {kind!r}")
    return nn.GroupNorm(1 if layer else norm_groups(channels), channels)


class ResidualConvBlock(nn.Module):
    """x + conv3x3(relu(norm2(conv3x3(relu(norm1(x)))))); norm1 a layer norm and norm2 a group norm
    with ``norm="moge2"`` (MoGe-2's block), both identities with ``norm="none"``."""

    def __init__(self, channels: int, norm: str = "none") -> None:
        super().__init__()
        self.norm1 = _norm(norm, channels, layer=True)
        self.conv1 = nn.Conv2d(channels, channels, 3, padding=1, padding_mode="replicate")
        self.norm2 = _norm(norm, channels, layer=False)
        self.conv2 = nn.Conv2d(channels, channels, 3, padding=1, padding_mode="replicate")

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return x + self.conv2(F.relu(self.norm2(self.conv1(F.relu(self.norm1(x))))))


class Upsample2x(nn.Module):
    """2x upsampling: transposed conv (kernel 2, stride 2, nearest-like init) then a 3x3 conv."""

    def __init__(self, in_channels: int, out_channels: int) -> None:
        super().__init__()
        self.up = nn.ConvTranspose2d(in_channels, out_channels, kernel_size=2, stride=2)
        with torch.no_grad():
            # All four taps equal: the layer starts as nearest upsampling followed by a 1x1 conv.
            self.up.weight[:] = self.up.weight[:, :, :1, :1].clone()
        self.conv = nn.Conv2d(out_channels, out_channels, 3, padding=1, padding_mode="replicate")

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return self.conv(self.up(x))


class Head(nn.Module):
    """[``blocks`` residual blocks of its own] -> conv3x3 -> ReLU -> conv1x1 to one channel."""

    def __init__(self, channels: int, bias: float = 0.0, blocks: int = 0, norm: str = "none") -> None:
        super().__init__()
        self.blocks = (
            nn.Sequential(*(ResidualConvBlock(channels, norm) for _ in range(blocks))) if blocks else None
        )
        self.conv1 = nn.Conv2d(channels, channels, 3, padding=1, padding_mode="replicate")
        self.conv2 = nn.Conv2d(channels, 1, 1)
        nn.init.constant_(self.conv2.bias, bias)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        if self.blocks is not None:
            x = self.blocks(x)
        return self.conv2(F.relu(self.conv1(x)))


class GuidanceStem(nn.Module):
    """Full-resolution inputs -> (features added at the decoder's last scale, a direct D_hat term).

    conv3x3 -> ReLU -> conv3x3 -> ReLU (16 hidden channels, a receptive field of 5 px at the input
    resolution: the neighbouring samples of a ~500-point input at 128x96); a 1x1 conv gives the
    features, and a zero-initialised 3x3 conv over the hidden channels and the raw inputs gives a
    direct additive D_hat term. The direct path lets the small interpolation cues (differences of
    order 0.01 in Z_hat units) reach the output without competing with the token features, whose
    random-init activations are an order of magnitude larger."""

    def __init__(self, in_channels: int, out_channels: int, hidden: int = 16) -> None:
        super().__init__()
        self.net = nn.Sequential(
            nn.Conv2d(in_channels, hidden, 3, padding=1, padding_mode="replicate"),
            nn.ReLU(),
            nn.Conv2d(hidden, hidden, 3, padding=1, padding_mode="replicate"),
            nn.ReLU(),
        )
        self.features = nn.Conv2d(hidden, out_channels, 1)
        self.direct = nn.Conv2d(hidden + in_channels, 1, 3, padding=1, padding_mode="replicate")
        nn.init.zeros_(self.direct.weight)
        nn.init.zeros_(self.direct.bias)

    def forward(self, x: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        h = self.net(x)
        return self.features(h), self.direct(torch.cat([h, x], dim=1))


def _resized(x: torch.Tensor, hw: tuple[int, int]) -> torch.Tensor:
    """``x`` (B, C, h, w) bilinearly at ``hw`` (antialiased when shrinking); unchanged at that size."""
    if tuple(x.shape[-2:]) == tuple(hw):
        return x
    shrink = x.shape[-2] > hw[0] or x.shape[-1] > hw[1]
    return F.interpolate(x, size=tuple(hw), mode="bilinear", align_corners=False, antialias=shrink)


class DPTDecoder(nn.Module):
    """Multi-scale conv decoder from tapped ViT features to (normalised depth, mask logits)."""

    def __init__(
        self,
        in_dim: int,
        num_taps: int,
        widths: tuple[int, ...] = (384, 256, 64, 32, 16),
        prompt_dim: int | None = None,
        num_res_blocks: int = 1,
        guidance_channels: int = 0,
        zero_init_depth: bool = False,
        norm: str = "none",
        head_blocks: int = 0,
    ) -> None:
        """guidance_channels > 0: a :class:`GuidanceStem` for that many full-resolution input
        channels; zero_init_depth: the depth head starts at exactly 0 (residual prediction);
        norm: ``DECODER_NORMS``; head_blocks: residual blocks of each head's own trunk."""
        super().__init__()
        if len(widths) < 1:
            raise ConfigError("DPTDecoder: widths must not be empty")
        if norm not in DECODER_NORMS:
            raise ConfigError(f"DPTDecoder: norm must be one of {DECODER_NORMS}, got {norm!r}")
        if head_blocks < 0:
            raise ConfigError(f"DPTDecoder: head_blocks must be >= 0, got {head_blocks}")
        self.widths = tuple(int(w) for w in widths)
        self.projections = nn.ModuleList(nn.Conv2d(in_dim, self.widths[0], 1) for _ in range(num_taps))
        if prompt_dim is not None:
            self.prompt_projections = nn.ModuleList(
                nn.Conv2d(prompt_dim, self.widths[0], 1) for _ in range(num_taps)
            )
            for conv in self.prompt_projections:  # zero-init: training starts from the RGB-only decoder
                nn.init.zeros_(conv.weight)
                nn.init.zeros_(conv.bias)
        else:
            self.prompt_projections = None
        self.input0 = nn.Conv2d(self.widths[0] + 2, self.widths[0], 1)
        self.uv_inputs = nn.ModuleList(nn.Conv2d(2, w, 1) for w in self.widths[1:])
        self.upsamplers = nn.ModuleList(Upsample2x(a, b) for a, b in zip(self.widths[:-1], self.widths[1:]))
        self.res_blocks = nn.ModuleList(
            nn.Sequential(*(ResidualConvBlock(w, norm) for _ in range(num_res_blocks))) for w in self.widths
        )
        # D_hat of the measured range is in [0, 1]
        self.depth_head = Head(self.widths[-1], bias=0.5, blocks=head_blocks, norm=norm)
        if zero_init_depth:
            nn.init.zeros_(self.depth_head.conv2.weight)
            nn.init.zeros_(self.depth_head.conv2.bias)
        self.guidance = GuidanceStem(guidance_channels, self.widths[-1]) if guidance_channels else None
        self.mask_head = Head(self.widths[-1], bias=0.0, blocks=head_blocks, norm=norm)
        # Channels-last convolution weights make every feature map of the decoder NHWC: oneDNN's
        # kernels for the 16- to 64-channel scales at up to 544x720 are faster that way (decoder
        # 1.55 -> 1.25 s best of five at 476x630 on 2 cores; docs/benchmarks.md), and cuDNN's
        # tensor-core kernels prefer it. The outputs move by ~1e-6 (summation order).
        self.to(memory_format=torch.channels_last)

    def _neck(self, features: list[torch.Tensor], prompt_features: list[torch.Tensor] | None) -> torch.Tensor:
        """The tapped maps projected to the first width and summed (and, prompting, the depth maps
        through their zero-initialised projections, resized to the image token grid)."""
        x = sum(proj(f) for proj, f in zip(self.projections, features))
        if self.prompt_projections is not None:
            if prompt_features is None or len(prompt_features) != len(self.prompt_projections):
                raise ValueError("DPTDecoder: the prompting decoder needs one depth feature map per tap")
            gh, gw = int(x.shape[-2]), int(x.shape[-1])
            for proj, f in zip(self.prompt_projections, prompt_features):
                p = proj(f)
                if p.shape[-2:] != (gh, gw):
                    p = F.interpolate(p, size=(gh, gw), mode="bilinear", align_corners=False)
                x = x + p
        return x

    def forward(
        self,
        features: list[torch.Tensor],
        out_hw: tuple[int, int],
        prompt_features: list[torch.Tensor] | None = None,
        guidance: torch.Tensor | None = None,
    ) -> dict[str, torch.Tensor]:
        """features: tapped maps (B, in_dim, gh, gw); out_hw: image (H, W) the outputs are resized to;
        prompt_features: depth-branch maps (any grid), only for the prompting variant;
        guidance: (B, guidance_channels, H, W) full-resolution inputs, only with a guidance stem."""
        if (guidance is None) != (self.guidance is None):
            raise ValueError("DPTDecoder: guidance input given without a guidance stem, or missing for one")
        if len(features) != len(self.projections):
            raise ValueError(
                f"DPTDecoder: expected {len(self.projections)} feature maps, got {len(features)}"
            )
        with record_function(STAGES["neck"]):
            x = self._neck(features, prompt_features)
            gh, gw = int(x.shape[-2]), int(x.shape[-1])
            direct = None
            if self.guidance is not None:
                g_feat, direct = self.guidance(guidance.to(x.dtype))
            aspect = out_hw[1] / out_hw[0]
            uv = view_plane_uv(gh, gw, aspect, device=x.device, dtype=x.dtype)
            x = self.input0(torch.cat([x, uv.expand(x.shape[0], -1, -1, -1)], dim=1))
            x = self.res_blocks[0](x)
        with record_function(STAGES["scales"]):
            for i, (up, uv_in) in enumerate(zip(self.upsamplers, self.uv_inputs), start=1):
                x = up(x)
                uv = view_plane_uv(int(x.shape[-2]), int(x.shape[-1]), aspect, device=x.device, dtype=x.dtype)
                x = x + uv_in(uv)
                if self.guidance is not None and i == len(self.upsamplers):
                    x = x + _resized(g_feat, tuple(x.shape[-2:]))
                x = self.res_blocks[i](x)
        with record_function(STAGES["heads"]):
            out = torch.cat([self.depth_head(x), self.mask_head(x)], dim=1)
        with record_function(STAGES["output"]):
            if out.shape[-2:] != tuple(out_hw):
                out = F.interpolate(out, size=tuple(out_hw), mode="bilinear", align_corners=False)
            depth = out[:, :1]
            if direct is not None:
                if direct.shape[-2:] != tuple(out_hw):
                    direct = F.interpolate(direct, size=tuple(out_hw), mode="bilinear", align_corners=False)
                depth = depth + direct
        return {"depth": depth, "mask_logits": out[:, 1:]}


__all__ = [
    "DECODER_NORMS",
    "DPTDecoder",
    "GuidanceStem",
    "Head",
    "ResidualConvBlock",
    "Upsample2x",
    "norm_groups",
    "view_plane_uv",
]
