"""Training losses of the paper (section 3.4), equal weights: L = L1 + Lg + Ll + Lm.

- ``l1``: inverse-depth-weighted L1, ``|d_pred - d| / d`` (a relative error).
- ``global``: scale-invariant point loss. Predicted and ground-truth z-depths are unprojected with
  the intrinsics K to camera-frame points; a single scale ``s`` per sample is found with the exact
  ROE solver (``trainer.roe``) over all valid pixels and coordinates, with weights ``1 / d``; the
  loss is ``||s p_pred - p||_1 / d``.
- ``local``: the same over sampled square patches (``num_anchors`` anchors per sample drawn
  uniformly among valid pixels, side ``patch_frac * min(H, W)`` pixels), each with its own scale.
- ``mask``: binary cross-entropy between the mask logits and the ground-truth validity.

Normalisation: the paper writes sums; here every sum over pixels is divided by the number of
pixels it ran over (valid pixels of the sample, of the patch, or all pixels for the mask), then
averaged over patches and over the samples of the batch. The loss values are therefore
independent of the resolution and of the number of valid pixels (l1 is a mean relative error, the
point losses a mean relative point error). A sample (or patch) with no valid pixel contributes
zero, never NaN.

The ROE scales are computed without gradient (a detached alignment target), as in MoGe.
"""

from __future__ import annotations

import torch
import torch.nn.functional as F

from trainer.roe import roe_scale


def unproject(z_depth: torch.Tensor, K: torch.Tensor) -> torch.Tensor:
    """Camera-frame points (B, 3, H, W) in metres from z-depth (B, 1, H, W) and K (B, 3, 3) pixels.

    OpenCV convention: pixel (u, v) has its centre at integer coordinates; p = z * K^-1 [u, v, 1].
    """
    B, _, H, W = z_depth.shape
    if K.shape != (B, 3, 3):
        raise ValueError(f"unproject: K must have shape ({B}, 3, 3), got {tuple(K.shape)}")
    dtype = z_depth.dtype if z_depth.is_floating_point() else torch.float32
    v, u = torch.meshgrid(
        torch.arange(H, device=z_depth.device, dtype=dtype),
        torch.arange(W, device=z_depth.device, dtype=dtype),
        indexing="ij",
    )
    pix = torch.stack([u, v, torch.ones_like(u)], dim=0).reshape(3, H * W)
    rays = torch.linalg.inv(K.to(dtype)) @ pix  # (B, 3, HW), z component 1 for a pinhole K
    return (rays * z_depth.reshape(B, 1, H * W)).reshape(B, 3, H, W)


def _clean_valid(gt_depth: torch.Tensor, gt_valid: torch.Tensor) -> torch.Tensor:
    return gt_valid.bool() & torch.isfinite(gt_depth) & (gt_depth > 0)


def l1_loss(pred_depth: torch.Tensor, gt_depth: torch.Tensor, valid: torch.Tensor) -> torch.Tensor:
    """Mean over valid pixels of |pred - gt| / gt, averaged over samples (empty sample -> 0)."""
    B = pred_depth.shape[0]
    gt_safe = torch.where(valid, gt_depth, torch.ones_like(gt_depth))
    err = torch.where(valid, (pred_depth - gt_safe).abs() / gt_safe, torch.zeros_like(pred_depth))
    count = valid.reshape(B, -1).sum(-1)
    per_sample = err.reshape(B, -1).sum(-1) / count.clamp(min=1)
    return per_sample.mean()


def _scaled_point_error(
    x: torch.Tensor, y: torch.Tensor, w: torch.Tensor, count: torch.Tensor, trunc: float | None
) -> torch.Tensor:
    """Per row: sum_k w_k |s x_k - y_k| / count with s the ROE scale of the row (count 0 -> 0)."""
    s = roe_scale(x.detach(), y, w, trunc=trunc)
    err = (w * (s.unsqueeze(-1) * x - y).abs()).sum(-1)
    return torch.where(count > 0, err / count.clamp(min=1), torch.zeros_like(err))


def global_loss(
    pred_points: torch.Tensor,
    gt_points: torch.Tensor,
    gt_depth: torch.Tensor,
    valid: torch.Tensor,
    trunc: float | None = None,
) -> torch.Tensor:
    """Global scale-invariant point loss, averaged over samples (see module docstring)."""
    B = pred_points.shape[0]
    w = torch.where(
        valid, 1.0 / torch.where(valid, gt_depth, torch.ones_like(gt_depth)), torch.zeros_like(gt_depth)
    )
    x = pred_points.reshape(B, -1)
    y = gt_points.reshape(B, -1)
    w3 = w.expand(-1, 3, -1, -1).reshape(B, -1)
    count = valid.reshape(B, -1).sum(-1).to(x.dtype)
    return _scaled_point_error(x, y, w3, count, trunc).mean()


