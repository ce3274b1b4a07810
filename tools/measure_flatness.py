"""How flat are images? Block-uniformity and edge statistics of rendered frames and real photos.

    python tools/measure_flatness.py renders/A renders/B ... [--real DIR/color] [--real IMAGE] \
        [--json out.json]

Per image (grey = OpenCV's BT.601 luma of the 8-bit sRGB image, 0..255):

- ``flat_blocks``: share of non-overlapping 8x8 blocks whose grey standard deviation is below
  1.5 (out of 255);
- ``canny_density``: share of pixels on a Canny edge (``cv2.Canny(grey, 100, 200)``, L1 gradient,
  3x3 Sobel);
- ``depth_edge_share`` (when a depth map is available: ``z_depth.exr`` of a frame, or the
  ``depth/*.png`` beside a real ``color/*.jpg``): share of Canny edge pixels within 2 px of a depth
  discontinuity (relative depth step > 5 % between 4-neighbours, or a valid/invalid boundary).
  In real photographs most edges are texture and print, so this share is small.
- ``noise_sigma``: the grey image's noise standard deviation (0..255) by Immerkaer's estimator
  (J. Immerkaer, "Fast noise variance estimation", CVIU 64(2), 1996: the mean absolute response
  to the 3x3 Laplacian-difference kernel times sqrt(pi/2)/6), over the smoother half of the pixels
  (Sobel magnitude at most its median) so that edges and texture count less;
- ``luminance_median`` and ``contrast``: the median and the standard deviation of the grey image,
  0..1 (issue 26: real indoor captures 0.28-0.57 and 0.15-0.27);
- rendered frames only (they have ``instance.png`` and ``nir_reflectance.exr``):
  ``largest_surface_share``, the share of the image covered by its largest instance, and
  ``one_surface`` (1 when that is above 0.6, a close-up of one wall, floor or piece of furniture);
  ``nir_cv``, the median coefficient of variation (std / mean) of ``nir_reflectance`` inside the
  instances that cover at least 2 % of the image (NIR that follows the texture); with
  ``--by-pattern``, that CV per material pattern family (from each frame's spec.json);
  with ``--by-surface``, where the flat blocks are: per object role and material pattern
  (``wall:plaster``, ``floor:wood``; from spec.json, by the instance at each block's centre), its
  share of all blocks, the share of its blocks that are flat, and its share of all flat blocks;
  ``instance_edge_share``, the share of the Canny edges within 2 px of an instance boundary (the
  objects' outlines), and with ``--by-surface`` the Canny edge density inside each surface, away
  from the outlines (which surfaces have texture a camera's edge detector sees).

Frames are the folders under each dataset with an ``rgb.png``. Figures are means over images
(with the per-image spread). This script lives in tools/ because it uses OpenCV, which studio/
may not import (design.md section 2).
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

import cv2
import numpy as np

ROOT = Path(__file__).resolve().parent.parent
if str(ROOT) not in sys.path:
    sys.path.insert(0, str(ROOT))

BLOCK = 8
FLAT_STD = 1.5
CANNY = (100, 200)
DEPTH_STEP = 0.05
EDGE_RADIUS_PX = 2


def grey(bgr: np.ndarray) -> np.ndarray:
    return cv2.cvtColor(bgr, cv2.COLOR_BGR2GRAY)


def flat_blocks(g: np.ndarray) -> float:
    """Share of 8x8 blocks with grey std < 1.5/255 (incomplete border blocks dropped)."""
    h, w = (g.shape[0] // BLOCK) * BLOCK, (g.shape[1] // BLOCK) * BLOCK
    b = g[:h, :w].astype(np.float64).reshape(h // BLOCK, BLOCK, w // BLOCK, BLOCK)
    return float((b.std(axis=(1, 3)) < FLAT_STD).mean())


_IMMERKAER = np.array([[1, -2, 1], [-2, 4, -2], [1, -2, 1]], np.float64)


def noise_sigma(g: np.ndarray) -> float:
    """Noise std of a grey image (its units) by Immerkaer's estimator on its smoother half."""
    x = g.astype(np.float64)
    response = np.abs(cv2.filter2D(x, -1, _IMMERKAER))[1:-1, 1:-1]
    gradient = np.hypot(cv2.Sobel(x, cv2.CV_64F, 1, 0), cv2.Sobel(x, cv2.CV_64F, 0, 1))[1:-1, 1:-1]
    smooth = gradient <= np.median(gradient)
    return float(np.sqrt(np.pi / 2.0) / 6.0 * response[smooth].mean())


