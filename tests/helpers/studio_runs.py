"""Tiny rendered datasets for tests (any layer): renders in a SUBPROCESS, never imports bpy here.

pip ``bpy`` does not share a process well with torch or mitsuba, so tests that need frames call
:func:`ensure_dataset`, which runs ``python studio/render.py ...`` and returns the folder. A
dataset that is already complete (every frame folder present) is reused, so several test
modules can share one rendering through a common root (e.g. pytest's ``getbasetemp()``).
"""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

from frameio import frame_dir, is_finished_frame
from scenes.spec import SPEC_VERSION, CameraSpec, LightSpec, SceneSpec, WorldSpec, spec_to_json

ROOT = Path(__file__).resolve().parents[2]
"""The repository root."""
RENDER_SCRIPT = ROOT / "studio" / "render.py"


def render_command(args: list[str], blender_style: bool = False) -> list[str]:
    """``python studio/render.py ARGS``, or with ``--`` before ARGS as ``blender -b -P`` passes them."""
    return [sys.executable, str(RENDER_SCRIPT), *(["--"] if blender_style else []), *args]


def run_render(
    args: list[str], blender_style: bool = False, timeout_s: float = 600.0
) -> subprocess.CompletedProcess:
    env = {**os.environ, "PYTHONUNBUFFERED": "1"}
    return subprocess.run(
        render_command(args, blender_style),
        cwd=ROOT,
        env=env,
        capture_output=True,
        text=True,
        timeout=timeout_s,
    )


def batch_args(recipe_path: Path, out: Path, count: int, seed: int, width: int, height: int) -> list[str]:
    """``studio/render.py`` arguments of a batch: frames ``0..count-1`` of the recipe file at
    ``width`` x ``height`` into ``out`` (default quality unless more arguments are appended)."""
    return [
        "--recipe",
        str(recipe_path),
        "--count",
        str(count),
        "--seed",
        str(seed),
        "--out",
        str(out),
        "--width",
        str(width),
        "--height",
        str(height),
    ]


def run_python(code: str, *args: str, timeout_s: float = 300.0) -> subprocess.CompletedProcess:
    """``python -c CODE ARGS`` in the repository with only the repository on ``PYTHONPATH`` (for
    tests that drive bpy directly, in a process of its own)."""
    return subprocess.run(
        [sys.executable, "-c", code, *args],
        cwd=ROOT,
        capture_output=True,
        text=True,
        timeout=timeout_s,
        env={"PYTHONPATH": str(ROOT), "PATH": "/usr/bin:/bin"},
    )


def dataset_args(
    out: Path, recipe: str, count: int, seed: int, width: int, height: int, samples: int
) -> list[str]:
    return [
        *batch_args(ROOT / "scenes" / f"{recipe}.toml", out, count, seed, width, height),
        "--samples",
        str(samples),
        "--no-denoise",
        "--threads",
        "2",
    ]


def without_photo(recipe: str, folder: Path) -> Path:
    """A copy of ``scenes/<recipe>.toml`` in ``folder`` without its ``[photo]`` table (the shipped
    recipes end with it), for tests that compare a frame's rgb.png with a plain render of it."""
    text, found, _ = (ROOT / "scenes" / f"{recipe}.toml").read_text().partition("\n[photo]\n")
    if not found:
        raise AssertionError(f"scenes/{recipe}.toml has no [photo] table to take off")
    Path(folder).mkdir(parents=True, exist_ok=True)
    path = Path(folder) / f"{recipe}_without_photo.toml"
    path.write_text(text + "\n", encoding="utf-8")
    return path


def ensure_dataset(
    out: Path,
    recipe: str = "tabletop",
    count: int = 2,
    seed: int = 0,
    width: int = 64,
    height: int = 48,
    samples: int = 2,
    blender_style: bool = False,
) -> Path:
    """Render ``count`` frames of ``recipe`` (a shipped recipe's name, or a recipe file) into ``out``
    unless they are all there; returns ``out``."""
    out = Path(out)
    if all(is_finished_frame(frame_dir(out, i)) for i in range(count)):
        return out
    args = dataset_args(
        out,
        Path(recipe).stem if str(recipe).endswith(".toml") else recipe,
        count,
        seed,
        width,
        height,
        samples,
    )
    if str(recipe).endswith(".toml"):
        args[1] = str(recipe)
    proc = run_render(args, blender_style)
    if proc.returncode != 0:
        raise RuntimeError(
            f"rendering {recipe} into {out} failed ({proc.returncode}):\n{proc.stdout}\n{proc.stderr}"
        )
    return out


def hand_made_spec(
    recipe: str,
    world_from_camera,
    size_px: tuple[int, int],
    hfov_deg: float,
    materials: tuple,
    objects: tuple,
    world: WorldSpec,
    sun_rotation_deg: tuple[float, float, float],
) -> SceneSpec:
    """A scene spec written by hand for a test: the camera at ``world_from_camera`` (4x4, OpenCV
    axes), ``size_px`` = (width, height), clip 0.01-50 m, lit by one sun of strength 3 rotated by
    ``sun_rotation_deg``."""
    w, h = size_px
    return SceneSpec(
        spec_version=SPEC_VERSION,
        recipe=recipe,
        recipe_sha256="",
        dataset_seed=0,
        index=0,
        frame_entropy=(0, 0),
        camera_attempts=1,
        camera=CameraSpec(w, h, hfov_deg, tuple(tuple(r) for r in world_from_camera.tolist()), 0.01, 50.0),
        world=world,
        materials=tuple(materials),
        objects=tuple(objects),
        lights=(LightSpec("sun", "sun", (0, 0, 10), sun_rotation_deg, 3.0, (1, 1, 1), 0.5, 0.5),),
    )


def render_spec(spec: SceneSpec, folder: Path, samples: int = 8) -> subprocess.CompletedProcess:
    """Render ``spec`` (written to ``folder/spec.json``) into the dataset ``folder/ds`` at
    ``samples`` spp, no denoiser, 2 threads."""
    folder.mkdir(parents=True, exist_ok=True)
    path = folder / "spec.json"
    path.write_text(spec_to_json(spec))
    args = ["--spec", str(path), "--out", str(folder / "ds"), "--samples", str(samples), "--no-denoise"]
    return run_render([*args, "--threads", "2"])
