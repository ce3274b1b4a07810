"""Mitsuba as the frame's RGB renderer and ground-truth source (``python -m studio.mitsuba.camera_render``).

Given a frame folder written by the studio (``camera.json``, ``scene/scene.xml``,
``scene/scene_rgb.xml``, ``scene/materials.json``), this module writes the frame's

- ``rgb.png``: ``scene/scene_rgb.xml`` path-traced with an ``*_ad_rgb`` variant to linear Rec.709
  RGB, then the view transform of the Cycles output: ``Standard`` is the exact piecewise sRGB
  OETF (what Blender's Standard view on an sRGB display does); ``AgX`` is Blender's AgX sampled
  through Blender into a 41^3 LUT (``studio/bake_view_lut.py``, shipped in ``data/view_agx.npz``)
  and applied with a log2 shaper and trilinear interpolation (the published analytic AgX fit,
  :func:`agx_approx`, only if the LUT file is missing);
  ``Raw`` writes the clipped linear values. With ``denoise`` Open Image Denoise cleans the linear
  render first, guided by the first hit's albedo and normal (:mod:`studio.mitsuba.oidn`), as Cycles'
  denoiser does; without it the noise is set by ``spp`` alone.
- ground truth from Mitsuba ray intersections at exact pixel centres, one ray per pixel (no sampling,
  no pixel filter): ``z_depth.exr``, ``ray_distance.exr``, ``normal.exr`` (shading normal, camera
  frame OpenCV, facing the camera), ``albedo.exr`` (the material's linear base colour),
  ``nir_reflectance.exr`` (both read from the baked textures of ``scene/textures/`` at the hit's UV
  for patterned materials), ``instance.png``, ``material_id.png`` (16-bit, from the hit shape's id via
  ``scene/materials.json``) and ``mask.png``. Like Cycles, nothing nearer than the plane
  ``z = clip_start_m`` or beyond ``z = clip_end_m`` is seen (rays start on the near plane).
  The rays are cast into ``scene/scene.xml`` (the same
  meshes without the RGB scene's emitter rectangles, which Blender's camera does not see either).

The variant is chosen at the entry point (``llvm_ad_rgb`` by default, ``cuda_ad_rgb`` when a CUDA
device is usable, :func:`resolve_rgb_variant`). This module needs Mitsuba and the frame contract
only: the dToF adapter (``sensors.mitsuba``, mitransient) is not involved.
"""

from __future__ import annotations

import argparse
import json
import sys
import time
import warnings
from pathlib import Path

import numpy as np

from frameio import (
    FrameError,
    read_camera,
    read_image,
    read_json,
    write_exr,
    write_fields,
    write_json,
    write_rgb,
)
from frameio.camera import refuse_distorted
from frameio.errors import ConfigError
from studio.passes_defaults import DENOISE_PREFILTERS, DENOISE_QUALITIES

VIEW_TRANSFORMS = ("Standard", "AgX", "Raw")
DEFAULT_MAX_DEPTH = 14
"""Mitsuba path length (camera segment included) for Cycles' default 12 bounces: Cycles counts
bounces after the first hit (0 = direct light only) and Mitsuba counts segments (2 = direct light
only), so max_depth = bounces + 2."""

# ----------------------------------------------------------------------------- tone mapping (numpy)


def srgb_oetf(linear: np.ndarray) -> np.ndarray:
    """Piecewise sRGB encoding (IEC 61966-2-1) of linear values, clipped to 0..1."""
    x = np.clip(np.asarray(linear, dtype=np.float64), 0.0, 1.0)
    return np.where(x <= 0.0031308, 12.92 * x, 1.055 * np.power(x, 1.0 / 2.4) - 0.055)


_AGX_INSET = np.array(
    [
        [0.842479062253094, 0.0423282422610123, 0.0423756549057051],
        [0.0784335999999992, 0.878468636469772, 0.0784336],
        [0.0792237451477643, 0.0791661274605434, 0.879142973793104],
    ]
)
_AGX_OUTSET = np.array(
    [
        [1.19687900512017, -0.0528968517574562, -0.0529716355144438],
        [-0.0980208811401368, 1.15190312990417, -0.0980434501171241],
        [-0.0990297440797205, -0.0989611768448433, 1.15107367264116],
    ]
)
_AGX_MIN_EV, _AGX_MAX_EV = -12.47393, 4.026069