def canny(g: np.ndarray) -> np.ndarray:
    return cv2.Canny(g, *CANNY) > 0


def depth_edges(depth: np.ndarray) -> np.ndarray:
    """Depth discontinuities (relative step > 5 % or valid/invalid change), dilated by 2 px."""
    d = depth.astype(np.float64)
    e = np.zeros(d.shape, dtype=bool)
    for axis in (0, 1):
        a = np.take(d, range(d.shape[axis] - 1), axis=axis)
        b = np.take(d, range(1, d.shape[axis]), axis=axis)
        va, vb = a > 0, b > 0
        step = (va != vb) | (va & vb & (np.abs(a - b) > DEPTH_STEP * np.minimum(a, b)))
        pad = [(0, 0), (0, 0)]
        pad[axis] = (0, 1)
        e |= np.pad(step, pad)
        pad[axis] = (1, 0)
        e |= np.pad(step, pad)
    return near(e)


def near(mask: np.ndarray) -> np.ndarray:
    """Pixels within ``EDGE_RADIUS_PX`` of a True pixel of ``mask`` (HxW bool)."""
    k = 2 * EDGE_RADIUS_PX + 1
    return cv2.dilate(mask.astype(np.uint8), np.ones((k, k), np.uint8)) > 0


ONE_SURFACE_SHARE = 0.6
"""A frame whose largest instance covers more than this share of the image is a one-surface frame."""
LARGE_INSTANCE_SHARE = 0.02
"""Instances covering at least this share of the image count for ``nir_cv``."""


def surfaces(instance: np.ndarray, nir: np.ndarray | None, patterns: dict[int, str] | None = None) -> dict:
    """``largest_surface_share``, ``one_surface`` and (with ``nir``) ``nir_cv`` of a rendered frame;
    ``_nir_by_pattern`` lists ``(pattern family, CV)`` of each large instance (``patterns``: instance
    id -> its material's pattern, from spec.json; "?" when unknown)."""
    ids, counts = np.unique(instance[instance > 0], return_counts=True)
    if ids.size == 0:
        return {}
    share = counts / instance.size
    out = {"largest_surface_share": float(share.max()), "one_surface": float(share.max() > ONE_SURFACE_SHARE)}
    if nir is not None:
        cvs, by_pattern = [], []
        for i in ids[share >= LARGE_INSTANCE_SHARE]:
            values = nir[instance == i].astype(np.float64)
            if values.mean() > 1e-6:
                cvs.append(values.std() / values.mean())
                by_pattern.append(((patterns or {}).get(int(i), "?"), cvs[-1]))
        if cvs:
            out["nir_cv"] = float(np.median(cvs))
            out["_nir_by_pattern"] = by_pattern
    return out


def instance_surfaces(spec_path: Path) -> dict[int, str]:
    """Instance id -> ``<role>:<pattern>`` of its object and material, from a frame's spec.json
    ({} without one)."""
    if not spec_path.is_file():
        return {}
    spec = json.loads(spec_path.read_text(encoding="utf-8"))
    pattern = {m["material_id"]: m.get("pattern", "none") for m in spec.get("materials", [])}
    return {
        o["instance_id"]: f"{o.get('role') or o.get('group') or '?'}:{pattern.get(o.get('material_id'), '?')}"
        for o in spec.get("objects", [])
    }


