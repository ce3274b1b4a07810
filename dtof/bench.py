"""``dtof bench model``: forward latency and peak memory of registry models, one JSON line each,
then the latency ratio of each model to the first; ``--profile`` adds the time per stage of the
forward pass (library: :func:`trainer.bench_model.benchmark_models`,
:func:`trainer.bench_model.stage_profile`; flags from ``BenchSettings``)."""

from __future__ import annotations

import argparse

FLAGS = ("device", "dtype", "repeats", "warmup", "rgb_tokens", "depth_tokens", "threads")
"""``trainer.bench_model.BenchSettings`` fields offered as flags (plus ``--size`` for height x width)."""


def _size(text: str) -> tuple[int, int]:
    try:
        h, w = (int(v) for v in text.lower().split("x"))
    except ValueError:
        raise argparse.ArgumentTypeError(f"--size must be HxW, e.g. 476x630, got {text!r}") from None
    return h, w


def add_arguments(parser: argparse.ArgumentParser) -> None:
    from dtof._args import add_config_flags
    from trainer.bench_model import DTYPES, BenchSettings
    from trainer.models.registry import MODEL_NAMES

    sub = parser.add_subparsers(dest="bench_command", metavar="BENCH", required=True)
    p = sub.add_parser(
        "model",
        help="forward latency and peak memory of registry models",
        description="Forward latency (median) and peak memory of registry models; one JSON line each.",
    )
    d = BenchSettings()
    p.add_argument(
        "--size",
        type=_size,
        default=(d.height, d.width),
        help=f"input HxW in pixels (default {d.height}x{d.width})",
    )
    p.add_argument("--models", nargs="+", default=["dtof_vits", "depth_prompting"], choices=MODEL_NAMES)
    add_config_flags(p, BenchSettings, FLAGS, choices={"dtype": sorted(DTYPES)})
    p.add_argument(
        "--profile",
        action="store_true",
        help="also print the milliseconds per stage of the forward pass (patch embedding, attention, "
        "MLP, decoder scales, heads, ...) of each model, as a table",
    )
    p.add_argument(
        "--in-process",
        action="store_true",
        help="measure memory in this process too (faster; peaks then include earlier models)",
    )


def run(args: argparse.Namespace) -> int:
    import json

    from trainer.bench_model import benchmark_models

    h, w = args.size
    settings = {n: getattr(args, n) for n in FLAGS if getattr(args, n) is not None}
    results = benchmark_models(
        list(args.models), isolated_memory=not args.in_process, height=h, width=w, **settings
    )
    for result in results:
        print(json.dumps(result), flush=True)
    first = results[0]
    for result in results[1:]:
        median = first["latency_ms"] / result["latency_ms"]
        fastest = first["latency_min_ms"] / result["latency_min_ms"]
        flops = first["gflops"] / result["gflops"]
        print(
            f"latency {first['model']} / {result['model']}: median {median:.3f}, min {fastest:.3f} "
            f"(GFLOP {flops:.3f})",
            flush=True,
        )
    if args.profile:
        from trainer.bench_model import BenchSettings, stage_profile

        s = BenchSettings(model=args.models[0], height=h, width=w, **settings)
        print(profile_table(stage_profile(list(args.models), s)), flush=True)
    return 0


def profile_table(profile: dict[str, dict[str, float]]) -> str:
    """A fixed-width table: one row per stage, one column of milliseconds per model."""
    models = list(profile)
    stages = list(dict.fromkeys(k for m in models for k in profile[m]))
    width = max(len(s) for s in stages)
    lines = [f"{'stage (ms per pass)':<{width}}  " + "  ".join(f"{m:>16}" for m in models)]
    for stage in stages:
        cells = [f"{profile[m][stage]:16.1f}" if stage in profile[m] else f"{'-':>16}" for m in models]
        lines.append(f"{stage:<{width}}  " + "  ".join(cells))
    return "\n".join(lines)
