"""`dtof demo`: the whole pipeline end to end on a small built-in default (library: trainer.demo).

Also ``make demo`` / ``python -m dtof.demo``. Flags override fields of ``trainer.demo.DemoConfig``.
"""

from __future__ import annotations

import argparse

FLAGS = ("iterations", "frames_per_recipe", "held_out", "seed")
"""DemoConfig fields offered as flags (the rest are fixed so that the demo stays reproducible)."""


def add_arguments(parser: argparse.ArgumentParser) -> None:
    from dtof._args import add_config_flags
    from trainer.demo import DemoConfig

    add_config_flags(parser, DemoConfig, FLAGS)


def run(args: argparse.Namespace) -> int:
    from pathlib import Path

    from dtof._args import config_from_flags
    from trainer.demo import DemoConfig, run_demo

    cfg = config_from_flags(DemoConfig, args, FLAGS)
    result = run_demo(cfg)
    total = sum(result.timings_s.values())
    print()
    print("held-out frames, model vs nearest-neighbour fill (Rel, lower is better):")
    print("  " + result.headline.replace("; ", "\n  "))
    if result.real_headline:
        print(result.real_headline)
    stages = ", ".join(f"{k} {v:.0f} s" for k, v in result.timings_s.items())
    print(f"demo finished in {total:.0f} s (stages: {stages})")
    print(f"checkpoint: {Path(cfg.run_dir) / 'checkpoint.pt'}")
    print(f"report: {Path(cfg.root) / 'report.html'}")
    return 0


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m dtof.demo", description=__doc__.splitlines()[0])
    add_arguments(parser)
    return run(parser.parse_args(argv))


if __name__ == "__main__":
    raise SystemExit(main())
