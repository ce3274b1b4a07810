"""The fastest CPU route to a frame: Cycles against the Mitsuba RGB renderer at equal noise.

    python -m bench.renderer_route --out renders/route [--recipes street,indoor_room,...] \\
        [--frame 0] [--width 320] [--height 240] [--reference-spp 512]

For each recipe, frame ``--frame`` (seed 0) is rendered by each renderer at the sample counts of
``SPP`` (Cycles with OpenImageDenoise, as ``dtof render`` does by default; Mitsuba has no denoiser
on CPU) and once more at ``--reference-spp`` (Cycles: adaptive sampling off). Each image is
scored by the PSNR of its rgb.png (8-bit, all channels, after the recipe's camera pipeline)
against its own renderer's reference: the two renderers do not light a scene identically
(``docs/studio.md``), so each is measured against what it converges to. Every render exports the
scene for Mitsuba, as ``dtof render`` does by default (the Mitsuba route needs the export, and a
frame is then ready for ``dtof simulate`` either way), and the time of a route is the frame's
wall time from the manifest (``timings_s.total``: build, export, render, ground truth, photo
pipeline, writes; the Mitsuba route's render runs in a subprocess, its start-up included).

Equal noise: the Mitsuba route's error is Monte Carlo noise, so its mean squared error against
the reference follows ``MSE(n) = a / n + c`` (``c``: the reference's own noise and the camera
pipeline's floor, JPEG and quantisation), fitted to its points; with its time ``t(n) = t0 + k n``
(least squares) that gives the samples, and the seconds, Mitsuba needs for the PSNR of Cycles'
default (16 spp). Writes ``OUT/route.json``, ``OUT/route.png`` (time against PSNR, one panel per
recipe) and prints a Markdown table. Finished renders are reused when run again.
"""

from __future__ import annotations

import argparse
import json
import math
import sys
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parent.parent
if str(ROOT) not in sys.path:
    sys.path.insert(0, str(ROOT))

from bench.bench_studio import psnr  # noqa: E402
from bench.studio_quality_time import render  # noqa: E402
from studio.passes_defaults import DEFAULTS  # noqa: E402

RECIPES = ("indoor_room", "office", "kitchen", "tabletop", "street")
SPP = {"cycles": (4, 8, 16, 32), "mitsuba": (16, 64, 256), "mitsuba_oidn": (4, 16, 64)}
"""Sample counts per route: Cycles with its denoiser (16 spp is ``dtof render``'s default), Mitsuba
without a denoiser (its default) and Mitsuba with Open Image Denoise (``--mitsuba-denoise HIGH``)."""
REFERENCE = {"cycles": "cycles", "mitsuba": "mitsuba", "mitsuba_oidn": "mitsuba"}
"""Route -> the renderer whose reference it is scored against."""
LABELS = {"cycles": "Cycles + OIDN", "mitsuba": "Mitsuba", "mitsuba_oidn": "Mitsuba + OIDN"}
"""Route -> its name in the table and the plot."""
CYCLES_DEFAULT_SPP = DEFAULTS["samples"]


def cycles_default(rows: dict) -> dict:
    """The Cycles point at ``dtof render``'s default sample count."""
    return next(p for p in rows["cycles"] if p["spp"] == CYCLES_DEFAULT_SPP)


def _flags(route: str, spp: int, reference: bool = False) -> list[str]:
    flags = ["--samples", str(spp)]
    if route == "mitsuba":
        return ["--renderer", "mitsuba", *flags]
    if route == "mitsuba_oidn":
        return ["--renderer", "mitsuba", "--mitsuba-denoise", "HIGH", *flags]
    return [*flags, "--adaptive-threshold", "0"] if reference else flags


def mse_from_psnr(psnr_db: float) -> float:
    """Mean squared error in 8-bit code values squared of a PSNR in dB."""
    return 255.0**2 / 10.0 ** (psnr_db / 10.0)


def psnr_from_mse(mse: float) -> float:
    return 10.0 * math.log10(255.0**2 / mse)


def equal_noise(points: list[dict], target_psnr_db: float) -> dict:
    """Samples and seconds a Monte Carlo route (``points``: ``spp``, ``psnr_db``, ``total_s``)
    needs for ``target_psnr_db``: least-squares fits ``MSE(n) = a / n + c`` (``c`` >= 0) and
    ``t(n) = t0 + k n``. ``spp`` is None when the target lies below the fitted floor ``c``."""
    n = np.array([p["spp"] for p in points], dtype=np.float64)
    mse = np.array([mse_from_psnr(p["psnr_db"]) for p in points])
    t = np.array([p["total_s"] for p in points])
    (a, c), *_ = np.linalg.lstsq(np.stack([1.0 / n, np.ones_like(n)], axis=1), mse, rcond=None)
    if c < 0:  # no measurable floor: the pure 1/n law through the points
        a, c = float(np.sum(mse / n) / np.sum(1.0 / n**2)), 0.0
    (k, t0), *_ = np.linalg.lstsq(np.stack([n, np.ones_like(n)], axis=1), t, rcond=None)
    target = mse_from_psnr(target_psnr_db)
    out = {"a": float(a), "floor_mse": float(c), "s_per_spp": float(k), "t0_s": float(t0)}
    if c > 0:
        out["floor_psnr_db"] = round(psnr_from_mse(c), 2)
    if target <= c:
        return {**out, "spp": None, "total_s": None}
    spp = a / (target - c)
    return {**out, "spp": round(float(spp), 1), "total_s": round(float(t0 + k * spp), 2)}


