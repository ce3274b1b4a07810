"""Bake a Blender view transform (e.g. AgX) into a 3D LUT that the Mitsuba renderer applies.

Blender's view transforms are OpenColorIO configs that only Blender has; the Mitsuba camera
renderer (``studio/mitsuba/camera_render.py``, no bpy) reproduces them from a LUT sampled
through Blender itself: a lattice of ``size^3`` linear Rec.709 colours, log2-spaced per channel
over ``[min_ev, max_ev]`` stops (AgX's own log range by default), is written into a float image and
saved with ``Image.save_render`` under the scene's view transform on the sRGB display (dither 0,
16-bit PNG), then read back. The result is ``studio/mitsuba/data/view_<name>.npz`` with
``lut_u16`` (size x size x size x 3, uint16 display code values / 65535, indexed [r, g, b]),
``min_ev``, ``max_ev``, ``view_transform``, ``blender``.

    python -m studio.bake_view_lut --view-transform AgX
"""

from __future__ import annotations

import argparse
import sys
import tempfile
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parent.parent
if str(ROOT) not in sys.path:  # run as a script, possibly by Blender's bundled Python
    sys.path.insert(0, str(ROOT))

from frameio import save_npz  # noqa: E402

LUT_DIR = ROOT / "sensors" / "mitsuba" / "data"
AGX_MIN_EV, AGX_MAX_EV = -12.47393, 4.026069


def lattice(size: int, min_ev: float, max_ev: float) -> np.ndarray:
    """(size, size, size, 3) linear colours: channel c of node (i, j, k) is 2^(min_ev + idx/(size-1)
    * (max_ev - min_ev)) with idx = (i, j, k)[c]."""
    levels = 2.0 ** (min_ev + np.linspace(0.0, 1.0, size) * (max_ev - min_ev))
    r, g, b = np.meshgrid(levels, levels, levels, indexing="ij")
    return np.stack([r, g, b], axis=-1)


def bake(view_transform: str, size: int = 41, min_ev: float = AGX_MIN_EV, max_ev: float = AGX_MAX_EV) -> dict:
    """Sample ``view_transform`` through Blender; returns the npz fields (see module docstring)."""
    import bpy

    from studio import compat

    scene = bpy.context.scene
    scene.view_settings.view_transform = view_transform
    scene.view_settings.look = "None"
    scene.view_settings.exposure = 0.0
    scene.view_settings.gamma = 1.0
    scene.display_settings.display_device = "sRGB"
    scene.render.dither_intensity = 0.0
    colours = lattice(size, min_ev, max_ev).reshape(-1, 3)
    width, height = size * size, size
    image = bpy.data.images.new("dtof_lut", width, height, float_buffer=True, alpha=True)
    image.colorspace_settings.name = "Linear Rec.709"
    rgba = np.concatenate([colours, np.ones((len(colours), 1))], axis=1).astype(np.float32)
    image.pixels.foreach_set(rgba.ravel())
    compat.set_png(scene.render.image_settings, "RGB", "16")
    with tempfile.TemporaryDirectory() as tmp:
        path = Path(tmp) / "lut.png"
        image.save_render(str(path), scene=scene)
        baked = bpy.data.images.load(str(path))
        baked.colorspace_settings.name = "Non-Color"  # read the display code values as they are
        if tuple(baked.size) != (width, height):
            raise RuntimeError(f"baked LUT image is {tuple(baked.size)}, expected {(width, height)}")
        px = np.empty(width * height * 4, dtype=np.float32)
        baked.pixels.foreach_get(px)
        bpy.data.images.remove(baked)
    bpy.data.images.remove(image)
    display = px.reshape(-1, 4)[:, :3].astype(np.float64)  # same pixel order as written
    return {
        # 16-bit code values, as in the PNG: exact, and half the size of float32
        "lut_u16": np.clip(np.rint(display * 65535.0), 0, 65535)
        .reshape(size, size, size, 3)
        .astype(np.uint16),
        "min_ev": np.float64(min_ev),
        "max_ev": np.float64(max_ev),
        "view_transform": np.str_(view_transform),
        "blender": np.str_(bpy.app.version_string),
    }


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(
        prog="python -m studio.bake_view_lut", description=__doc__.split("\n\n")[0]
    )
    parser.add_argument("--view-transform", default="AgX")
    parser.add_argument("--size", type=int, default=41, help="lattice points per channel (default 41)")
    parser.add_argument("--min-ev", type=float, default=AGX_MIN_EV)
    parser.add_argument("--max-ev", type=float, default=AGX_MAX_EV)
    parser.add_argument("--out", help="output .npz (default studio/mitsuba/data/view_<name>.npz)")
    args = parser.parse_args(argv)
    fields = bake(args.view_transform, args.size, args.min_ev, args.max_ev)
    out = (
        Path(args.out) if args.out else LUT_DIR / f"view_{args.view_transform.lower().replace(' ', '_')}.npz"
    )
    save_npz(out, **fields)
    print(f"{out}: {args.view_transform} {args.size}^3 over [{args.min_ev}, {args.max_ev}] EV")
    return 0


if __name__ == "__main__":
    sys.exit(main())
