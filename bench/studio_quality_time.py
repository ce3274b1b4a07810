"""Render time against image quality for the RGB render's sampling and denoiser settings.

    python -m bench.studio_quality_time --out renders/quality [--recipes street,indoor_room] \\
        [--frame 0] [--repeats 2] [--reference-spp 512] [--width 640] [--height 480]

Renders frame ``--frame`` (seed 0) of each recipe with every configuration of ``CONFIGS`` (the
default quality, fewer and more samples, cheaper OpenImageDenoise settings), ``--repeats`` times
in alternating order so that every configuration sees the same machine load, and once as a
reference (``--reference-spp`` samples, adaptive sampling off, denoised). All renders are
``--no-mitsuba`` and the same scene (same seed and frame). For each configuration it reports the
median beauty render time (``timings_s.render``: Cycles path tracing and denoising) and the PSNR
of rgb.png (8-bit, all channels) against the reference. It extends ``bench.bench_studio``'s
quality sweep (samples only, 320x240, one run each) with the denoiser settings, the 640x480 the
speed target is about, and interleaved repeats.

Writes ``OUT/quality_time.json``, ``OUT/quality_time.png`` (render s against PSNR per recipe),
``OUT/error_maps.png`` (each configuration's rgb.png and its error against the reference) and
prints a Markdown table. Finished renders are reused when run again.
"""

from __future__ import annotations

import argparse
import json
import statistics
import sys
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parent.parent
if str(ROOT) not in sys.path:
    sys.path.insert(0, str(ROOT))

from bench.bench_studio import psnr  # noqa: E402
from frameio import frame_name, manifest_path, read_manifest  # noqa: E402
from tests.helpers.studio_runs import batch_args, run_render  # noqa: E402

CONFIGS = {
    "16 spp, HIGH / ACCURATE (default)": [],
    "12 spp": ["--samples", "12"],
    "10 spp": ["--samples", "10"],
    "24 spp": ["--samples", "24"],
    "16 spp, BALANCED": ["--denoise-quality", "BALANCED"],
    "16 spp, FAST prefilter": ["--denoise-prefilter", "FAST"],
    "16 spp, no prefilter": ["--denoise-prefilter", "NONE"],
    "12 spp, BALANCED": ["--samples", "12", "--denoise-quality", "BALANCED"],
    "10 spp, BALANCED": ["--samples", "10", "--denoise-quality", "BALANCED"],
    "16 spp, blue noise": ["--sampling-pattern", "BLUE_NOISE"],
    "14 spp, blue noise": ["--samples", "14", "--sampling-pattern", "BLUE_NOISE"],
    "12 spp, blue noise": ["--samples", "12", "--sampling-pattern", "BLUE_NOISE"],
    "16 spp, light tree off": ["--light-tree", "off"],
    "18 spp, light tree off": ["--samples", "18", "--light-tree", "off"],
    "20 spp, light tree off": ["--samples", "20", "--light-tree", "off"],
}
"""Configuration label -> extra ``studio/render.py`` arguments."""


def render(recipe: str, frame: int, out: Path, extra: list[str], args, export: bool = False) -> dict:
    """The manifest record of frame ``frame`` of ``recipe`` rendered into ``out`` (reused if there);
    with ``export`` the frame is also exported for Mitsuba (the default of ``dtof render``, and
    what ``--renderer mitsuba`` needs), else ``--no-mitsuba``."""
    if not manifest_path(out).is_file():
        proc = run_render(
            [
                *batch_args(ROOT / "scenes" / f"{recipe}.toml", out, frame + 1, 0, args.width, args.height),
                "--frames",
                str(frame),
                *([] if export else ["--no-mitsuba"]),
                *extra,
            ],
            timeout_s=3600,
        )
        if proc.returncode != 0:
            raise SystemExit(f"{recipe} {' '.join(extra)}: render failed\n{proc.stderr[-2000:]}")
    record = read_manifest(out, strict=True).get(frame_name(frame), {})
    if record.get("status") != "ok":
        raise SystemExit(f"{out}: frame {frame_name(frame)} has no finished render record in its manifest")
    return record