def agx_approx(linear: np.ndarray) -> np.ndarray:
    """Display-referred sRGB (0..1) through the analytic AgX fit (an approximation of Blender's AgX)."""
    x = np.maximum(np.asarray(linear, dtype=np.float64), 0.0) @ _AGX_INSET
    x = np.log2(np.maximum(x, 1e-10))
    x = np.clip((x - _AGX_MIN_EV) / (_AGX_MAX_EV - _AGX_MIN_EV), 0.0, 1.0)
    x2 = x * x
    x4 = x2 * x2
    y = 15.5 * x4 * x2 - 40.14 * x4 * x + 31.96 * x4 - 6.868 * x2 * x + 0.4298 * x2 + 0.1191 * x - 0.00232
    # The fitted sigmoid is already display-encoded (~sRGB): only the outset matrix remains.
    return np.clip(y @ _AGX_OUTSET, 0.0, 1.0)


LUT_DIR = Path(__file__).resolve().parent / "data"


def load_view_lut(view_transform: str) -> dict | None:
    """The baked LUT of a Blender view transform (``studio/bake_view_lut.py``), or None if absent."""
    path = LUT_DIR / f"view_{view_transform.lower().replace(' ', '_')}.npz"
    if not path.is_file():
        return None
    with np.load(path) as z:
        return {
            "lut": z["lut_u16"].astype(np.float64) / 65535.0,
            "min_ev": float(z["min_ev"]),
            "max_ev": float(z["max_ev"]),
            "path": str(path),
        }


def apply_view_lut(linear: np.ndarray, lut: dict) -> np.ndarray:
    """Display values (0..1) of ``linear`` (..., 3) through a baked LUT: per-channel log2 shaper over
    [min_ev, max_ev] (clamped, as AgX clamps its log encoding), then trilinear interpolation."""
    table = lut["lut"]
    n = table.shape[0]
    x = np.maximum(np.asarray(linear, dtype=np.float64), 2.0 ** lut["min_ev"])
    s = np.clip((np.log2(x) - lut["min_ev"]) / (lut["max_ev"] - lut["min_ev"]), 0.0, 1.0) * (n - 1)
    i0 = np.minimum(np.floor(s).astype(np.int64), n - 2)
    f = s - i0
    out = np.zeros(x.shape, dtype=np.float64)
    for corner in range(8):
        bits = [(corner >> c) & 1 for c in range(3)]
        w = np.ones(x.shape[:-1])
        for c, bit in enumerate(bits):
            w = w * (f[..., c] if bit else 1.0 - f[..., c])
        out += w[..., None] * table[i0[..., 0] + bits[0], i0[..., 1] + bits[1], i0[..., 2] + bits[2]]
    return out


def tone_map(linear: np.ndarray, view_transform: str) -> np.ndarray:
    """HxWx3 linear Rec.709 -> HxWx3 uint8 sRGB through the named view transform.

    ``Standard``: the sRGB OETF. ``AgX``: Blender's own AgX through the LUT baked from Blender
    (``studio/mitsuba/data/view_agx.npz``), or the analytic fit :func:`agx_approx` if that file is
    missing. ``Raw``: clipped linear."""
    if view_transform == "Standard":
        encoded = srgb_oetf(linear)
    elif view_transform == "AgX":
        lut = load_view_lut("AgX")
        if lut is None:
            warnings.warn(
                f"{LUT_DIR / 'view_agx.npz'} missing: AgX through the analytic fit, not Blender's LUT "
                "(python -m studio.bake_view_lut --view-transform AgX)",
                stacklevel=2,
            )
        encoded = apply_view_lut(linear, lut) if lut is not None else agx_approx(linear)
    elif view_transform == "Raw":
        encoded = np.clip(linear, 0.0, 1.0)
    else:
        raise ConfigError(
            f"view transform {view_transform!r}: the Mitsuba renderer supports {VIEW_TRANSFORMS}"
        )
    return np.clip(np.rint(encoded * 255.0), 0, 255).astype(np.uint8)


# ----------------------------------------------------------------------------- variant


