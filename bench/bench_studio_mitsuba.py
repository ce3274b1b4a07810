"""Benchmark: seconds per 640x480 frame, Cycles vs ``--renderer mitsuba``, at equal noise level.

How noise is matched (per recipe, frame 0 of seed 0, Standard view transform, no denoiser on
either side so that both are plain path tracers):

1. At ``MATCH_SIZE`` each renderer renders a high-sample reference of the same frame
   (``REF_SPP``) and Cycles renders the test setting (``CYCLES_SPP`` samples, adaptive sampling
   off). The PSNR of rgb.png against the renderer's OWN reference measures noise only (the two
   renderers' small systematic differences, docs/studio.md, do not count as noise).
2. Mitsuba renders ``MITSUBA_SPP_LADDER``; its PSNR(spp) curve (log-linear interpolation) gives the
   spp with the PSNR of Cycles at ``CYCLES_SPP`` (``mitsuba_matched_spp``).
3. Both render the frame at 640x480 (Cycles at ``CYCLES_SPP``, Mitsuba at the matched spp rounded
   up to a power of two) through the batch CLI; the manifest's timings give seconds per frame
   (``total``: build + render + ground truth + writes + export) and the RGB render alone
   (Mitsuba: its whole subprocess, start-up and ray-cast ground truth included).

Also reported: Cycles' default (16 spp + OpenImageDenoise) seconds per frame, for reference.
Timings come from a 2-core VM shared with other jobs: read the ratios.

    python -m bench.bench_studio_mitsuba
"""

from __future__ import annotations

import json
import math
import sys
import tempfile
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parent.parent
if str(ROOT) not in sys.path:
    sys.path.insert(0, str(ROOT))

from frameio import read_manifest  # noqa: E402
from tests.helpers.studio_runs import run_render  # noqa: E402

RECIPES = ("indoor_room", "office", "kitchen", "street", "tabletop")
MATCH_SIZE = (160, 120)
REF_SPP = 512
CYCLES_SPP = 16
MITSUBA_SPP_LADDER = (8, 16, 32, 64)


def _render(
    out: Path, recipe: str, renderer: str, spp: int, size: tuple[int, int], denoise: bool = False
) -> dict:
    args = [
        "--recipe",
        str(ROOT / "scenes" / f"{recipe}.toml"),
        "--count",
        "1",
        "--seed",
        "0",
        "--out",
        str(out),
        "--width",
        str(size[0]),
        "--height",
        str(size[1]),
        "--view-transform",
        "Standard",
        "--renderer",
        renderer,
        "--threads",
        "0",
    ]
    if renderer == "cycles":
        args += ["--samples", str(spp)] + ([] if denoise else ["--no-denoise", "--adaptive-threshold", "0"])
    else:
        args += ["--mitsuba-spp", str(spp)]
    proc = run_render(args, timeout_s=3600)
    if proc.returncode != 0:
        raise RuntimeError(f"{recipe} {renderer} {spp} spp: render failed\n{proc.stderr[-2000:]}")
    return read_manifest(out, strict=True)["000000"]


def _rgb(folder: Path) -> np.ndarray:
    from frameio import read_rgb

    return read_rgb(folder / "000000" / "rgb.png").astype(np.float64)


def _psnr(a: np.ndarray, ref: np.ndarray) -> float:
    mse = float(np.mean((a - ref) ** 2))
    return float("inf") if mse == 0 else 10.0 * math.log10(255.0**2 / mse)


def _matched_spp(ladder: list[tuple[int, float]], target_db: float) -> float:
    """spp at which the PSNR(log2 spp) polyline reaches ``target_db`` (extrapolated at 3 dB/doubling
    beyond the ladder, the 1/spp variance law)."""
    for (s0, p0), (s1, p1) in zip(ladder, ladder[1:]):
        if p0 <= target_db <= p1 and p1 > p0:
            f = (target_db - p0) / (p1 - p0)
            return 2.0 ** (math.log2(s0) + f * (math.log2(s1) - math.log2(s0)))
    if target_db < ladder[0][1]:
        return ladder[0][0] * 2.0 ** ((target_db - ladder[0][1]) / 3.0103)
    return ladder[-1][0] * 2.0 ** ((target_db - ladder[-1][1]) / 3.0103)


def run(quick: bool = True) -> dict:
    recipes = RECIPES
    results: dict = {
        "method": (
            f"PSNR of rgb.png vs the renderer's own {REF_SPP}-spp reference at "
            f"{MATCH_SIZE[0]}x{MATCH_SIZE[1]}; "
            f"Mitsuba spp interpolated to Cycles' PSNR at {CYCLES_SPP} spp (no denoiser on either), "
            "then both timed at 640x480"
        ),
        "recipes": {},
    }
    with tempfile.TemporaryDirectory(prefix="bench_studio_mitsuba_") as tmp:
        tmp = Path(tmp)
        for recipe in recipes:
            r: dict = {}
            d = tmp / recipe
            _render(d / "c_ref", recipe, "cycles", REF_SPP, MATCH_SIZE)
            _render(d / "m_ref", recipe, "mitsuba", REF_SPP, MATCH_SIZE)
            _render(d / "c_test", recipe, "cycles", CYCLES_SPP, MATCH_SIZE)
            c_ref, m_ref = _rgb(d / "c_ref"), _rgb(d / "m_ref")
            r["cycles_psnr_db"] = round(_psnr(_rgb(d / "c_test"), c_ref), 2)
            ladder = []
            for spp in MITSUBA_SPP_LADDER:
                _render(d / f"m_{spp}", recipe, "mitsuba", spp, MATCH_SIZE)
                ladder.append((spp, _psnr(_rgb(d / f"m_{spp}"), m_ref)))
            r["mitsuba_psnr_db"] = {str(s): round(p, 2) for s, p in ladder}
            matched = _matched_spp(ladder, r["cycles_psnr_db"])
            spp = max(1, 2 ** math.ceil(math.log2(max(matched, 1.0))))
            r["mitsuba_matched_spp"] = round(matched, 1)
            r["mitsuba_spp_used"] = spp
            r["cycles_vs_mitsuba_bias_mad_255"] = round(float(np.abs(c_ref - m_ref).mean()), 2)
            c = _render(d / "c_640", recipe, "cycles", CYCLES_SPP, (640, 480))["timings_s"]
            m = _render(d / "m_640", recipe, "mitsuba", spp, (640, 480))["timings_s"]
            r["cycles_s_per_frame"] = c["total"]
            r["cycles_render_s"] = c["render"]
            r["mitsuba_s_per_frame"] = m["total"]
            r["mitsuba_render_s"] = m["render"]
            r["mitsuba_rgb_render_only_s"] = m["mitsuba_render"]
            r["speedup_cycles_over_mitsuba"] = round(c["total"] / m["total"], 2)
            if not quick:
                dn = _render(d / "c_640_default", recipe, "cycles", 16, (640, 480), denoise=True)["timings_s"]
                r["cycles_default_denoised_s_per_frame"] = dn["total"]
            results["recipes"][recipe] = r
            print(recipe, json.dumps(r), file=sys.stderr, flush=True)
    return results


if __name__ == "__main__":
    print(json.dumps(run(quick="--full" not in sys.argv), indent=2))
