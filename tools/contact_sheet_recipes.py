"""Contact sheet of several datasets: per frame its ``rgb.png``, its z-depth (turbo, near = warm)
and its NIR reflectance (0..1 as grey), one dataset per row group, labelled with the dataset name.

    python tools/contact_sheet_recipes.py renders/A renders/B ... --out sheet.png [--frames 2] [--height 150]

Frames are the first ``--frames`` folders of each dataset that hold an ``rgb.png``. Used for the
README's picture of every recipe (docs/figures/studio/recipes.png).
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parent.parent
if str(ROOT) not in sys.path:
    sys.path.insert(0, str(ROOT))

from frameio import read_exr, read_rgb, write_rgb  # noqa: E402
from viz.image import colorize_depth, label, tile  # noqa: E402


def frame_panels(folder: Path, height: int) -> list[np.ndarray]:
    """rgb | depth | NIR of one frame folder, each resized to ``height`` pixels."""
    from viz.image import resize

    rgb = read_rgb(folder / "rgb.png")
    z = np.asarray(read_exr(folder / "z_depth.exr"), np.float32)
    z = z if z.ndim == 2 else z[..., 0]
    valid = np.isfinite(z) & (z > 0)
    depth = colorize_depth(np.where(valid, z, 0.0), valid=valid)
    nir = np.asarray(read_exr(folder / "nir_reflectance.exr"), np.float32)
    nir = nir if nir.ndim == 2 else nir[..., 0]
    nir8 = np.repeat((np.clip(np.nan_to_num(nir), 0, 1) * 255).astype(np.uint8)[..., None], 3, axis=2)
    name = f"{folder.parent.name}/{folder.name}"
    return [
        label(resize(rgb, height=height), name),
        label(resize(depth, height=height), "z-depth"),
        label(resize(nir8, height=height), "NIR reflectance"),
    ]


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description="rgb / depth / NIR contact sheet of datasets")
    parser.add_argument("datasets", nargs="+", type=Path)
    parser.add_argument("--out", type=Path, required=True, help="PNG to write")
    parser.add_argument("--frames", type=int, default=2, help="frames per dataset (default 2)")
    parser.add_argument("--height", type=int, default=150, help="panel height, pixels (default 150)")
    args = parser.parse_args(argv)
    panels = []
    for ds in args.datasets:
        frames = sorted(p for p in ds.iterdir() if (p / "rgb.png").is_file())[: args.frames]
        if not frames:
            raise SystemExit(f"{ds}: no frame folder with an rgb.png")
        for f in frames:
            panels += frame_panels(f, args.height)
    write_rgb(args.out, tile(panels, columns=3 * args.frames))
    print(f"wrote {args.out}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