def resolve_rgb_variant(requested: str | None = None) -> str:
    """``None``/``auto``: ``cuda_ad_rgb`` when a CUDA device is usable, else ``llvm_ad_rgb``;
    ``cuda``/``llvm``: that backend's ``*_ad_rgb``; anything else is used as named (must be ``*_rgb``)."""
    import mitsuba as mi

    if requested in (None, "", "auto"):
        name = "cuda_ad_rgb" if ("cuda_ad_rgb" in mi.variants() and _cuda_available()) else "llvm_ad_rgb"
    elif requested in ("cuda", "llvm"):
        name = f"{requested}_ad_rgb"
    else:
        name = requested
    if not name.endswith("_rgb"):
        raise ConfigError(
            f"Mitsuba variant {name!r}: the camera renderer needs an RGB variant (e.g. llvm_ad_rgb)"
        )
    if name not in mi.variants():
        raise ConfigError(f"Mitsuba variant {name!r} is not available; valid: {', '.join(mi.variants())}")
    return name


def _cuda_available() -> bool:
    """True when Dr.Jit can use a CUDA device."""
    try:
        import drjit as dr

        return bool(dr.has_backend(dr.JitBackend.CUDA))
    except Exception:  # noqa: BLE001 - no driver, no device: just not available
        return False


def renderer_versions(denoised: bool = False) -> dict[str, str]:
    """Versions of the renderer stack, for the frame's provenance (with ``denoised``, Open Image
    Denoise's too)."""
    import drjit as dr
    import mitsuba as mi

    versions = {"mitsuba": mi.__version__, "drjit": dr.__version__}
    if denoised:
        from studio.mitsuba.oidn import oidn_version

        versions["oidn"] = oidn_version()
    return versions


# ----------------------------------------------------------------------------- rendering


GUIDE_AOVS = "albedo:albedo,normal:sh_normal"
"""The denoiser's guides, rendered by Mitsuba's ``aov`` integrator: the first hit's albedo and
shading normal (world space)."""
GUIDE_MAX_SPP = 16
"""Samples per pixel of the guide pass at most: first hits only, so they converge quickly."""


def render_linear_rgb(
    mi, scene_xml: Path, spp: int, max_depth: int, seed: int, denoise: dict | None = None
) -> tuple[np.ndarray, float]:
    """Path-traced HxWx3 float32 linear RGB of ``scene_rgb.xml`` (its own sensor and film) and the
    seconds the denoising took. ``denoise`` (``{"quality", "prefilter"}``, see
    :func:`studio.mitsuba.oidn.denoise`): a second pass of ``min(spp, GUIDE_MAX_SPP)`` samples
    renders the guides (an ``aov`` integrator alone; wrapping the path tracer in it instead makes
    the render twice as slow: 3.4 against 1.6 s for a 320x240 room at 16 spp, the guide pass
    0.15 s) and OIDN denoises the colour; None = the raw render."""
    scene = mi.load_file(str(scene_xml), spp=int(spp), max_depth=int(max_depth))
    img = np.array(mi.render(scene, spp=int(spp), seed=int(seed)), dtype=np.float32)[..., :3]
    if denoise is None:
        return img, 0.0
    from studio.mitsuba.oidn import denoise as oidn_denoise

    t0 = time.perf_counter()
    guides = mi.load_dict({"type": "aov", "aovs": GUIDE_AOVS})
    aux = np.array(mi.render(scene, integrator=guides, spp=min(int(spp), GUIDE_MAX_SPP), seed=int(seed)))
    if aux.shape[:2] != img.shape[:2] or aux.shape[2] != 6:
        raise RuntimeError(f"{scene_xml}: the guide pass gave shape {aux.shape}, expected HxWx6")
    out = oidn_denoise(img, aux[..., :3], aux[..., 3:], denoise["quality"], denoise["prefilter"])
    return out, time.perf_counter() - t0