def surface_name(instance_id: int, names: dict[int, str]) -> str:
    """The surface an instance id counts for: its ``names`` entry, ``background`` for 0, ``?`` else."""
    return "background" if instance_id == 0 else names.get(instance_id, "?")


def add_counts(into: dict[str, list[int]], frame: dict[str, list[int]]) -> None:
    """Sum a frame's ``{surface: [count, count]}`` into the dataset's."""
    for surface, (a, b) in frame.items():
        counts = into.setdefault(surface, [0, 0])
        counts[0] += a
        counts[1] += b


def flat_by_surface(g: np.ndarray, instance: np.ndarray, names: dict[int, str]) -> dict[str, list[int]]:
    """``{surface: [blocks, flat blocks]}`` of a frame: each 8x8 block counts for the instance at its
    centre pixel (``background`` for id 0, ``?`` for ids not in ``names``)."""
    h, w = (g.shape[0] // BLOCK) * BLOCK, (g.shape[1] // BLOCK) * BLOCK
    flat = (
        g[:h, :w].astype(np.float64).reshape(h // BLOCK, BLOCK, w // BLOCK, BLOCK).std(axis=(1, 3)) < FLAT_STD
    )
    centre = instance[BLOCK // 2 : h : BLOCK, BLOCK // 2 : w : BLOCK]
    out: dict[str, list[int]] = {}
    for i in np.unique(centre):
        sel = centre == i
        counts = out.setdefault(surface_name(int(i), names), [0, 0])
        counts[0] += int(sel.sum())
        counts[1] += int(flat[sel].sum())
    return out


def instance_boundaries(instance: np.ndarray) -> np.ndarray:
    """Pixels within ``EDGE_RADIUS_PX`` of a change of instance id (HxW bool): the objects' outlines."""
    change = np.zeros(instance.shape, bool)
    change[:, 1:] |= instance[:, 1:] != instance[:, :-1]
    change[1:, :] |= instance[1:, :] != instance[:-1, :]
    return near(change)


def edges_by_surface(edges: np.ndarray, instance: np.ndarray, names: dict[int, str]) -> dict:
    """Where a frame's Canny edges are: ``instance_edge_share`` (share of the edges on the
    objects' outlines, :func:`instance_boundaries`) and ``_edges_by_surface``, ``{surface:
    [interior pixels, interior edge pixels]}`` (interior: away from the outlines; surface names as
    in :func:`flat_by_surface`)."""
    outline = instance_boundaries(instance)
    out: dict = {}
    if edges.any():
        out["instance_edge_share"] = float((edges & outline).sum() / edges.sum())
    inside = ~outline
    by: dict[str, list[int]] = {}
    for i in np.unique(instance):
        sel = (instance == i) & inside
        counts = by.setdefault(surface_name(int(i), names), [0, 0])
        counts[0] += int(sel.sum())
        counts[1] += int((edges & sel).sum())
    out["_edges_by_surface"] = by
    return out


def patterns_of(surfaces_by_id: dict[int, str]) -> dict[int, str]:
    """Instance id -> the pattern family, from :func:`instance_surfaces`' ``<role>:<pattern>``."""
    return {i: name.rsplit(":", 1)[1] for i, name in surfaces_by_id.items()}


def instance_patterns(spec_path: Path) -> dict[int, str]:
    """Instance id -> the pattern family of its material, from a frame's spec.json ({} without one)."""
    return patterns_of(instance_surfaces(spec_path))


def measure(bgr: np.ndarray, depth: np.ndarray | None, extra: dict | None = None) -> dict:
    g = grey(bgr)
    edges = canny(g)
    out = {
        "flat_blocks": flat_blocks(g),
        "canny_density": float(edges.mean()),
        "noise_sigma": noise_sigma(g),
        "luminance_median": float(np.median(g) / 255.0),
        "contrast": float(g.std() / 255.0),
    }
    if depth is not None and edges.any():
        out["depth_edge_share"] = float((edges & depth_edges(depth)).sum() / edges.sum())
    return {**out, **(extra or {})}


def rendered_images(dataset: Path):
    from frameio import read_exr, read_image

    for rgb in sorted(dataset.glob("*/rgb.png")):
        folder = rgb.parent
        z, inst, nir = folder / "z_depth.exr", folder / "instance.png", folder / "nir_reflectance.exr"
        extra = {}
        bgr = cv2.imread(str(rgb), cv2.IMREAD_COLOR)
        if inst.is_file():
            nir_map = read_exr(nir) if nir.is_file() else None
            ids = read_image(inst)
            named = instance_surfaces(folder / "spec.json")  # the frame's spec.json, read once
            extra = surfaces(ids, nir_map, patterns_of(named))
            if bgr is not None and ids.shape == bgr.shape[:2]:
                g = grey(bgr)
                extra["_flat_by_surface"] = flat_by_surface(g, ids, named)
                extra.update(edges_by_surface(canny(g), ids, named))
        yield rgb, bgr, read_exr(z) if z.is_file() else None, extra


REAL_SUFFIXES = (".jpg", ".jpeg", ".png", ".ppm")
"""Colour image files ``--real`` takes (the dev set's JPEGs, TUM's PNG, NYU's PPM)."""


def real_depth(color: Path) -> Path | None:
    """The depth map beside a real colour image, if there is one: ``depth/<stem>.png`` next to a
    ``color/`` folder (the Redwood layout), or the same name with ``color`` replaced by ``depth``
    (``TUM_color.png`` -> ``TUM_depth.png``, ``NYU_color.ppm`` -> ``NYU_depth.pgm``)."""
    candidates = [color.parent.parent / "depth" / (color.stem + ".png")]
    if "color" in color.stem:
        stem = color.stem.replace("color", "depth")
        candidates += [color.with_name(stem + ext) for ext in (".png", ".pgm")]
    return next((c for c in candidates if c.is_file()), None)


def real_images(source: Path):
    """Real colour images of ``source``: one image file, or every ``*.jpg`` of a folder."""
    files = [source] if source.is_file() else sorted(source.glob("*.jpg"))
    for color in files:
        if color.suffix.lower() not in REAL_SUFFIXES:
            raise SystemExit(f"{color}: not a colour image ({', '.join(REAL_SUFFIXES)})")
        dpath = real_depth(color)
        depth = cv2.imread(str(dpath), cv2.IMREAD_UNCHANGED) if dpath is not None else None
        yield color, cv2.imread(str(color), cv2.IMREAD_COLOR), depth, {}


def summarise(rows: list[dict]) -> dict:
    keys = sorted({k for r in rows for k in r if k != "image" and not k.startswith("_")})
    out = {"images": len(rows)}
    for k in keys:
        vals = np.array([r[k] for r in rows if k in r])
        out[k] = {
            "mean": round(float(vals.mean()), 4),
            "median": round(float(np.median(vals)), 4),
            "min": round(float(vals.min()), 4),
            "max": round(float(vals.max()), 4),
        }
    return out


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("datasets", nargs="*", type=Path, help="rendered dataset folders")
    ap.add_argument(
        "--real",
        type=Path,
        action="append",
        default=[],
        help="a real colour image, or a folder of real colour JPEGs (repeatable)",
    )
    ap.add_argument("--json", type=Path, help="write the summary here")
    ap.add_argument(
        "--by-pattern",
        action="store_true",
        help="also print the median NIR CV per material pattern family over every dataset's large instances",
    )
    ap.add_argument(
        "--by-surface",
        action="store_true",
        help="also print where the flat 8x8 blocks and the Canny edges are, per object role and pattern",
    )
    args = ap.parse_args(argv)
    by_pattern: dict[str, list[float]] = {}
    by_surface: dict[str, list[int]] = {}
    edges_by: dict[str, list[int]] = {}
    result = {"settings": {"block": BLOCK, "flat_std": FLAT_STD, "canny": CANNY, "depth_step": DEPTH_STEP}}
    sources = [(str(d), rendered_images(d)) for d in args.datasets]
    sources += [(str(r), real_images(r)) for r in args.real]
    for name, images in sources:
        rows = []
        for path, bgr, depth, extra in images:
            if bgr is None:
                raise SystemExit(f"{path}: not a readable image")
            rows.append({"image": str(path), **measure(bgr, depth, extra)})
            for pattern, cv in extra.get("_nir_by_pattern", []):
                by_pattern.setdefault(pattern, []).append(cv)
            add_counts(by_surface, extra.get("_flat_by_surface", {}))
            add_counts(edges_by, extra.get("_edges_by_surface", {}))
        if not rows:
            raise SystemExit(f"{name}: no images found")
        result[name] = summarise(rows)
        s = result[name]
        line = f"{name}: {s['images']} images, flat 8x8 blocks {s['flat_blocks']['mean']:.3f}, "
        line += f"Canny edge density {s['canny_density']['mean']:.4f}"
        if "depth_edge_share" in s:
            line += f", edges at depth edges {s['depth_edge_share']['mean']:.3f}"
        line += f", median luminance {s['luminance_median']['median']:.2f}"
        line += f", contrast {s['contrast']['median']:.3f}"
        line += f", noise {s['noise_sigma']['median']:.2f}"
        if "instance_edge_share" in s:
            line += f", edges on outlines {s['instance_edge_share']['mean']:.3f}"
        if "one_surface" in s:
            line += f", one-surface frames {s['one_surface']['mean']:.2f}"
        if "nir_cv" in s:
            line += f", NIR CV {s['nir_cv']['median']:.3f}"
        print(line)
    if args.by_pattern and by_pattern:
        result["nir_cv_by_pattern"] = {}
        print("NIR CV of large instances by material pattern (median, instances):")
        for pattern, cvs in sorted(by_pattern.items(), key=lambda kv: -len(kv[1])):
            result["nir_cv_by_pattern"][pattern] = {
                "median": round(float(np.median(cvs)), 4),
                "instances": len(cvs),
            }
            print(f"  {pattern:14s} {np.median(cvs):.3f} ({len(cvs)})")
    if args.by_surface and by_surface:
        blocks = sum(b for b, _ in by_surface.values())
        flats = max(1, sum(f for _, f in by_surface.values()))
        result["flat_by_surface"] = {}
        print("flat 8x8 blocks by surface (role:pattern), over every dataset's frames:")
        print(f"  {'surface':28s} {'of blocks':>9s} {'flat within':>11s} {'of flat':>7s}")
        for surface, (b, f) in sorted(by_surface.items(), key=lambda kv: -kv[1][1]):
            row = {"share_of_blocks": b / blocks, "flat_within": f / b, "share_of_flat": f / flats}
            result["flat_by_surface"][surface] = {k: round(v, 4) for k, v in row.items()}
            cells = f"{row['share_of_blocks']:9.3f} {row['flat_within']:11.2f} {row['share_of_flat']:7.3f}"
            print(f"  {surface:28s} {cells}")
    if args.by_surface and edges_by:
        pixels = max(1, sum(n for n, _ in edges_by.values()))
        result["edges_by_surface"] = {}
        print("Canny edges inside surfaces (away from the outlines), over every dataset's frames:")
        print(f"  {'surface':28s} {'of pixels':>9s} {'edge density':>12s}")
        for surface, (n, e) in sorted(edges_by.items(), key=lambda kv: -kv[1][0]):
            row = {"share_of_pixels": n / pixels, "edge_density": e / max(n, 1)}
            result["edges_by_surface"][surface] = {k: round(v, 4) for k, v in row.items()}
            print(f"  {surface:28s} {row['share_of_pixels']:9.3f} {row['edge_density']:12.4f}")
    if args.json:
        args.json.write_text(json.dumps(result, indent=1) + "\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())
