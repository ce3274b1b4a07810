"""`dtof sensors`: list the dToF sensor presets, show one with its derived figures, or print it as
a TOML template for your own sensor (validated when read back with ``--sensor my.toml``)."""

from __future__ import annotations

import argparse
import sys


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("preset", nargs="?", help="built-in preset name or a .toml/.json preset file")
    parser.add_argument("--toml", action="store_true", help="print the preset as a TOML template")


def run(args) -> int:
    import numpy as np

    from sensors import spad
    from sensors.presets import PresetError, get_preset, list_presets, preset_to_toml, resolve_preset

    if args.preset is None:
        for name in list_presets():
            p = get_preset(name)
            print(f"{name:14s} {p.geometry.kind:8s} {p.description}")
        return 0
    try:
        p = resolve_preset(args.preset)
    except PresetError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    if args.toml:
        print(preset_to_toml(p), end="")
        return 0
    t, g = p.timing, p.geometry
    kappa = np.asarray(spad.photons_per_unit_transient(p))
    print(f"{p.name}: {p.description}")
    print(f"  geometry      {g.kind}, {g.zones_x} x {g.zones_y}, FoV {g.fov_x_deg:g} x {g.fov_y_deg:g} deg")
    print(
        f"  histogram     {t.n_bins} bins x {t.bin_width_s * 1e12:g} ps, window up to {t.max_range_m:.2f} m"
    )
    print(
        f"  IRF           FWHM {t.irf_fwhm_s * 1e9:.3f} ns "
        f"(range {t.irf_fwhm_s * 299_792_458.0 / 2 * 100:.1f} cm)"
    )
    print(
        f"  integration   {t.cycles_per_frame} cycles at {t.repetition_rate_hz:g} Hz "
        f"= {t.integration_time_s * 1e3:.3f} ms"
    )
    print(
        f"  kappa         {kappa.min():.4g} .. {kappa.max():.4g} photons per cycle per unit transient (m^-2)"
    )
    print(
        f"  estimation    K = {p.estimation.max_targets}, k = {p.estimation.detection_k:g}, counting "
        f"{p.estimation.counting}, Coates {'on' if p.estimation.coates else 'off'}"
    )
    print(f"  rated range   {p.range_min_m:g} .. {p.range_max_m:g} m")
    for src in p.sources:
        print(f"  source        {src}")
    return 0
