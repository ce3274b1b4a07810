"""Tiny user asset libraries for the ``[assets]`` tests: a texture set, an HDRI and an OBJ cube,
written with frameio's PNG/EXR writers and by hand."""

from __future__ import annotations

import subprocess
from pathlib import Path

import numpy as np
from studio_runs import run_render

from frameio import write_exr, write_png

W, H = 64, 48

TEXTURE_SRGB = (200, 40, 30)
"""8-bit sRGB of the test texture's colour map (a brick-red with a darker stripe)."""
STRIPE_SRGB = (90, 20, 15)

CUBE_OBJ = """# unit cube, 8 vertices, 6 quads
v -0.5 -0.5 -0.5
v 0.5 -0.5 -0.5
v 0.5 0.5 -0.5
v -0.5 0.5 -0.5
v -0.5 -0.5 0.5
v 0.5 -0.5 0.5
v 0.5 0.5 0.5
v -0.5 0.5 0.5
f 1 4 3 2
f 5 6 7 8
f 1 2 6 5
f 2 3 7 6
f 3 4 8 7
f 4 1 5 8
"""


def srgb_to_linear(c) -> np.ndarray:
    x = np.asarray(c, dtype=np.float64) / 255.0
    return np.where(x <= 0.04045, x / 12.92, ((x + 0.055) / 1.055) ** 2.4)


def write_textures(root: Path, name: str = "Bricks076_1K-PNG", px: int = 16) -> Path:
    """One ambientCG-style texture set: ``<name>_Color.png`` (red, a dark stripe on the last
    quarter of rows), ``_Roughness.png``, ``_NormalGL.png``, ``_Displacement.png``, a preview."""
    folder = root / name
    folder.mkdir(parents=True, exist_ok=True)
    color = np.empty((px, px, 3), dtype=np.uint8)
    color[:] = TEXTURE_SRGB
    color[-px // 4 :] = STRIPE_SRGB
    write_png(folder / f"{name}_Color.png", color)
    write_png(folder / f"{name}_Roughness.png", np.full((px, px), 200, dtype=np.uint8))
    normal = np.empty((px, px, 3), dtype=np.uint8)
    normal[:] = (128, 128, 255)
    write_png(folder / f"{name}_NormalGL.png", normal)
    write_png(folder / f"{name}_Displacement.png", np.tile(np.linspace(0, 255, px).astype(np.uint8), (px, 1)))
    write_png(folder / f"{name}.png", color[:4, :4])  # preview image: ignored
    return folder


def write_hdri(path: Path, value: float = 4.0, w: int = 32, h: int = 16) -> Path:
    """An equirectangular EXR: uniform ``value`` with a brighter upper half (sky above)."""
    img = np.full((h, w, 3), value, dtype=np.float32)
    img[: h // 2] *= 2.0
    path.parent.mkdir(parents=True, exist_ok=True)
    write_exr(path, img)
    return path


def write_cube(path: Path) -> Path:
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(CUBE_OBJ)
    return path


def write_library(root: Path) -> dict[str, Path]:
    """textures/, hdris/sky.exr, models/box/cube.obj under ``root``; returns the three folders."""
    write_textures(root / "textures")
    write_hdri(root / "hdris" / "sky.exr")
    write_cube(root / "models" / "toy" / "cube.obj")
    return {"textures": root / "textures", "hdris": root / "hdris", "models": root / "models"}


RECIPE = """[recipe]
name = "assets_test"
layout = "tabletop"

[camera]
width = 64
height = 48
hfov_deg = {hfov}
distance_m = {{uniform = [0.5, 0.7]}}
pitch_deg = {pitch}
clip_end_m = 20.0
min_clearance_m = 0.05
min_view_distance_m = 0.1

[world]
sky_color = [1.0, 1.0, 1.0]
sky_strength = 0.05

[sun]
probability = 0.0

[tabletop]
table_width_m = 0.8
table_depth_m = 0.6
table_material = "paint"
back_wall = {wall}
wall_material = "paint"
objects = 0
object_size_m = 0.1
object_material = "paint"
thin_objects = 0
lamp_power_w = 0.0

[materials.paint]
base_color = [0.5, 0.5, 0.5]
nir_reflectance = 0.6
roughness = 1.0

[assets]
{assets}
"""
LIB_KEYS = 'textures = "textures"\ntexture_probability = 1.0\nmodels = "models"\nmodels_per_frame = 2\n'
LIB_KEYS += 'model_material = "paint"\n'


def write_recipe(root: Path, name: str, assets: str, hfov=70.0, pitch=-35.0, wall="true") -> Path:
    """A 64x48 tabletop recipe lit only by a faint sky (no sun, no lamp) with ``assets`` as its
    ``[assets]`` table (folders relative to ``root``)."""
    path = root / f"{name}.toml"
    path.write_text(RECIPE.format(assets=assets, hfov=hfov, pitch=pitch, wall=wall))
    return path


def render_recipe(recipe: Path, out: Path, *extra: str) -> subprocess.CompletedProcess:
    """One 64x48 frame, 4 samples, in a subprocess (``studio_runs.run_render``)."""
    args = ["--recipe", str(recipe), "--count", "1", "--out", str(out), "--width", str(W)]
    args += ["--height", str(H), "--samples", "4", "--no-denoise", "--threads", "2", *extra]
    return run_render(args)