def measure(args) -> dict:
    from frameio import read_rgb

    results = {}
    configs = getattr(args, "configs", None) or list(CONFIGS)
    for recipe in args.recipes:
        base = args.out / recipe
        ref_dir = base / f"reference_{args.reference_spp}spp"
        ref_extra = ["--samples", str(args.reference_spp), "--adaptive-threshold", "0"]
        render(recipe, args.frame, ref_dir, ref_extra, args)
        ref = read_rgb(ref_dir / f"{args.frame:06d}" / "rgb.png")
        times = {label: [] for label in configs}
        quality = {}
        for rep in range(args.repeats):
            labels = list(configs) if rep % 2 == 0 else list(reversed(configs))
            for label in labels:
                out = base / f"{_slug(label)}_r{rep}"
                rec = render(recipe, args.frame, out, CONFIGS[label], args)
                times[label].append(rec["timings_s"]["render"])
                quality[label] = psnr(read_rgb(out / f"{args.frame:06d}" / "rgb.png"), ref)
        results[recipe] = {
            label: {
                "render_s": round(statistics.median(times[label]), 3),
                "render_s_runs": times[label],
                "psnr_db": round(quality[label], 2),
            }
            for label in configs
        }
    return results


def _slug(label: str) -> str:
    return "".join(c if c.isalnum() else "_" for c in label).strip("_").lower()


def table(results: dict) -> str:
    """Markdown table: one row per configuration, render s / PSNR dB per recipe."""
    recipes = list(results)
    lines = [
        "| configuration | " + " | ".join(f"{r} render s / PSNR dB" for r in recipes) + " |",
        "|---|" + "---|" * len(recipes),
    ]
    for label in results[recipes[0]]:
        cells = [f"{results[r][label]['render_s']:.2f} / {results[r][label]['psnr_db']:.2f}" for r in recipes]
        lines.append(f"| {label} | " + " | ".join(cells) + " |")
    return "\n".join(lines)


