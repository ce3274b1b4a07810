"""`dtof import`: a public RGB-D dataset in its published layout -> frame folders
(library: ``datasets.import_dataset``; layouts in ``docs/datasets.md``).

One process by default; ``--workers N`` (or ``--engine ray``) scans the dataset here
(``datasets.plan_import``) and runs the frames as :mod:`farm` tasks (``farm.import_job``), each a worker
process that imports its share (``datasets.worker``: ``datasets.import_frames`` of the planned
``source_frames``).
"""

from __future__ import annotations

import argparse

from dtof._args import add_engine_flags, add_format_option_flag


def add_arguments(parser: argparse.ArgumentParser) -> None:
    from datasets import format_names

    parser.add_argument("format", metavar="FORMAT", help="dataset layout: " + ", ".join(format_names()))
    parser.add_argument("src", metavar="SRC", help="the dataset folder (or file) as published")
    parser.add_argument("--out", required=True, metavar="DIR", help="output dataset folder (frame folders)")
    parser.add_argument("--split", help="split of formats that have them (docs/datasets.md)")
    parser.add_argument("--limit", type=int, help="import only the first N frames of the split")
    parser.add_argument(
        "--intrinsics", metavar="FX,FY,CX,CY", help="override K (raw formats without calibration)"
    )
    add_format_option_flag(parser, "eigen_crop=false for nyu_v2")
    add_engine_flags(parser)


def _options(args: argparse.Namespace) -> dict:
    options = dict(args.option)
    if args.intrinsics:
        options["intrinsics"] = args.intrinsics
    return options


def run(args: argparse.Namespace) -> int:
    from dtof._args import uses_farm

    if uses_farm(args):
        from datasets import plan_import
        from dtof._args import run_farm
        from farm import import_job

        p = plan_import(
            args.format, args.src, args.out, split=args.split, options=_options(args), limit=args.limit
        )
        worker_args = {**vars(args), "engine": "local", "workers": None, "address": None}
        job = import_job(
            {**worker_args, "src_root": p.src_root}, p.task_records(), p.skipped, engine=args.engine
        )
        return run_farm(job, args, "import")
    from datasets import import_dataset

    r = import_dataset(
        args.format,
        args.src,
        args.out,
        split=args.split,
        options=_options(args),
        limit=args.limit,
        progress=True,
    )
    left = f", left {r.left} frame(s) to the processes importing them" if r.left else ""
    print(
        f"{args.format}: {r.n_frames} frames in the split, {r.written} written, {r.skipped} already there"
        f"{left}; {r.out_dir} ({r.seconds:.1f} s)"
    )
    return 0
