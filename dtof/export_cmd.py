"""`dtof export`: our frame folders -> a published layout other depth-completion code reads
(library: ``datasets.export_dataset``; layouts and the loaders that read them in
``docs/datasets.md``).

One process by default; ``--workers N`` (or ``--engine ray``) plans the export here
(``datasets.plan_export``: every check, ``dtof_export.json``), runs the frames as :mod:`farm` tasks
(``farm.export_job``, each a worker process running ``datasets.export_worker`` on its share) and,
once every frame is done, writes the split lists (``datasets.finish_export``).
"""

from __future__ import annotations

import argparse

from dtof._args import FRAMES_HELP, add_engine_flags, add_format_option_flag, frames_type, non_negative_int


def add_arguments(parser: argparse.ArgumentParser) -> None:
    from datasets import export_format_names

    names = ", ".join(n.replace("_", "-") for n in export_format_names())
    parser.add_argument("format", metavar="FORMAT", help=f"layout to write: {names}")
    parser.add_argument("src", metavar="SRC", help="dataset folder of our frames (NNNNNN/ frame folders)")
    parser.add_argument(
        "--out", required=True, metavar="DIR", help="output folder (new, empty, or this export's own)"
    )
    parser.add_argument(
        "--sparse",
        metavar="SOURCE",
        help="the sparse depth field (kitti-dc velodyne_raw, void sparse_depth): dtof/<preset> (the frames' "
        "dtof/<preset>.npz, e.g. dtof/vlp32c, dtof/apple_lidar, dtof/native) or pattern:<P> (an "
        "image-space pattern of dtof sparsify, e.g. pattern:random500)",
    )
    parser.add_argument(
        "--zones",
        metavar="SOURCE",
        help="zone records (zjul5 hist_data / fr / mask): dtof/<preset> of a flash zone sensor, "
        "e.g. dtof/vl53l5cx_8x8",
    )
    parser.add_argument(
        "--seed", type=non_negative_int, default=0, help="pattern seed: frame i uses seed + i (default 0)"
    )
    parser.add_argument(
        "--eval-fraction",
        type=float,
        default=None,
        metavar="F",
        help="share of the frames (the last ones) in the evaluation split (kitti-dc val, nyu-h5 "
        "val/official, zjul5 test, void test; default 0.1, zjul5 1.0; tum has no splits)",
    )
    parser.add_argument("--frames", type=frames_type, metavar="SEL", help=f"frames to export: {FRAMES_HELP}")
    add_format_option_flag(parser, "fps=15 for tum and void, density=500 for void")
    add_engine_flags(parser)


def _plan_kwargs(args: argparse.Namespace) -> dict:
    return {
        "sparse": args.sparse,
        "zones": args.zones,
        "eval_fraction": args.eval_fraction,
        "seed": args.seed,
        "options": dict(args.option),
        "frames": args.frames,
    }


def _report(name: str, r) -> None:
    splits = ", ".join(f"{n} {k}" for k, n in r.summary["splits"].items() if k != "None")
    print(
        f"{name}: {r.n_frames} frames{f' ({splits})' if splits else ''}, {r.written} written, "
        f"{r.skipped} already there; {r.out_dir} ({r.seconds:.1f} s)"
    )
    for warning in r.summary.get("warnings", []):
        print(f"{name}: note: {warning}")


def run(args: argparse.Namespace) -> int:
    from dtof._args import uses_farm

    if uses_farm(args):
        from datasets import finish_export, plan_export
        from dtof._args import run_farm
        from farm import export_job

        p = plan_export(args.format, args.src, args.out, **_plan_kwargs(args))
        worker_args = {"format": p.format, "out": str(p.out)}
        job = export_job(worker_args, p.task_records(), p.state_dir, p.skipped, engine=args.engine)
        code = run_farm(job, args, "export")
        if code == 0:
            r = finish_export(p.out)
            r.written, r.skipped = len(p.todo), p.skipped
            _report(p.format, r)
        return code
    from datasets import export_dataset

    r = export_dataset(args.format, args.src, args.out, progress=True, **_plan_kwargs(args))
    _report(args.format.replace("-", "_"), r)
    return 0