def local_loss(
    pred_points: torch.Tensor,
    gt_points: torch.Tensor,
    gt_depth: torch.Tensor,
    valid: torch.Tensor,
    generator: torch.Generator | None = None,
    num_anchors: int = 16,
    patch_frac: float = 0.125,
    trunc: float | None = None,
) -> torch.Tensor:
    """Local scale-invariant point loss over sampled square patches, each with its own ROE scale.

    Anchors: ``num_anchors`` per sample, uniform over valid pixels (with replacement), drawn with
    ``generator`` (a CPU torch.Generator; None = a fixed seed 0, so a call is reproducible).
    Patches: side ``max(3, round(patch_frac * min(H, W)))`` pixels, centred on the anchor and
    shifted to lie inside the image.
    """
    B, _, H, W = pred_points.shape
    if generator is None:
        generator = torch.Generator().manual_seed(0)
    side_h = min(H, max(3, round(patch_frac * min(H, W))))
    side_w = min(W, max(3, round(patch_frac * min(H, W))))
    device = pred_points.device
    valid_flat = valid.reshape(B, H * W)
    counts = valid_flat.sum(-1)
    # Sample anchors on the CPU with the caller's generator; samples without valid pixels get
    # anchor 0 and contribute nothing (their patches are empty).
    probs = valid_flat.detach().cpu().float()
    probs[counts.cpu() == 0] = 1.0
    anchors = torch.multinomial(probs, num_anchors, replacement=True, generator=generator).to(device)
    ay, ax = anchors // W, anchors % W
    y0 = (ay - side_h // 2).clamp(0, H - side_h)
    x0 = (ax - side_w // 2).clamp(0, W - side_w)
    dy = torch.arange(side_h, device=device)
    dx = torch.arange(side_w, device=device)
    rows = y0[..., None, None] + dy[:, None]  # (B, P, sh, 1)
    cols = x0[..., None, None] + dx[None, :]  # (B, P, 1, sw)
    idx = (rows * W + cols).reshape(B, num_anchors * side_h * side_w)  # (B, P*S)
    S = side_h * side_w

    def gather(t: torch.Tensor) -> torch.Tensor:  # (B, C, H, W) -> (B, P, C*S)
        C = t.shape[1]
        g = torch.gather(t.reshape(B, C, H * W), 2, idx.unsqueeze(1).expand(B, C, -1))
        return g.reshape(B, C, num_anchors, S).permute(0, 2, 1, 3).reshape(B, num_anchors, C * S)

    w_full = torch.where(
        valid, 1.0 / torch.where(valid, gt_depth, torch.ones_like(gt_depth)), torch.zeros_like(gt_depth)
    )
    x = gather(pred_points)
    y = gather(gt_points)
    w3 = gather(w_full.expand(-1, 3, -1, -1).contiguous())
    count = gather(valid.to(x.dtype)).sum(-1)
    per_patch = _scaled_point_error(x, y, w3, count, trunc)  # (B, P)
    has = (count > 0).to(x.dtype)
    per_sample = (per_patch * has).sum(-1) / has.sum(-1).clamp(min=1)
    return per_sample.mean()


def mask_loss(mask_logits: torch.Tensor, valid: torch.Tensor) -> torch.Tensor:
    """Binary cross-entropy (with logits) between the predicted mask and the GT validity, mean."""
    return F.binary_cross_entropy_with_logits(mask_logits.float(), valid.float())


def depth_completion_loss(
    pred_depth: torch.Tensor,
    mask_logits: torch.Tensor,
    gt_depth: torch.Tensor,
    gt_valid: torch.Tensor,
    K: torch.Tensor,
    generator: torch.Generator | None = None,
    *,
    num_anchors: int = 16,
    patch_frac: float = 0.125,
    roe_trunc: float | None = None,
) -> tuple[torch.Tensor, dict[str, torch.Tensor]]:
    """The paper's training loss with equal weights.

    pred_depth: (B, 1, H, W) metric z-depth in metres (the de-normalised network output);
    mask_logits: (B, 1, H, W); gt_depth: (B, 1, H, W) metres; gt_valid: (B, 1, H, W) bool (pixels
    with non-finite or non-positive gt_depth are treated as invalid too); K: (B, 3, 3) (or one (3, 3)
    for the whole batch) intrinsics in pixels at this resolution; generator: optional CPU
    torch.Generator for the local patches.
    roe_trunc: None (weighted-median scales) or the ROE truncation in relative-error units.
    Returns (total, {"l1", "global", "local", "mask"}), all scalar tensors.
    """
    for name, t in (
        ("pred_depth", pred_depth),
        ("mask_logits", mask_logits),
        ("gt_depth", gt_depth),
        ("gt_valid", gt_valid),
    ):
        if t.ndim != 4 or t.shape[1] != 1:
            raise ValueError(
                f"depth_completion_loss: {name} must have shape (B, 1, H, W), got {tuple(t.shape)}"
            )
        if t.shape != pred_depth.shape:
            raise ValueError(
                f"depth_completion_loss: {name} shape {tuple(t.shape)} differs from pred_depth "
                f"{tuple(pred_depth.shape)}"
            )
    pred = pred_depth.float()
    gt = torch.nan_to_num(gt_depth.float(), nan=0.0, posinf=0.0, neginf=0.0)
    valid = _clean_valid(gt_depth.float(), gt_valid)
    K = K.to(device=pred.device, dtype=torch.float32)
    if K.shape == (3, 3):
        K = K.expand(pred.shape[0], 3, 3)
    pred_points = unproject(pred, K)
    gt_points = unproject(gt, K)
    terms = {
        "l1": l1_loss(pred, gt, valid),
        "global": global_loss(pred_points, gt_points, gt, valid, trunc=roe_trunc),
        "local": local_loss(pred_points, gt_points, gt, valid, generator, num_anchors, patch_frac, roe_trunc),
        "mask": mask_loss(mask_logits, valid),
    }
    total = terms["l1"] + terms["global"] + terms["local"] + terms["mask"]
    return total, terms


__all__ = ["depth_completion_loss", "global_loss", "l1_loss", "local_loss", "mask_loss", "unproject"]
