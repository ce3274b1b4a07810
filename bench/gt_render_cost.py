"""Where the ground-truth render's seconds go: the per-pixel shading of the frame's materials, or
Cycles' fixed costs per render (issue 30's fixed costs).

    python -m bench.gt_render_cost renders/simspeed30/office/000001 [more frame folders] \\
        --out renders/gt_cost [--repeats 3]

Runs in this Python (pip ``bpy``). For each frame folder it builds the frame's ``spec.json``
(``studio.build.build_scene``, the recipe folder ``scenes/`` for relative mesh paths), renders its
beauty once at 2 samples (so that the ground truth follows a beauty render, as in ``dtof render``,
with Cycles' persistent data), then times ``studio.passes.render_ground_truth`` ``--repeats``
times in each of four set-ups:

- ``as rendered``: the ground-truth render of ``dtof render`` (1 sample, 0 bounces, lamps off,
  the AOV passes on), EXR written;
- ``1 % of the pixels``: the same on a film of a tenth of each side (64x48 for a 640x480 frame;
  at least 16 px a side): what a render costs that does not scale with the pixels (scene sync,
  shader compilation, film set-up);
- ``no file``: the render operator without writing the EXR;
- ``plain material``: every mesh given one plain Principled BSDF (the AOV passes stay), no file:
  the frame's pattern shading taken out.

Prints a Markdown table (median seconds) and writes ``OUT/gt_render_cost.json``.
"""

from __future__ import annotations

import argparse
import json
import math
import statistics
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
if str(ROOT) not in sys.path:
    sys.path.insert(0, str(ROOT))

SETUPS = ("as rendered", "1 % of the pixels", "no file", "plain material")
"""The ground-truth render set-ups measured, in order (see the module docstring)."""


def _timed(fn, repeats: int) -> list[float]:
    out = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        fn()
        out.append(round(time.perf_counter() - t0, 4))
    return out


def measure_frame(frame: Path, work: Path, repeats: int) -> dict:
    """Seconds of each set-up of :data:`SETUPS` for the frame folder ``frame``."""
    import bpy

    from scenes.spec import read_spec
    from studio.build import build_scene, reset_scene
    from studio.passes import (
        RenderSettings,
        _bump_strengths,
        _lights_off,
        configure,
        render_beauty,
        render_ground_truth,
    )

    scene = bpy.context.scene
    settings = RenderSettings(samples=2, denoise=False)
    configure(scene, settings)
    spec = read_spec(frame)
    reset_scene(scene)
    build_scene(scene, spec, ROOT / "scenes")
    exr = work / "ground_truth.exr"
    render_beauty(scene, settings, work / "beauty.png", seed=1)
    render_ground_truth(scene, exr)  # the first one compiles the shaders with the AOVs
    times = {"as rendered": _timed(lambda: render_ground_truth(scene, exr), repeats)}
    small = max(10, math.ceil(1600 / min(spec.camera.width, spec.camera.height)))  # >= 16 px a side
    scene.render.resolution_percentage = min(100, small)
    try:
        times["1 % of the pixels"] = _timed(lambda: render_ground_truth(scene, exr), repeats)
    finally:
        scene.render.resolution_percentage = 100

    meshes = sum(1 for o in scene.objects if o.type == "MESH")
    materials = len({slot.material.name for o in scene.objects for slot in o.material_slots if slot.material})

    def render_only() -> None:
        bpy.ops.render.render(write_still=False)

    render_ground_truth(scene, exr)  # leaves its samples, bounces, filter and passes in place
    saved = _bump_strengths({})  # as render_ground_truth has them: no bump, lamps off
    try:
        with _lights_off(scene):
            times["no file"] = _timed(render_only, repeats)
            plain = bpy.data.materials.new("dtof_bench_plain")
            for obj in scene.objects:
                if obj.type == "MESH":
                    for slot in obj.material_slots:
                        slot.material = plain
            render_only()  # compiles the one shader
            times["plain material"] = _timed(render_only, repeats)
    finally:
        _bump_strengths(saved)
    return {
        "frame": str(frame),
        "size": [spec.camera.width, spec.camera.height],
        "small_film_percent": min(100, small),
        "meshes": meshes,
        "materials": materials,
        "seconds": times,
        "median_s": {k: round(statistics.median(v), 4) for k, v in times.items()},
    }


def table(rows: list[dict]) -> str:
    lines = [
        "| frame | " + " | ".join(SETUPS) + " |",
        "|---|" + "---|" * len(SETUPS),
    ]
    for r in rows:
        name = "/".join(Path(r["frame"]).parts[-2:])
        lines.append(f"| {name} | " + " | ".join(f"{r['median_s'][s]:.3f}" for s in SETUPS) + " |")
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("frames", nargs="+", type=Path, help="frame folders with a spec.json")
    ap.add_argument("--out", type=Path, required=True, help="folder for gt_render_cost.json")
    ap.add_argument("--repeats", type=int, default=3, help="timed renders per set-up, >= 1")
    args = ap.parse_args(argv)
    if args.repeats < 1:
        ap.error(f"--repeats {args.repeats}: must be >= 1")
    for frame in args.frames:
        if not (frame / "spec.json").is_file():
            ap.error(f"{frame}: no spec.json in this folder")
    args.out.mkdir(parents=True, exist_ok=True)
    from studio.console import silenced_stdout

    with silenced_stdout():  # Blender's "Saved: ..." lines, which would interleave with the table
        rows = [measure_frame(f.resolve(), args.out, args.repeats) for f in args.frames]
    (args.out / "gt_render_cost.json").write_text(json.dumps(rows, indent=1) + "\n")
    print(table(rows))
    return 0


if __name__ == "__main__":
    sys.exit(main())
