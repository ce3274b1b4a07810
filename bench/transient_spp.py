"""How many transient samples a footprint needs: the renderer's Monte Carlo spread against the
SPAD's own noise, per samples per sub-pixel (``RenderSettings.spp``; issue 30 made the default
``PATHS_PER_FOOTPRINT`` paths per footprint).

    python -m bench.transient_spp renders/simspeed30/indoor_room --sensor vl53l5cx_8x8 \\
        --spp 16,32,64 --out renders/transient_spp [--frames 6] [--seeds 4] [--reference-spp 1024]

For each of the first ``--frames`` exported frames:

- the expected returns (no SPAD noise: ``render_returns``) at each ``--spp`` with ``--seeds``
  renderer seeds, and once at ``--reference-spp``; per zone, the range of the return's centroid
  (the strongest bin +-16 bins) and the signal in that window. The table gives the spread
  between renderer seeds (std, median and 90th percentile over zones) and the bias against the
  reference, in mm and %;
- the SPAD's spread: ``dtof simulate`` of the frame at the default settings with ``--seeds``
  counting seeds, the std of each zone's first target (range, signal counts) over them.

The simulations write into the frame folders' ``dtof/`` (the dataset is not otherwise changed);
run it on a copy. Writes ``OUT/transient_spp.json`` and prints a Markdown table.
"""

from __future__ import annotations

import argparse
import json
import time
from pathlib import Path

import numpy as np

WINDOW_BINS = 16
"""Half-width of the window around the strongest bin, transient bins (the pulse is 2 ns FWHM)."""


def _centroid_and_signal(transient: np.ndarray, peak: np.ndarray, metres_per_bin: float):
    """Per zone: range of the window's centroid (m) and the signal in the window."""
    x = transient.reshape(-1, transient.shape[-1])
    idx = np.arange(x.shape[1])
    w = np.where(np.abs(idx[None] - peak[:, None]) <= WINDOW_BINS, x, 0.0)
    total = w.sum(axis=1)
    return (w * idx).sum(axis=1) / np.maximum(total, 1e-30) * metres_per_bin, total


def render_spread(
    frames: list[Path], preset_name: str, spps: list[int], seeds: int, reference_spp: int
) -> dict:
    """The expected returns' spread between renderer seeds, per spp (see the module doc)."""
    from frameio import load_frame
    from sensors.mitsuba import rig
    from sensors.mitsuba.backend import use_variant
    from sensors.mitsuba.returns import render_returns
    from sensors.mitsuba.settings import RenderSettings
    from sensors.preset import resolve_preset

    use_variant(None)
    preset = resolve_preset(preset_name)
    band = preset.budget
    acc = {spp: {"std_mm": [], "bias_mm": [], "signal_pct": [], "seconds": []} for spp in spps}
    for n, frame in enumerate(frames, 1):
        world_from_camera = load_frame(frame, fields=(), allow_distortion=True).world_from_camera
        scene_xml = rig.frame_scene_path(frame)
        loaded = rig.load_frame_scene(scene_xml, band.wavelength_m, band.filter_bandwidth_m)

        def render(spp: int, seed: int, loaded=loaded, world_from_camera=world_from_camera):
            t0 = time.perf_counter()
            shapes, ambient = loaded
            settings = RenderSettings(spp=spp, seed=seed)
            r = render_returns(shapes, preset, world_from_camera, settings, ambient_scene=ambient)
            return r, time.perf_counter() - t0

        ref, _ = render(reference_spp, 10_000)
        flat = ref.transient.reshape(-1, ref.transient.shape[-1])
        peak, seen = flat.argmax(axis=1), flat.max(axis=1) > 0
        metres_per_bin = float(ref.bins.width_opl_m) / 2
        ref_range, _ = _centroid_and_signal(ref.transient, peak, metres_per_bin)
        for spp in spps:
            ranges, signals = [], []
            for seed in range(seeds):
                r, seconds = render(spp, seed)
                c, s = _centroid_and_signal(r.transient, peak, metres_per_bin)
                ranges.append(c[seen])
                signals.append(s[seen])
                acc[spp]["seconds"].append(seconds)
            ranges, signals = np.array(ranges), np.array(signals)
            acc[spp]["std_mm"] += list(ranges.std(axis=0, ddof=1) * 1e3)
            acc[spp]["bias_mm"] += list(np.abs(ranges.mean(axis=0) - ref_range[seen]) * 1e3)
            acc[spp]["signal_pct"] += list(
                signals.std(axis=0, ddof=1) / np.maximum(signals.mean(axis=0), 1e-30) * 100
            )
        del loaded, render  # one frame's scene in memory at a time
        print(f"[{n}/{len(frames)}] {frame.name}: rendered", flush=True)
    out = {}
    for spp, a in acc.items():
        out[str(spp)] = {
            "zones": len(a["std_mm"]),
            "range_std_mm_median": round(float(np.median(a["std_mm"])), 3),
            "range_std_mm_p90": round(float(np.percentile(a["std_mm"], 90)), 3),
            "range_bias_mm_median": round(float(np.median(a["bias_mm"])), 3),
            "signal_std_pct_median": round(float(np.median(a["signal_pct"])), 3),
            "signal_std_pct_p90": round(float(np.percentile(a["signal_pct"], 90)), 3),
            "render_s_median": round(float(np.median(a["seconds"])), 3),
        }
    return out