def measure(args) -> dict:
    from frameio import read_rgb

    frame = f"{args.frame:06d}"
    results = {}
    for recipe in args.recipes:
        rows = {}
        for renderer, counts in SPP.items():
            ref_route = REFERENCE[renderer]
            ref_dir = args.out / recipe / f"{ref_route}_reference_{args.reference_spp}spp"
            render(
                recipe, args.frame, ref_dir, _flags(ref_route, args.reference_spp, True), args, export=True
            )
            ref = read_rgb(ref_dir / frame / "rgb.png")
            points = []
            for spp in counts:
                out = args.out / recipe / f"{renderer}_{spp}spp"
                rec = render(recipe, args.frame, out, _flags(renderer, spp), args, export=True)
                t = rec["timings_s"]
                points.append(
                    {
                        "spp": spp,
                        "psnr_db": round(psnr(read_rgb(out / frame / "rgb.png"), ref), 2),
                        "total_s": round(t["total"] - t.get("sample", 0.0), 3),
                        "render_s": t["render"],
                    }
                )
            rows[renderer] = points
        rows["mitsuba_at_cycles_default_psnr"] = equal_noise(rows["mitsuba"], cycles_default(rows)["psnr_db"])
        results[recipe] = rows
    return results


def table(results: dict) -> str:
    """Markdown: per recipe, Cycles' default (s / dB), each Mitsuba point, and raw Mitsuba at equal noise."""
    m_routes = [(r, n) for r in ("mitsuba", "mitsuba_oidn") for n in SPP[r]]
    lines = [
        f"| recipe | {LABELS['cycles']} {CYCLES_DEFAULT_SPP} spp: s / dB | "
        + " | ".join(f"{LABELS[r]} {n} spp: s / dB" for r, n in m_routes)
        + " | Mitsuba at Cycles' PSNR: spp, s |",
        "|---|---|" + "---|" * len(m_routes) + "---|",
    ]
    for recipe, rows in results.items():
        c = cycles_default(rows)
        eq = rows["mitsuba_at_cycles_default_psnr"]
        cells = []
        for r, n in m_routes:
            p = next(p for p in rows[r] if p["spp"] == n)
            cells.append(f"{p['total_s']:.2f} / {p['psnr_db']:.2f}")
        if eq["spp"] is None:
            equal = f"not reached (floor {eq.get('floor_psnr_db', float('nan')):.1f} dB)"
        else:
            equal = f"{eq['spp']:.0f}, {eq['total_s']:.1f} ({eq['total_s'] / c['total_s']:.1f}x)"
        lines.append(
            f"| {recipe} | {c['total_s']:.2f} / {c['psnr_db']:.2f} | " + " | ".join(cells) + f" | {equal} |"
        )
    return "\n".join(lines)


def plot(results: dict, path: Path, width: int, height: int) -> None:
    """Frame time against PSNR (each against its own reference), one panel per recipe."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(1, len(results), figsize=(4.2 * len(results), 3.8), squeeze=False)
    for ax, (recipe, rows) in zip(axes[0], results.items()):
        for i, (route, label) in enumerate(LABELS.items()):
            pts = rows[route]
            ax.plot([p["total_s"] for p in pts], [p["psnr_db"] for p in pts], "o-", c=f"C{i}", label=label)
            for p in pts:
                ax.annotate(
                    f"{p['spp']}",
                    (p["total_s"], p["psnr_db"]),
                    fontsize=7,
                    xytext=(3, 3),
                    textcoords="offset points",
                )
        eq = rows["mitsuba_at_cycles_default_psnr"]
        c = cycles_default(rows)
        ax.axhline(c["psnr_db"], color="0.6", lw=0.8, ls="--")
        if eq["total_s"] is not None:
            ax.plot([eq["total_s"]], [c["psnr_db"]], "x", c="C1", ms=8, label="Mitsuba, equal noise (fit)")
        ax.set_xscale("log")
        ax.set_title(f"{recipe}, {width}x{height}", fontsize=9)
        ax.set_xlabel("frame time, s (log)")
        ax.set_ylabel("PSNR vs own reference, dB")
        ax.grid(alpha=0.3, which="both")
        ax.legend(fontsize=7)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--out", type=Path, required=True, help="output folder (renders, json, plot)")
    parser.add_argument("--recipes", type=lambda s: s.split(","), default=list(RECIPES))
    parser.add_argument("--frame", type=int, default=0, help="frame index (seed 0), default 0")
    parser.add_argument("--reference-spp", type=int, default=512)
    parser.add_argument("--width", type=int, default=320)
    parser.add_argument("--height", type=int, default=240)
    args = parser.parse_args(argv)
    for recipe in args.recipes:
        if not (ROOT / "scenes" / f"{recipe}.toml").is_file():
            parser.error(f"--recipes: no scenes/{recipe}.toml")
    args.out.mkdir(parents=True, exist_ok=True)
    results = measure(args)
    (args.out / "route.json").write_text(json.dumps(results, indent=1) + "\n")
    plot(results, args.out / "route.png", args.width, args.height)
    print(table(results))
    return 0


if __name__ == "__main__":
    sys.exit(main())