def ground_truth_maps(mi, folder: Path, cam: dict) -> dict[str, np.ndarray]:
    """Frame maps from one ray per pixel centre cast into ``scene/scene.xml`` (see module docstring)."""
    import drjit as dr

    scene_xml = folder / "scene" / "scene.xml"
    if not scene_xml.is_file():
        raise FrameError(f"{scene_xml}: file not found (the frame was exported without a Mitsuba scene)")
    info = read_json(folder / "scene" / "materials.json")
    # optimize=False: Mitsuba would otherwise merge meshes that share a BSDF and lose their ids.
    scene = mi.load_file(str(scene_xml), optimize=False)
    W, H = int(cam["width"]), int(cam["height"])
    K = np.array(cam["K"], dtype=np.float64)
    M = np.array(cam["world_from_camera"], dtype=np.float64)
    u, v = np.meshgrid(np.arange(W, dtype=np.float64), np.arange(H, dtype=np.float64))
    d_cam = np.stack([(u - K[0, 2]) / K[0, 0], (v - K[1, 2]) / K[1, 1], np.ones_like(u)], -1).reshape(-1, 3)
    scale = np.linalg.norm(d_cam, axis=1)  # |K^-1 (u, v, 1)|: ray_distance / z_depth
    d_world = (d_cam @ M[:3, :3].T) / scale[:, None]
    # Cycles (and Mitsuba's perspective sensor) clip at the plane z = clip_start: nothing nearer is
    # seen and the ray goes on behind it. Start each ray on that plane (Ray3f has no mint).
    near = float(cam.get("clip_start_m", 0.0)) * scale  # ray length to the plane, metres
    o = M[:3, 3] + d_world * near[:, None]
    ray = mi.Ray3f(
        mi.Point3f(*(mi.Float(np.ascontiguousarray(o[:, i], dtype=np.float32)) for i in range(3))),
        mi.Vector3f(*(mi.Float(np.ascontiguousarray(d_world[:, i], dtype=np.float32)) for i in range(3))),
    )
    si = scene.ray_intersect(ray)
    t = np.array(si.t, dtype=np.float64)
    hit = np.array(si.is_valid(), dtype=bool) & np.isfinite(t)
    t = np.where(hit, t + near, t)
    z = np.where(hit, t / np.where(hit, scale, 1.0), 0.0)
    hit &= (z > 0) & (z < float(cam["clip_end_m"]))
    n = np.stack([np.array(si.sh_frame.n[i], dtype=np.float64) for i in range(3)], -1)
    facing = np.sum(n * d_world, axis=1) > 0
    n = np.where(facing[:, None], -n, n)
    n_cam = n @ M[:3, :3]  # rows: R^T n
    length = np.linalg.norm(n_cam, axis=1, keepdims=True)
    n_cam = np.where(length > 1e-12, n_cam / np.maximum(length, 1e-12), 0.0)

    # Per-lane shape identity: the shape pointer's registry index, matched against each shape's own.
    lane_ids = np.array(dr.reinterpret_array(mi.UInt32, si.shape), dtype=np.int64)
    uv_all = np.stack([np.array(si.uv[0], dtype=np.float64), np.array(si.uv[1], dtype=np.float64)], -1)
    instance = np.zeros(H * W, dtype=np.int64)
    material = np.zeros(H * W, dtype=np.int64)
    albedo = np.zeros((H * W, 3), dtype=np.float64)
    nir = np.zeros(H * W, dtype=np.float64)
    objects, materials = info.get("objects", {}), info.get("materials", {})
    for shape in scene.shapes():
        name = shape.id()
        if name not in objects:
            continue
        sid = int(np.array(dr.reinterpret_array(mi.UInt32, mi.ShapePtr(shape)))[0])
        sel = hit & (lane_ids == sid)
        obj = objects[name]
        mat = materials.get(str(obj["material_id"]))
        if mat is None:
            raise FrameError(
                f"{folder / 'scene' / 'materials.json'}: no material {obj['material_id']} for {name}"
            )
        instance[sel] = obj["instance_id"]
        material[sel] = obj["material_id"]
        albedo[sel] = mat["base_color"]
        nir[sel] = mat["nir_reflectance"]
        if "textures" in mat and sel.any():
            uv = uv_all[sel]
            albedo[sel] = srgb_decode(sample_texture(_texture(folder, mat["textures"]["rgb"]), uv))
            nir[sel] = sample_texture(_texture(folder, mat["textures"]["nir"]), uv)[:, 0]
    hit &= instance > 0
    z = np.where(hit, z, 0.0)
    shape2 = (H, W)
    m3 = hit[:, None]
    return {
        "z_depth": z.reshape(shape2).astype(np.float32),
        "ray_distance": (z * scale).reshape(shape2).astype(np.float32),
        "normal": np.where(m3, n_cam, 0.0).reshape(H, W, 3).astype(np.float32),
        "albedo": np.where(m3, np.clip(albedo, 0, None), 0.0).reshape(H, W, 3).astype(np.float32),
        "nir_reflectance": np.where(hit, np.clip(nir, 0, 1), 0.0).reshape(shape2).astype(np.float32),
        "instance": np.where(hit, np.clip(instance, 0, 65535), 0).reshape(shape2).astype(np.uint16),
        "material_id": np.where(hit, np.clip(material, 0, 65535), 0).reshape(shape2).astype(np.uint16),
        "mask": hit.reshape(shape2),
    }


