"""`dtof eval`: the model and the baselines on held-out frames, paper-style tables (``trainer.evaluate``)."""

from __future__ import annotations

import argparse

from dtof._args import FRAMES_HELP, add_network_flags, frames_type, network_options


def _ablation(text: str) -> tuple[str, str]:
    if "=" not in text:
        raise argparse.ArgumentTypeError(f"expected NAME=CKPT, got {text!r}")
    name, path = text.split("=", 1)
    return name, path


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--ckpt", help="model checkpoint (omit to evaluate the baselines only)")
    parser.add_argument("--data", nargs="+", required=True, metavar="DIR", help="dataset folders")
    parser.add_argument(
        "--protocol",
        nargs="+",
        default=["random500"],
        metavar="P",
        help="random500 | spatial | degradation | holes | sweep | sweep:N | sensor:PRESET | native "
        "(several allowed; spatial+degradation+holes also give the Table 2 layout)",
    )
    parser.add_argument(
        "--ablation",
        action="append",
        type=_ablation,
        default=[],
        metavar="NAME=CKPT",
        help="another checkpoint in the same tables (registry ablations), repeatable",
    )
    parser.add_argument(
        "--out",
        metavar="DIR",
        help="where eval.md / eval.json / sweep.png go "
        "(default: <ckpt folder>/eval, or eval/ without --ckpt)",
    )
    parser.add_argument(
        "--frames", type=frames_type, metavar="SEL", help=f"frames of every dataset: {FRAMES_HELP}"
    )
    parser.add_argument("--max-frames", type=int, help="at most this many frames per dataset")
    parser.add_argument("--seed", type=int, default=0, help="protocol seed (default 0)")
    add_network_flags(parser)


def run(args: argparse.Namespace) -> int:
    from trainer.evaluate import evaluate_checkpoints

    result = evaluate_checkpoints(
        args.data,
        args.protocol,
        ckpt=args.ckpt,
        ablations=dict(args.ablation),
        out_dir=args.out,
        frames=args.frames,
        max_frames=args.max_frames,
        seed=args.seed,
        device=args.device,
        **network_options(args),
    )
    print(result["markdown"])
    print("wrote " + ", ".join(result["files"]))
    return 0
