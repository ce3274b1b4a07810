"""Depth distributions of rendered datasets beside real RGB-D captures (issue 26: "report our depth
histograms beside the dev set's").

    python tools/depth_histograms.py renders/A renders/B ... \\
        [--real ../shared/real-samples/rgbd-open3d] [--arkit ../shared/real-samples/arkit] \\
        [--plot docs/figures/studio/depth_histograms.png] [--json out.json]

Rendered frames: ``z_depth.exr`` of every frame folder (metres along the optical axis, 0 = no
surface). Real frames: the sensor depth of ``rgbd-open3d`` (Redwood, TUM, SUN RGB-D and NYU raw,
each decoded and, for NYU, registered into the RGB camera by ``datasets.rgbd_open3d``, the
importer users run) and the ARKit depth map of ``arkit/arkit_depth.png`` (uint16 mm, 256x192),
both metres. Depth is pooled over the valid pixels of each source, every frame weighing by its
valid pixels.

Prints per source the frames, the valid share and the 5th, 25th, 50th, 75th and 95th depth
percentiles; ``--plot`` draws the histograms (share of valid pixels per logarithmic bin,
0.1-100 m), the rendered datasets solid and the real sources dashed. This script lives in tools/
because it uses OpenCV and matplotlib, which studio/ may not import (design.md section 2).
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parent.parent
if str(ROOT) not in sys.path:
    sys.path.insert(0, str(ROOT))

BINS_M = np.geomspace(0.1, 100.0, 61)
"""Histogram bin edges, metres: 20 logarithmic bins a decade."""
PERCENTILES = (5, 25, 50, 75, 95)


def rendered_depths(dataset: Path):
    """(frame name, z_depth in metres) of every frame folder of ``dataset`` with a z_depth.exr."""
    from frameio import read_exr

    for z in sorted(dataset.glob("*/z_depth.exr")):
        yield z.parent.name, np.asarray(read_exr(z), np.float64)


REAL_GROUPS = {
    "redwood": "Redwood (PrimeSense)",
    "tum": "NYU + SUN RGB-D + TUM (Kinect v1 and others)",
    "sun_rgbd": "NYU + SUN RGB-D + TUM (Kinect v1 and others)",
    "nyu_raw": "NYU + SUN RGB-D + TUM (Kinect v1 and others)",
}
"""rgbd-open3d part -> the curve it is pooled into: the five Redwood frames are one scan of one
room, the other three frames one each of three datasets' rooms."""


def real_depths(folder: Path) -> dict[str, list[np.ndarray]]:
    """Sensor depth maps (metres) of an rgbd-open3d folder, decoded by its importer, grouped by
    :data:`REAL_GROUPS`."""
    from datasets import rgbd_open3d

    groups: dict[str, list[np.ndarray]] = {}
    for frame in rgbd_open3d.scan(folder, None, {}):
        group = REAL_GROUPS.get(frame.source_id.split("/")[0], frame.source_id)
        groups.setdefault(group, []).append(np.asarray(rgbd_open3d.load(frame).z_depth, np.float64))
    return groups


def arkit_depths(folder: Path):
    """(name, depth in metres) of ``folder/arkit_depth.png`` (uint16 millimetres, 0 = none)."""
    import cv2

    path = folder / "arkit_depth.png"
    raw = cv2.imread(str(path), cv2.IMREAD_UNCHANGED)
    if raw is None or raw.dtype != np.uint16:
        raise SystemExit(f"{path}: not a uint16 PNG")
    yield "arkit", raw.astype(np.float64) / 1000.0


def summarise(depths: list[np.ndarray]) -> dict:
    """Valid share, percentiles (m) and the histogram (share per :data:`BINS_M` bin) of the valid
    pixels (finite and > 0) of all ``depths`` pooled."""
    valid = [d[np.isfinite(d) & (d > 0)] for d in depths]
    values = np.concatenate(valid) if valid else np.zeros(0)
    pixels = sum(d.size for d in depths)
    if values.size == 0:
        raise ValueError("no valid depth")
    hist, _ = np.histogram(np.clip(values, BINS_M[0], BINS_M[-1]), bins=BINS_M)
    return {
        "frames": len(depths),
        "valid_share": round(values.size / pixels, 4),
        "percentiles_m": {str(p): round(float(np.percentile(values, p)), 3) for p in PERCENTILES},
        "histogram": (hist / values.size).round(5).tolist(),
    }


def plot(results: dict[str, dict], real: set[str], path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    centres = np.sqrt(BINS_M[:-1] * BINS_M[1:])
    fig, ax = plt.subplots(figsize=(8, 4.2), dpi=120)
    for name, r in results.items():
        style = dict(ls="--", lw=1.6) if name in real else dict(ls="-", lw=1.3)
        label = (
            f"{name} ({r['frames']} frame{'s' * (r['frames'] != 1)}, median {r['percentiles_m']['50']:.2f} m)"
        )
        ax.plot(centres, r["histogram"], label=label, **style)
    ax.set_xscale("log")
    ax.set_xlim(BINS_M[0], BINS_M[-1])
    ax.set_xlabel("depth z (m)")
    ax.set_ylabel("share of valid pixels per bin (20 bins a decade)")
    ax.set_title("Depth of rendered frames (solid) and real captures (dashed)")
    ax.grid(True, which="both", alpha=0.25)
    ax.legend(fontsize=7, loc="upper right")
    fig.tight_layout()
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path)
    plt.close(fig)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("datasets", nargs="*", type=Path, help="rendered dataset folders")
    ap.add_argument("--real", type=Path, action="append", default=[], help="an rgbd-open3d folder")
    ap.add_argument("--arkit", type=Path, action="append", default=[], help="a folder with arkit_depth.png")
    ap.add_argument("--plot", type=Path, help="write the histogram figure here (PNG)")
    ap.add_argument("--json", type=Path, help="write the summary here")
    args = ap.parse_args(argv)
    if not (args.datasets or args.real or args.arkit):
        ap.error("give rendered dataset folders, --real or --arkit")
    sources = [(d.name or str(d), [z for _, z in rendered_depths(d)], False) for d in args.datasets]
    for folder in args.real:
        sources += [(f"real: {group}", maps, True) for group, maps in real_depths(folder).items()]
    sources += [("real: ARKit (iPhone LiDAR)", [z for _, z in arkit_depths(p)], True) for p in args.arkit]
    results: dict[str, dict] = {}
    real: set[str] = set()
    for name, depths, is_real in sources:
        if not depths:
            raise SystemExit(f"{name}: no depth maps found")
        try:
            results[name] = summarise(depths)
        except ValueError as exc:
            raise SystemExit(f"{name}: {exc}") from None
        if is_real:
            real.add(name)
        r = results[name]
        p = r["percentiles_m"]
        print(
            f"{name}: {r['frames']} frames, valid {r['valid_share']:.2f}, depth p5/p25/p50/p75/p95 "
            f"{p['5']:.2f} / {p['25']:.2f} / {p['50']:.2f} / {p['75']:.2f} / {p['95']:.2f} m"
        )
    if args.plot:
        plot(results, real, args.plot)
        print(f"wrote {args.plot}")
    if args.json:
        args.json.write_text(json.dumps({"bins_m": BINS_M.round(5).tolist(), **results}, indent=1) + "\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())
