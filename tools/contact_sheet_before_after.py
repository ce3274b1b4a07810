"""Before/after contact sheets: the same frames (same recipe, seed and indices) rendered before
and after a change.

    python tools/contact_sheet_before_after.py BEFORE_DATASET AFTER_DATASET OUT.png [--width 200]
    python tools/contact_sheet_before_after.py --overview BEFORE_ROOT AFTER_ROOT OUT.png \
        --recipes indoor_room,office,kitchen,street,tabletop [--frames 3] [--width 160]

One recipe: columns before ``rgb.png`` | after ``rgb.png`` | after ``nir_reflectance.exr`` (0..1
as grey), one row per frame present in both datasets. ``--overview``: one row per recipe (the
datasets ``ROOT/<recipe>``), its first ``--frames`` frames before, then the same frames after; a
recipe that did not exist before gets grey "new recipe" panels. Panels are downscaled with area
averaging.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import cv2
import numpy as np

ROOT = Path(__file__).resolve().parent.parent
if str(ROOT) not in sys.path:
    sys.path.insert(0, str(ROOT))

from frameio import read_exr, read_rgb, write_rgb  # noqa: E402

GAP = 2


def _panel(img: np.ndarray, width: int) -> np.ndarray:
    h = round(img.shape[0] * width / img.shape[1])
    return cv2.resize(img, (width, h), interpolation=cv2.INTER_AREA)


def _label(img: np.ndarray, text: str) -> np.ndarray:
    out = img.copy()
    cv2.putText(out, text, (4, 14), cv2.FONT_HERSHEY_SIMPLEX, 0.4, (0, 0, 0), 3, cv2.LINE_AA)
    cv2.putText(out, text, (4, 14), cv2.FONT_HERSHEY_SIMPLEX, 0.4, (255, 255, 255), 1, cv2.LINE_AA)
    return out


def _row(panels: list[np.ndarray], width: int) -> np.ndarray:
    """Panels of ``width`` pixels side by side, ``GAP`` white pixels apart, top-aligned on white."""
    h = max(p.shape[0] for p in panels)
    row = np.full((h, len(panels) * (width + GAP) - GAP, 3), 255, np.uint8)
    for k, p in enumerate(panels):
        row[: p.shape[0], k * (width + GAP) : k * (width + GAP) + width] = p
    return row


def _stack(rows: list[np.ndarray]) -> np.ndarray:
    """Rows one under the other, ``GAP`` white pixels apart, padded on the right to the widest."""
    w = max(r.shape[1] for r in rows)
    rows = [np.pad(r, ((0, 0), (0, w - r.shape[1]), (0, 0)), constant_values=255) for r in rows]
    gap = np.full((GAP, w, 3), 255, np.uint8)
    return np.concatenate([x for r in rows for x in (r, gap)][:-1], axis=0)


def sheet(before: Path, after: Path, width: int = 200) -> np.ndarray:
    names = sorted(
        p.parent.name for p in after.glob("*/rgb.png") if (before / p.parent.name / "rgb.png").is_file()
    )
    if not names:
        raise SystemExit(f"{before}, {after}: no frame has rgb.png in both")
    rows = []
    for name in names:
        b = read_rgb(before / name / "rgb.png")
        a = read_rgb(after / name / "rgb.png")
        nir_path = after / name / "nir_reflectance.exr"
        nir = read_exr(nir_path) if nir_path.is_file() else np.zeros(a.shape[:2], np.float32)
        nir8 = np.repeat((np.clip(nir, 0, 1) * 255).astype(np.uint8)[..., None], 3, axis=2)
        panels = [
            _label(_panel(b, width), f"{name} before"),
            _label(_panel(a, width), "after"),
            _label(_panel(nir8, width), "after NIR"),
        ]
        rows.append(_row(panels, width))
    return _stack(rows)


def _frames(dataset: Path, count: int) -> list[Path]:
    return sorted(p.parent for p in dataset.glob("*/rgb.png"))[:count]


def overview(before_root: Path, after_root: Path, recipes: list[str], count: int = 3, width: int = 160):
    """One row per recipe: ``count`` frames before | the same frames after (see the module doc)."""
    rows = []
    for recipe in recipes:
        after = _frames(after_root / recipe, count)
        if not after:
            raise SystemExit(f"{after_root / recipe}: no frame with rgb.png")
        images = [read_rgb(f / "rgb.png") for f in after]
        panels = []
        for k, (folder, img) in enumerate(zip(after, images)):
            old = before_root / recipe / folder.name / "rgb.png"
            tag = f"{recipe + ' ' if k == 0 else ''}before {int(folder.name)}"
            if old.is_file():
                panels.append(_label(_panel(read_rgb(old), width), tag))
            else:
                grey = np.full((round(img.shape[0] * width / img.shape[1]), width, 3), 128, np.uint8)
                panels.append(_label(grey, f"{recipe}: new recipe"))
        panels += [_label(_panel(img, width), f"after {int(f.name)}") for f, img in zip(after, images)]
        rows.append(_row(panels, width))
    return _stack(rows)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("before", type=Path, help="dataset (or, with --overview, the folder of datasets)")
    ap.add_argument("after", type=Path)
    ap.add_argument("out", type=Path)
    ap.add_argument("--overview", action="store_true", help="one row per recipe of --recipes")
    ap.add_argument("--recipes", default="indoor_room,office,kitchen,street,tabletop")
    ap.add_argument("--frames", type=int, default=3, help="frames per recipe and side (--overview)")
    ap.add_argument("--width", type=int, default=None, help="panel width, pixels (200; 160 with --overview)")
    args = ap.parse_args(argv)
    if args.overview:
        recipes = [r for r in args.recipes.split(",") if r]
        img = overview(args.before, args.after, recipes, args.frames, args.width or 160)
    else:
        img = sheet(args.before, args.after, args.width or 200)
    write_rgb(args.out, img)
    print(args.out)
    return 0


if __name__ == "__main__":
    sys.exit(main())
