"""``dtof simulate renders/NAME --sensor PRESET [PRESET ...]``: physically based dToF measurements
per frame (thin; library: :mod:`sensors.options` builds the options and runs :mod:`sensors.simulate`)."""

from __future__ import annotations

import argparse
from pathlib import Path

from dtof._args import FRAMES_HELP, frames_type
from sensors.options import RENDER_FLAGS, sensor_names


def add_arguments(parser: argparse.ArgumentParser) -> None:
    from dtof._args import add_config_flags, add_engine_flags
    from sensors.mitsuba.settings import MODES, RenderSettings
    from sensors.preset import list_presets

    parser.add_argument("dataset", help="dataset folder (renders/NAME) holding finished frame folders")
    parser.add_argument(
        "--sensor",
        required=True,
        nargs="+",
        metavar="PRESET",
        help=f"preset name ({', '.join(list_presets())}; `dtof sensors` describes them) or a "
        ".toml/.json preset file; several: each frame's scene is loaded once for all of them",
    )
    parser.add_argument(
        "--variant",
        default=None,
        help="Mitsuba variant (default: auto = cuda_ad_mono where CUDA is usable, else llvm_ad_mono)",
    )
    parser.add_argument(
        "--frames", type=frames_type, metavar="SEL", help=f"{FRAMES_HELP} (default: all finished frames)"
    )
    parser.add_argument(
        "--ambient-w-m2",
        type=float,
        default=None,
        help="uniform in-band NIR irradiance on the scene, W/m^2 (indoor ~0.05, sun ~5); default: render "
        "the ambient from the scene's own NIR emitters (sun, sky, lamps) over the receiver's filter band",
    )
    parser.add_argument(
        "--baseline-m",
        type=float,
        nargs=3,
        default=None,
        metavar=("X", "Y", "Z"),
        help="laser position in the receiver frame, metres (default: the preset's)",
    )
    add_config_flags(parser, RenderSettings, RENDER_FLAGS, choices={"mode": MODES})
    parser.add_argument("--seed", type=int, default=0, help="dataset seed of the photon counting")
    parser.add_argument(
        "--overwrite", action="store_true", help="re-simulate frames that already have output"
    )
    add_engine_flags(parser)


def run(args: argparse.Namespace) -> int:
    from dtof._args import run_farm, uses_farm

    if uses_farm(args):
        from farm import simulate_job
        from frameio import list_frames

        frames = None
        if args.frames is not None:
            frames = args.frames.select(int(f.name) for f in list_frames(args.dataset))
        status = 0
        for name in sensor_names(args):  # one job per sensor: its own manifest and done check
            worker_args = {**vars(args), "sensor": name, "engine": "local", "workers": None, "address": None}
            job = simulate_job(worker_args, frames, engine=args.engine)
            status = max(status, run_farm(job, args, "simulate"))
        _print_zones(args, _written_files(args, frames))
        return status
    from sensors.options import simulate

    _print_zones(args, simulate(args))
    return 0


def _written_files(args: argparse.Namespace, frames) -> list:
    """The measurement files of the frames a farm run was asked for (those that exist), sensor by
    sensor."""
    from frameio import list_frames, sensor_path
    from sensors.preset import resolve_preset

    folders = [f for f in list_frames(args.dataset) if frames is None or int(f.name) in set(frames)]
    names = [resolve_preset(name).name for name in sensor_names(args)]
    return [p for name in names for p in (sensor_path(f, name) for f in folders) if p.is_file()]


def _print_zones(args: argparse.Namespace, written) -> None:
    """How many zones (dots, channel firings) of the written frames got a valid reading, per sensor."""
    from sensors.estimate import measurement_zone_counts

    names = sensor_names(args)
    by_sensor: dict[str, list] = {}
    for path in written:  # dtof/<preset>.npz; with one sensor every file is its
        by_sensor.setdefault(names[0] if len(names) == 1 else Path(path).stem, []).append(path)
    for name, files in by_sensor.items():
        valid, total = measurement_zone_counts(files)
        print(
            f"simulate {name}: {valid} of {total} zones ({100 * valid / max(total, 1):.1f} %) "
            f"got a valid reading (status 5 or 9) in {len(files)} frame(s)"
        )
