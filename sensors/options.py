"""The options of ``dtof simulate`` built from its parsed flags, and the simulation of one process
(:func:`run`: what the command runs, and what a farm worker of ``dtof simulate --workers N`` runs on
its share of the frames).

Flags (``dtof/simulate.py``): ``dataset``, ``sensor``, ``variant``, ``frames``, ``ambient_w_m2``,
``baseline_m``, ``seed``, ``overwrite`` and the :data:`RENDER_FLAGS` fields of
:class:`sensors.mitsuba.settings.RenderSettings` (None = the dataclass default).
"""

from __future__ import annotations

import argparse
import dataclasses
from pathlib import Path

RENDER_FLAGS = ("mode", "spp", "subpixels", "max_depth", "azimuth_step_deg")
"""``sensors.mitsuba.settings.RenderSettings`` fields offered as flags (help and default from the
dataclass); ``--baseline-m`` and ``--seed`` are set by hand (a triple, and shared with the counting)."""


def simulation_options(args: argparse.Namespace):
    """The :class:`sensors.simulate.SimulationOptions` of parsed ``dtof simulate`` arguments."""
    from sensors.mitsuba.settings import RenderSettings
    from sensors.simulate import SimulationOptions

    given = {n: getattr(args, n) for n in RENDER_FLAGS if getattr(args, n, None) is not None}
    baseline = None if args.baseline_m is None else tuple(args.baseline_m)
    render = dataclasses.replace(RenderSettings(), **given, baseline_m=baseline, seed=args.seed)
    return SimulationOptions(
        render=render, ambient_irradiance_w_m2=args.ambient_w_m2, seed=args.seed, variant=args.variant
    )


def sensor_names(args: argparse.Namespace) -> list[str]:
    """The presets of ``--sensor`` (one name or file, or several), as given."""
    return [args.sensor] if isinstance(args.sensor, str) else list(args.sensor)


def simulate(args: argparse.Namespace) -> list[Path]:
    """Simulate the dataset of ``args`` in this process (:func:`sensors.simulate.simulate_dataset`,
    every ``--sensor`` preset on each frame while its scene is loaded); returns the files written.
    The first SIGINT/SIGTERM lets the frame in flight finish (Mitsuba and drjit must not be
    unwound from inside a JIT call: that crashed the process at exit), the second interrupts
    (:class:`frameio.stop.GracefulStop`)."""
    from frameio.stop import GracefulStop
    from sensors.simulate import resolve_preset, simulate_dataset  # the simulator's own resolver

    presets = [resolve_preset(name) for name in sensor_names(args)]
    options = simulation_options(args)
    with GracefulStop(raise_at=2) as stop:
        written = simulate_dataset(
            args.dataset,
            presets,
            options,
            frames=args.frames,
            overwrite=args.overwrite,
            stop=lambda: stop.signum,
        )
    for p in presets:
        n = sum(1 for path in written if path.stem == p.name)
        print(f"simulate {p.name} ({options.render.mode}): wrote {n} frame(s) under {args.dataset}")
    return written


def run(args: argparse.Namespace) -> int:
    """:func:`simulate`; exit status 0 (errors are raised: the caller's error path)."""
    simulate(args)
    return 0
