"""``--renderer mitsuba``: run the Mitsuba camera renderer on a frame folder in a SUBPROCESS.

Blender's Python (and the studio room) has no mitsuba, so the batch writes the frame's
``camera.json``, ``spec.json`` and ``scene/`` into its temporary folder and then runs
``<mitsuba python> -m studio.mitsuba.camera_render <tmp folder> ...``, which writes ``rgb.png`` and
the ground-truth maps there, before the batch renames the folder. Nothing here imports mitsuba.
"""

from __future__ import annotations

import dataclasses
import importlib.util
import json
import os
import subprocess
import sys
import time
from pathlib import Path

from frameio.errors import ConfigError

ROOT = Path(__file__).resolve().parents[2]
"""The repository root (the folder holding `studio/`), where the renderer subprocess runs."""
MITSUBA_VIEW_TRANSFORMS = ("Standard", "AgX", "Raw")
"""View transforms the Mitsuba renderer reproduces (AgX through an analytic fit, docs/studio.md)."""
MITSUBA_LINEAR_RGB = "rgb_linear.exr"
"""The linear render ``studio.mitsuba.camera_render --linear-exr`` writes beside rgb.png (HxWx3
linear Rec.709; the batch finishes it with the lens warp and [photo] effects, then deletes it)."""


@dataclasses.dataclass(frozen=True)
class MitsubaSettings:
    """How ``--renderer mitsuba`` renders a frame."""

    python: str
    """Interpreter with mitsuba installed (absolute path)."""
    variant: str | None = None
    """Mitsuba variant; None = ``cuda_ad_rgb`` where a CUDA device is usable, else ``llvm_ad_rgb``."""
    spp: int = 64
    """Samples per pixel of the RGB render, 1..65536."""
    denoise_quality: str | None = None
    """Open Image Denoise on the render at HIGH / BALANCED / FAST (``studio.mitsuba.oidn``,
    ``--mitsuba-denoise``); None = no denoiser."""
    denoise_prefilter: str = "FAST"
    """How the denoiser's albedo and normal guides are cleaned: ACCURATE / FAST / NONE. FAST
    (guides as rendered, ``cleanAux`` off): on a 320x240 room at 64 spp it scored 31.8 dB against
    ACCURATE's 31.0 (a 512-spp reference), and it skips the two guide filters."""
    max_depth: int = 14
    """Mitsuba path length including the camera segment: Cycles bounces + 2 (both give direct light
    only at their minimum, 0 bounces and max_depth 2)."""
    timeout_s: float = 3600.0
    """Wall-clock limit of one frame's Mitsuba process, seconds."""


def _can_import_mitsuba(python: str) -> bool:
    try:
        proc = subprocess.run(
            [
                python,
                "-c",
                "import importlib.util, sys; sys.exit(importlib.util.find_spec('mitsuba') is None)",
            ],
            capture_output=True,
            timeout=60,
        )
    except (OSError, subprocess.TimeoutExpired):
        return False
    return proc.returncode == 0


def resolve_mitsuba_python(requested: str | None = None) -> str:
    """The interpreter for the Mitsuba renderer: ``requested`` if given (it must be able to import
    mitsuba), else this interpreter when it has mitsuba, else ``<repo>/.venv/bin/python``."""
    if requested:
        path = Path(requested).expanduser()
        if not path.is_file() or not os.access(path, os.X_OK):
            raise ConfigError(f"--mitsuba-python {requested}: not an executable file")
        if not _can_import_mitsuba(str(path)):
            raise ConfigError(f"--mitsuba-python {requested}: this interpreter has no mitsuba package")
        return str(path)
    if importlib.util.find_spec("mitsuba") is not None:
        return sys.executable
    venv = ROOT / ".venv" / "bin" / "python"
    if venv.is_file() and _can_import_mitsuba(str(venv)):
        return str(venv)
    raise ConfigError(
        "--renderer mitsuba: no Python with mitsuba found (this interpreter has none and "
        f"{venv} is missing or has none); pass --mitsuba-python PATH"
    )


def camera_render_command(
    folder: Path,
    settings: MitsubaSettings,
    view_transform: str,
    seed: int,
    timings_json: Path,
    linear_exr: bool = False,
) -> list[str]:
    cmd = [
        settings.python,
        "-m",
        "studio.mitsuba.camera_render",
        str(folder),
        "--spp",
        str(settings.spp),
        "--max-depth",
        str(settings.max_depth),
        "--view-transform",
        view_transform,
        "--seed",
        str(seed),
        "--timings-json",
        str(timings_json),
    ]
    if settings.variant:
        cmd += ["--variant", settings.variant]
    if settings.denoise_quality:
        cmd += [
            "--denoise-quality",
            settings.denoise_quality,
            "--denoise-prefilter",
            settings.denoise_prefilter,
        ]
    if linear_exr:
        cmd.append("--linear-exr")
    return cmd


def render_folder(
    folder: Path, settings: MitsubaSettings, view_transform: str, seed: int, linear_exr: bool = False
) -> dict:
    """Run the Mitsuba camera renderer on ``folder``; returns its record (variant, timings_s, ...)
    with ``timings_s["process"]`` = the subprocess' wall time. Raises RuntimeError with its stderr.
    ``linear_exr``: also write the linear render, ``folder / MITSUBA_LINEAR_RGB``."""
    if view_transform not in MITSUBA_VIEW_TRANSFORMS:
        raise ConfigError(
            f"--view-transform {view_transform}: the Mitsuba renderer supports {MITSUBA_VIEW_TRANSFORMS}"
        )
    folder = Path(folder).resolve()  # the subprocess runs in the repository, not in our directory
    timings_json = folder / ".mitsuba_render.json"
    env = {
        **os.environ,
        "PYTHONPATH": os.pathsep.join([str(ROOT), os.environ.get("PYTHONPATH", "")]).rstrip(os.pathsep),
    }
    t0 = time.perf_counter()
    proc = subprocess.run(
        camera_render_command(folder, settings, view_transform, seed % (2**31), timings_json, linear_exr),
        cwd=ROOT,
        env=env,
        capture_output=True,
        text=True,
        timeout=settings.timeout_s,
    )
    wall = time.perf_counter() - t0
    if proc.returncode != 0 or not timings_json.is_file():
        tail = (proc.stderr or proc.stdout or "").strip().splitlines()[-8:]
        raise RuntimeError(
            f"Mitsuba renderer failed on {folder.name} (exit {proc.returncode}): " + " | ".join(tail)
        )
    record = json.loads(timings_json.read_text(encoding="utf-8"))
    timings_json.unlink()
    record["timings_s"]["process"] = round(wall, 4)
    return record
