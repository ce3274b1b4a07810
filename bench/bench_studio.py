"""Benchmark of the studio: seconds per frame and overhead per recipe and resolution.

For each recipe at 320x240 and 640x480 with the default quality (``studio/passes_defaults.py``),
a batch is rendered in a subprocess (pip bpy) and the per-frame timings of ``manifest.jsonl``
are summarised (medians over frames):

- ``s_per_frame``: wall time of a frame (sampling, build, both renders, writes, export);
- ``render_s``: the Cycles beauty (RGB) render alone;
- ``gt_render_s``: the 1-sample ground-truth render (depth, normals, ids, AOVs);
- ``overhead_ratio``: (scene build + writes + export) / render_s, the issue's definition;
- ``overhead_ratio_incl_gt``: the same with the ground-truth render counted as overhead.

With ``quick=False`` it also measures the quality/time trade-off behind the defaults: one frame
per recipe at 320x240 rendered with several sample counts (denoised) and compared with a
1024-sample denoised reference (PSNR of rgb.png, dB).

    python -m bench.bench_studio            # or: python -m bench.run_all --only studio
"""

from __future__ import annotations

import json
import statistics
import sys
import tempfile
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parent.parent
if str(ROOT) not in sys.path:
    sys.path.insert(0, str(ROOT))

from frameio import read_manifest  # noqa: E402
from tests.helpers.studio_runs import batch_args, run_render  # noqa: E402

RECIPES = ("indoor_room", "office", "kitchen", "street", "tabletop")


def _batch(
    out: Path, recipe: str, count: int, width: int, height: int, extra: list[str] | None = None
) -> list[dict]:
    args = [*batch_args(ROOT / "scenes" / f"{recipe}.toml", out, count, 0, width, height), *(extra or [])]
    proc = run_render(args, timeout_s=3600)
    if proc.returncode != 0:
        raise RuntimeError(f"{recipe} {width}x{height}: render failed\n{proc.stderr[-2000:]}")
    return [r for _, r in sorted(read_manifest(out, strict=True).items())]


def _summary(records: list[dict]) -> dict:
    t = [r["timings_s"] for r in records if r["status"] == "ok"]

    def med(key):
        return round(statistics.median(x[key] for x in t), 4)

    overhead = [(x["build"] + x["write"] + x["export"]) / x["render"] for x in t]
    overhead_gt = [
        (x["build"] + x["write"] + x["export"] + x["ground_truth_render"]) / x["render"] for x in t
    ]
    return {
        "frames": len(t),
        "s_per_frame": med("total"),
        "render_s": med("render"),
        "gt_render_s": med("ground_truth_render"),
        "build_s": med("build"),
        "write_s": med("write"),
        "export_s": med("export"),
        "overhead_ratio": round(statistics.median(overhead), 4),
        "overhead_ratio_incl_gt": round(statistics.median(overhead_gt), 4),
    }


def psnr(a: np.ndarray, b: np.ndarray) -> float:
    """PSNR in dB of two 8-bit images (inf when equal)."""
    mse = float(np.mean((a.astype(np.float64) - b.astype(np.float64)) ** 2))
    return float("inf") if mse == 0 else 10 * np.log10(255.0**2 / mse)


def _quality_sweep(tmp: Path, samples=(8, 16, 32, 64), reference: int = 1024) -> dict:
    from frameio import read_rgb

    out = {}
    for recipe in RECIPES:
        rows = {}
        ref_dir = tmp / f"q_{recipe}_ref"
        _batch(
            ref_dir,
            recipe,
            1,
            320,
            240,
            ["--samples", str(reference), "--adaptive-threshold", "0.005", "--no-mitsuba"],
        )
        ref = read_rgb(ref_dir / "000000" / "rgb.png")
        for spp in samples:
            d = tmp / f"q_{recipe}_{spp}"
            rec = _batch(d, recipe, 1, 320, 240, ["--samples", str(spp), "--no-mitsuba"])[-1]
            rows[str(spp)] = {
                "psnr_db": round(psnr(read_rgb(d / "000000" / "rgb.png"), ref), 2),
                "render_s": rec["timings_s"]["render"],
            }
        out[recipe] = rows
    return {"reference_samples": reference, "by_recipe": out}


def run(quick: bool = True) -> dict:
    count = 1 if quick else 3
    results: dict = {
        "defaults": json.loads(json.dumps(__import__("studio.passes_defaults").passes_defaults.DEFAULTS)),
        "frames_per_case": count,
        "device": "cpu",
    }
    with tempfile.TemporaryDirectory(prefix="bench_studio_") as tmp:
        tmp = Path(tmp)
        for recipe in RECIPES:
            for w, h in ((320, 240), (640, 480)):
                results[f"{recipe}_{w}x{h}"] = _summary(_batch(tmp / f"{recipe}_{w}", recipe, count, w, h))
        if not quick:
            results["quality_sweep_320x240"] = _quality_sweep(tmp)
    return results


if __name__ == "__main__":
    print(json.dumps(run(quick="--full" not in sys.argv), indent=2))
