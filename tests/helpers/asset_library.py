"""Tiny user asset libraries for the ``[assets]`` tests: a texture set, an HDRI and an OBJ cube,
written with frameio's PNG/EXR writers and by hand."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from frameio import write_exr, write_png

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
