"""Masked joint attention between the image and the depth branch (paper section 3.2).

Both branches compute their own queries, keys and values (their own weights); the token sets are
concatenated, Q = [Q_I; Q_Z], K = [K_I; K_Z], V = [V_I; V_Z], and attention runs with the
directional mask G = [[1, 1], [0, 1]]: image queries see image and depth keys, depth queries see
depth keys only. The mask is applied as an attention mask (disallowed logits -> -inf before the
softmax); multiplying the logits by 0, as the paper's ``QK^T (.) G`` reads literally, would leave
the image values with weight exp(0) in the depth outputs and break the "depth is never corrupted
by RGB" property the paper states.

The fast path never builds the (N_I + N_Z)^2 mask: the mask's rows split into two unmasked
problems, so

    O_Z = softmax(Q_Z K_Z^T / sqrt(d)) V_Z
    O_I = softmax(Q_I [K_I; K_Z]^T / sqrt(d)) [V_I; V_Z]

are two plain ``F.scaled_dot_product_attention`` calls (flash / memory-efficient kernels apply).
``masked_joint_attention_reference`` is the explicit masked formula, kept for tests.

Fusion modes (``fusion`` argument):
- ``"masked"``: the paper's masked joint attention (above);
- ``"joint"``: joint attention without the mask (ablation): both query sets see all keys;
- ``"none"``: independent branches (each attends to itself), used by the depth-prompting ablation.
"""

from __future__ import annotations

import math

import torch
import torch.nn.functional as F

from frameio.errors import ConfigError

FUSION_MODES = ("masked", "joint", "none")


def joint_attention(
    q_img: torch.Tensor,
    k_img: torch.Tensor,
    v_img: torch.Tensor,
    q_dep: torch.Tensor,
    k_dep: torch.Tensor,
    v_dep: torch.Tensor,
    fusion: str = "masked",
) -> tuple[torch.Tensor, torch.Tensor]:
    """Attention outputs (O_I, O_Z) for the two token sets; all tensors (B, heads, N, head_dim)."""
    if fusion == "none":
        return (
            F.scaled_dot_product_attention(q_img, k_img, v_img),
            F.scaled_dot_product_attention(q_dep, k_dep, v_dep),
        )
    k_all = torch.cat([k_img, k_dep], dim=2)
    v_all = torch.cat([v_img, v_dep], dim=2)
    if fusion == "masked":
        o_img = F.scaled_dot_product_attention(q_img, k_all, v_all)
        o_dep = F.scaled_dot_product_attention(q_dep, k_dep, v_dep)
        return o_img, o_dep
    if fusion == "joint":
        n_img = q_img.shape[2]
        o = F.scaled_dot_product_attention(torch.cat([q_img, q_dep], dim=2), k_all, v_all)
        return o[:, :, :n_img], o[:, :, n_img:]
    raise ConfigError(f"joint_attention: fusion must be one of {FUSION_MODES}, got {fusion!r}")


def directional_mask(n_img: int, n_dep: int, device: torch.device | None = None) -> torch.Tensor:
    """Boolean G of shape (N_I + N_Z, N_I + N_Z): True = query (row) may attend to key (column)."""
    g = torch.ones(n_img + n_dep, n_img + n_dep, dtype=torch.bool, device=device)
    g[n_img:, :n_img] = False
    return g


def masked_joint_attention_reference(
    image_qkv: tuple[torch.Tensor, torch.Tensor, torch.Tensor],
    depth_qkv: tuple[torch.Tensor, torch.Tensor, torch.Tensor],
    use_mask: bool = True,
) -> tuple[torch.Tensor, torch.Tensor]:
    """The explicit formula softmax(mask(Q K^T / sqrt(d), G)) V on the concatenated tokens, for
    the image's and the depth's (q, k, v), each (B, heads, N, head_dim); returns (O_I, O_Z).

    Materialises the full (N_I + N_Z)^2 logits and mask: for tests and documentation only.
    """
    q, k, v = (torch.cat([a, b], dim=2) for a, b in zip(image_qkv, depth_qkv))
    n_img, n_dep = image_qkv[0].shape[2], depth_qkv[0].shape[2]
    logits = q @ k.transpose(-2, -1) / math.sqrt(q.shape[-1])
    if use_mask:
        logits = logits.masked_fill(~directional_mask(n_img, n_dep, device=q.device), float("-inf"))
    o = torch.softmax(logits, dim=-1) @ v
    return o[:, :, :n_img], o[:, :, n_img:]


__all__ = ["FUSION_MODES", "directional_mask", "joint_attention", "masked_joint_attention_reference"]