def _texture(folder: Path, rel: str) -> np.ndarray:
    """A baked texture of ``scene/`` as float 0..1, HxWxC (C = 1 or 3), rows in file order."""
    path = folder / "scene" / rel
    try:
        img = read_image(path)
    except FrameError as exc:
        raise FrameError(f"baked texture {exc}") from None
    img = img.astype(np.float64) / (65535.0 if img.dtype == np.uint16 else 255.0)
    return img[..., None] if img.ndim == 2 else img[..., :3]


def sample_texture(img: np.ndarray, uv: np.ndarray) -> np.ndarray:
    """Bilinear lookup with wrap-around (Mitsuba's ``bitmap``, ``wrap_mode = repeat``): texel
    (row i, column j) is centred on ``u = (j + 0.5) / W``, ``v = (i + 0.5) / H``. Returns (N, C)."""
    H, W = img.shape[:2]
    x, y = uv[:, 0] * W - 0.5, uv[:, 1] * H - 0.5
    x0, y0 = np.floor(x), np.floor(y)
    fx, fy = (x - x0)[:, None], (y - y0)[:, None]
    x0, y0 = x0.astype(np.int64) % W, y0.astype(np.int64) % H
    x1, y1 = (x0 + 1) % W, (y0 + 1) % H
    top = img[y0, x0] * (1 - fx) + img[y0, x1] * fx
    bottom = img[y1, x0] * (1 - fx) + img[y1, x1] * fx
    return top * (1 - fy) + bottom * fy


def srgb_decode(encoded: np.ndarray) -> np.ndarray:
    """Inverse of :func:`srgb_oetf` (0..1 -> linear)."""
    c = np.clip(encoded, 0.0, 1.0)
    return np.where(c <= 0.04045, c / 12.92, np.power((c + 0.055) / 1.055, 2.4))