def plot(results: dict, path: Path, size: str = "640x480") -> None:
    """Render time against PSNR, one panel per recipe, each configuration labelled; ``size``: the
    frames' width x height, for the titles."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(1, len(results), figsize=(5.5 * len(results), 4.2), squeeze=False)
    for ax, (recipe, rows) in zip(axes[0], results.items()):
        default = rows.get(next(iter(CONFIGS)))
        for i, (label, row) in enumerate(rows.items()):
            is_default = row is default
            ax.scatter(row["render_s"], row["psnr_db"], s=40, c="C3" if is_default else "C0", zorder=3)
            ax.annotate(  # alternate above/below so that neighbouring labels do not overlap
                label,
                (row["render_s"], row["psnr_db"]),
                fontsize=7,
                xytext=(5, 4 if i % 2 == 0 else -10),
                textcoords="offset points",
            )
        if default is not None:
            ax.axvline(default["render_s"], color="0.7", lw=0.8, ls="--")
        ax.set_title(f"{recipe}: beauty render, {size} frame")
        ax.set_xlabel("render time, s (median)")
        ax.set_ylabel("PSNR vs reference, dB")
        ax.grid(alpha=0.3)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


ERROR_GAIN = 16.0
"""Error maps show ``ERROR_GAIN`` x |rgb - reference| (mean over channels, 8-bit units / 255)."""


def abs_error(rgb: np.ndarray, ref: np.ndarray) -> np.ndarray:
    """HxW mean over channels of |rgb - ref| of two 8-bit images, in 0..1 (1 = 255 code values)."""
    return np.abs(rgb.astype(np.float64) - ref.astype(np.float64)).mean(axis=2) / 255.0


def error_maps(args, results: dict, path: Path, crop: int = 160, dpi: int = 100) -> None:
    """For each recipe, one row per configuration: the rgb.png of its first repeat, its error map
    against the reference (``ERROR_GAIN`` x mean |difference|, grey scale), and a ``crop`` x ``crop``
    px close-up of that error where the default's error is largest; titles give the PSNR."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from frameio import read_rgb

    rows = [(recipe, label) for recipe in results for label in results[recipe]]
    fig, axes = plt.subplots(len(rows), 3, figsize=(10.5, 2.6 * len(rows)), squeeze=False)
    frame = f"{args.frame:06d}"
    refs = {
        r: read_rgb(args.out / r / f"reference_{args.reference_spp}spp" / frame / "rgb.png") for r in results
    }
    spots = {}
    for (recipe, label), ax in zip(rows, axes):
        rgb = read_rgb(args.out / recipe / f"{_slug(label)}_r0" / frame / "rgb.png")
        err = abs_error(rgb, refs[recipe])
        if recipe not in spots:  # the close-up follows the first configuration's worst block
            h, w = err.shape
            c = min(crop, h, w)
            blocks = err[: h - h % c, : w - w % c].reshape(h // c, c, w // c, c).mean(axis=(1, 3))
            by, bx = np.unravel_index(np.argmax(blocks), blocks.shape)
            spots[recipe] = (by * c, bx * c, c)
        y, x, c = spots[recipe]
        shown = np.clip(err * ERROR_GAIN, 0.0, 1.0)
        ax[0].imshow(rgb)
        ax[0].add_patch(plt.Rectangle((x, y), c, c, fill=False, edgecolor="r", lw=1))
        ax[1].imshow(shown, cmap="gray", vmin=0, vmax=1)
        ax[2].imshow(shown[y : y + c, x : x + c], cmap="gray", vmin=0, vmax=1, interpolation="nearest")
        psnr_db = results[recipe][label]["psnr_db"]
        ax[0].set_title(f"{recipe}: {label}", fontsize=8)
        ax[1].set_title(
            f"{ERROR_GAIN:g} x |error| vs {args.reference_spp} spp, PSNR {psnr_db:.2f} dB", fontsize=8
        )
        ax[2].set_title("close-up (red box)", fontsize=8)
        for a in ax:
            a.axis("off")
    fig.tight_layout()
    fig.savefig(path, dpi=dpi)
    plt.close(fig)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--out", type=Path, required=True, help="output folder (renders, json, plot)")
    parser.add_argument("--recipes", type=lambda s: s.split(","), default=["street", "indoor_room"])
    parser.add_argument("--frame", type=int, default=0, help="frame index (seed 0), default 0")
    parser.add_argument("--repeats", type=int, default=2, help="timed renders per configuration")
    parser.add_argument(
        "--configs",
        type=lambda s: s.split(","),
        default=None,
        help="comma-separated slugs of the CONFIGS to run (e.g. 16_spp__blue_noise), default all",
    )
    parser.add_argument("--reference-spp", type=int, default=512)
    parser.add_argument("--width", type=int, default=640)
    parser.add_argument("--height", type=int, default=480)
    args = parser.parse_args(argv)
    for recipe in args.recipes:
        if not (ROOT / "scenes" / f"{recipe}.toml").is_file():
            parser.error(f"--recipes: no scenes/{recipe}.toml")
    if args.configs is not None:  # slugs -> labels (measure() takes every configuration without)
        slugs = {_slug(label): label for label in CONFIGS}
        unknown = [c for c in args.configs if c not in slugs]
        if unknown:
            parser.error(f"--configs {','.join(unknown)}: not among {', '.join(slugs)}")
        args.configs = [slugs[c] for c in args.configs]
    args.out.mkdir(parents=True, exist_ok=True)
    results = measure(args)
    (args.out / "quality_time.json").write_text(json.dumps(results, indent=1) + "\n")
    plot(results, args.out / "quality_time.png", f"{args.width}x{args.height}")
    error_maps(args, results, args.out / "error_maps.png")
    print(table(results))
    return 0


if __name__ == "__main__":
    sys.exit(main())