def spad_spread(frames: list[Path], preset_name: str, seeds: int) -> dict:
    """Each zone's first target over ``seeds`` counting seeds at the default render settings."""
    from frameio import sensor_path
    from sensors.simulate import SimulationOptions, simulate_frame

    ranges, signals = [], []
    for frame in frames:
        r, s = [], []
        for seed in range(seeds):
            simulate_frame(frame, preset_name, SimulationOptions(seed=seed), overwrite=True, scenes={})
            with np.load(sensor_path(frame, preset_name)) as z:
                valid = np.isin(z["target_status"][..., 0], (5, 9))
                r.append(np.where(valid, z["target_distance_m"][..., 0], np.nan).ravel())
                s.append(np.where(valid, z["target_signal_counts"][..., 0], np.nan).ravel())
        ranges.append(np.array(r))
        signals.append(np.array(s))
    r, s = np.concatenate(ranges, axis=1), np.concatenate(signals, axis=1)
    every = np.all(np.isfinite(r), axis=0)
    return {
        "zones": int(every.sum()),
        "range_std_mm_median": round(float(np.median(r[:, every].std(axis=0, ddof=1))) * 1e3, 3),
        "signal_std_pct_median": round(
            float(np.median(s[:, every].std(axis=0, ddof=1) / s[:, every].mean(axis=0))) * 100, 3
        ),
    }


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("dataset", type=Path, help="dataset folder of exported frames (a copy: dtof/ is written)")
    ap.add_argument("--sensor", default="vl53l5cx_8x8")
    ap.add_argument("--spp", default="16,32,64", help="comma-separated samples per sub-pixel")
    ap.add_argument("--frames", type=int, default=6, help="the first N frames")
    ap.add_argument("--seeds", type=int, default=4, help="renderer seeds per spp, and counting seeds")
    ap.add_argument("--reference-spp", type=int, default=1024)
    ap.add_argument("--out", type=Path, required=True)
    args = ap.parse_args(argv)
    from frameio import FrameError, list_frames

    try:
        frames = list_frames(args.dataset)[: args.frames]
    except FrameError as exc:
        raise SystemExit(str(exc)) from None
    spps = [int(x) for x in args.spp.split(",")]
    result = {
        "dataset": str(args.dataset),
        "sensor": args.sensor,
        "frames": [f.name for f in frames],
        "seeds": args.seeds,
        "reference_spp": args.reference_spp,
        "render": render_spread(frames, args.sensor, spps, args.seeds, args.reference_spp),
        "spad": spad_spread(frames, args.sensor, args.seeds),
    }
    args.out.mkdir(parents=True, exist_ok=True)
    (args.out / "transient_spp.json").write_text(json.dumps(result, indent=1))
    spad = result["spad"]
    print(
        "| spp | zones | range spread, median / p90 (mm) | bias vs reference (mm) "
        "| signal spread, median / p90 (%) | render s |"
    )
    print("|---|---|---|---|---|---|")
    for spp, row in result["render"].items():
        print(
            f"| {spp} | {row['zones']} | {row['range_std_mm_median']} / {row['range_std_mm_p90']} | "
            f"{row['range_bias_mm_median']} | {row['signal_std_pct_median']} / {row['signal_std_pct_p90']} | "
            f"{row['render_s_median']} |"
        )
    print(
        f"| SPAD (counting seeds, default render) | {spad['zones']} | {spad['range_std_mm_median']} | | "
        f"{spad['signal_std_pct_median']} | |"
    )
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