def render_frame_folder(
    folder: str | Path,
    variant: str | None = None,
    spp: int = 64,
    max_depth: int = DEFAULT_MAX_DEPTH,
    view_transform: str = "Standard",
    seed: int = 0,
    ground_truth: bool = True,
    linear_exr: bool = False,
    denoise: dict | None = None,
) -> dict:
    """Render ``rgb.png`` (and the ground-truth maps) of one frame folder in place.

    ``spp`` 1..65536 samples per pixel; ``max_depth`` Mitsuba path length (1 = emitters only);
    ``seed`` the sampler seed (>= 0); ``linear_exr`` also writes ``rgb_linear.exr`` (HxWx3 linear,
    denoised when the render is); ``denoise`` ``{"quality": HIGH/BALANCED/FAST, "prefilter":
    ACCURATE/FAST/NONE}`` runs Open Image Denoise on the render (:mod:`studio.mitsuba.oidn`), None =
    none. Returns ``{"variant", "denoise", "timings_s": {"load_variant", "render", "denoise",
    "ground_truth", "write"}, ...}`` (``render`` includes ``denoise``).
    """
    folder = Path(folder)
    if view_transform not in VIEW_TRANSFORMS:
        raise ConfigError(
            f"view transform {view_transform!r}: the Mitsuba renderer supports {VIEW_TRANSFORMS}"
        )
    if spp < 1:
        raise ConfigError(f"spp {spp}: must be >= 1")
    camera = read_camera(folder, required_extra=("clip_start_m", "clip_end_m"))
    refuse_distorted(camera, folder, "the Mitsuba renderer (pinhole sensor)")
    cam = camera.as_dict()
    scene_rgb = folder / "scene" / "scene_rgb.xml"
    if not scene_rgb.is_file():
        raise FrameError(f"{scene_rgb}: file not found (re-export the frame with this version of the studio)")
    t = {}
    t0 = time.perf_counter()
    import mitsuba as mi

    name = resolve_rgb_variant(variant)
    mi.set_variant(name)  # no mitransient here: an RGB path tracer and ray casts only

    t["load_variant"] = time.perf_counter() - t0
    t0 = time.perf_counter()
    linear, t["denoise"] = render_linear_rgb(mi, scene_rgb, spp, max_depth, seed, denoise)
    if linear.shape[:2] != (int(cam["height"]), int(cam["width"])):
        raise FrameError(f"{scene_rgb}: film {linear.shape[1]}x{linear.shape[0]} differs from camera.json")
    t["render"] = time.perf_counter() - t0
    maps = None
    if ground_truth:
        t0 = time.perf_counter()
        maps = ground_truth_maps(mi, folder, cam)
        t["ground_truth"] = time.perf_counter() - t0
    t0 = time.perf_counter()
    write_rgb(folder / "rgb.png", tone_map(np.nan_to_num(linear, nan=0.0, posinf=0.0), view_transform))
    if linear_exr:
        write_exr(folder / "rgb_linear.exr", linear)
    if maps is not None:
        write_fields(folder, maps)  # the ground-truth maps, concurrently
    t["write"] = time.perf_counter() - t0
    return {
        "variant": name,
        "spp": int(spp),
        "max_depth": int(max_depth),
        "denoise": dict(denoise) if denoise else None,
        "view_transform": view_transform,
        "view_lut": (load_view_lut(view_transform) or {}).get("path", "") if view_transform == "AgX" else "",
        "seed": int(seed),
        "versions": renderer_versions(denoised=bool(denoise)),
        "timings_s": {k: round(v, 4) for k, v in t.items()},
    }


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(
        prog="python -m studio.mitsuba.camera_render",
        description="Render a studio frame folder's rgb.png and ground truth with Mitsuba 3.",
    )
    parser.add_argument("frame_dir", help="frame folder with camera.json and scene/scene_rgb.xml")
    parser.add_argument(
        "--variant", default=None, help="Mitsuba variant (default: cuda_ad_rgb if usable, else llvm_ad_rgb)"
    )
    parser.add_argument(
        "--spp", type=int, default=64, help="samples per pixel of the RGB render (default 64)"
    )
    parser.add_argument(
        "--max-depth", type=int, default=DEFAULT_MAX_DEPTH, help="path length (default %(default)s)"
    )
    parser.add_argument("--view-transform", default="Standard", choices=VIEW_TRANSFORMS)
    parser.add_argument("--seed", type=int, default=0, help="sampler seed (default 0)")
    parser.add_argument("--no-ground-truth", action="store_true", help="only write rgb.png")
    parser.add_argument("--linear-exr", action="store_true", help="also write rgb_linear.exr (linear RGB)")
    parser.add_argument("--timings-json", help="write the result record (timings, variant) to this file")
    parser.add_argument(
        "--denoise-quality",
        type=str.upper,
        choices=DENOISE_QUALITIES,
        help="denoise the render with Open Image Denoise at this quality (default: no denoiser)",
    )
    parser.add_argument(
        "--denoise-prefilter",
        type=str.upper,
        choices=DENOISE_PREFILTERS,
        default="ACCURATE",
        help="how the denoiser's albedo and normal guides are cleaned (default ACCURATE)",
    )
    args = parser.parse_args(argv)
    try:
        result = render_frame_folder(
            args.frame_dir,
            variant=args.variant,
            spp=args.spp,
            max_depth=args.max_depth,
            view_transform=args.view_transform,
            seed=args.seed,
            ground_truth=not args.no_ground_truth,
            linear_exr=args.linear_exr,
            denoise=(
                {"quality": args.denoise_quality, "prefilter": args.denoise_prefilter}
                if args.denoise_quality
                else None
            ),
        )
    except (FrameError, ValueError, OSError) as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    if args.timings_json:
        write_json(args.timings_json, result)
    print(json.dumps(result, sort_keys=True))
    return 0


if __name__ == "__main__":
    sys.exit(main())
