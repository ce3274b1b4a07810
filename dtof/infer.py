"""`dtof infer`: dense metric depth for one RGB image + sensor depth file (``trainer.infer``)."""

from __future__ import annotations

import argparse
from pathlib import Path

from dtof._args import add_network_flags, intrinsics_type, network_options

DEFAULT_MODEL = Path(__file__).resolve().parent.parent / "models" / "small-cpu.pt"
"""The committed CPU-trained model (``python -m trainer.recipes small-cpu``, models/README.md)."""


def add_arguments(parser: argparse.ArgumentParser) -> None:
    from frameio import DEPTH_FORMATS

    parser.add_argument("--rgb", required=True, metavar="IMG", help="RGB image (PNG/JPEG)")
    parser.add_argument("--sparse", required=True, metavar="FILE", help="sensor depth file")
    parser.add_argument(
        "--format",
        choices=DEPTH_FORMATS,
        help="sensor file format (default from the suffix: .npy, .exr, .png = png16)",
    )
    parser.add_argument(
        "--depth-scale",
        type=float,
        metavar="S",
        help="metres per stored unit (defaults: png16/arkit 0.001, kitti 1/256, npy/exr 1)",
    )
    parser.add_argument(
        "--ckpt",
        default=str(DEFAULT_MODEL),
        help="model checkpoint (default: the committed models/small-cpu.pt, models/README.md; "
        "or e.g. runs/demo/checkpoint.pt)",
    )
    parser.add_argument(
        "--K", type=intrinsics_type, metavar="fx,fy,cx,cy", help="RGB intrinsics (pixels): writes points.ply"
    )
    parser.add_argument("--out", required=True, metavar="DIR", help="output folder")
    parser.add_argument(
        "--max-side",
        type=int,
        metavar="PX",
        help="downscale the image to this longer side first (the outputs are at that size)",
    )
    add_network_flags(parser)


def run(args: argparse.Namespace) -> int:
    import sys

    from trainer.infer import resolve_device, run_inference

    def progress(stage: str) -> None:
        # On a terminal only: a failing command's stderr stays its one error line (dtof.cli).
        if sys.stderr.isatty():
            print(f"infer: {stage} ...", file=sys.stderr, flush=True)

    out = run_inference(
        args.rgb,
        args.sparse,
        args.ckpt,
        args.out,
        fmt=args.format,
        depth_scale=args.depth_scale,
        K=args.K,
        device=resolve_device(args.device),
        max_side=args.max_side,
        progress=progress,
        **network_options(args),
    )
    (h, w), (H, W) = out.working_hw, out.output_hw
    at = f"completed at {w}x{h}" + (f", outputs at {W}x{H}" if (h, w) != (H, W) else "")
    print(f"z-depth {out.z_range_m[0]:.3f}..{out.z_range_m[1]:.3f} m ({at})")
    total = sum(out.stage_seconds.values())
    parts = ", ".join(f"{k} {v:.2f} s" for k, v in out.stage_seconds.items())
    print(f"wall time {total:.2f} s: {parts}")
    for p in (out.z_depth_exr, out.z_depth_png16, out.mask_png, out.preview_png, out.ply):
        if p is not None:
            print(f"wrote {p}")
    return 0
