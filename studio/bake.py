"""Bake the procedural textures of a frame into small image textures for the Mitsuba export.

For each patterned, opaque material one period of its pattern (``pattern_period_m`` square,
exactly periodic, see ``studio/materials.py``) is baked by Cycles (``EMIT`` bake of the same
node tree, driven by the bake plane's UV times the period) into ``scene/textures/``:

- ``<material>_rgb.png``: linear base colour, sRGB-encoded 8-bit (Mitsuba decodes it, raw = false);
- ``<material>_nir.png``: NIR reflectance, 8-bit linear (raw);
- ``<material>_rough.png``: principled roughness, 8-bit linear (raw);
- ``<material>_normal.png``: tangent-space normal map from the baked relief (finite differences
  of the height times bump strength times ``BUMP_DISTANCE_M``), 8-bit ``(n + 1) / 2`` (raw).

All materials of a frame are baked in one Cycles bake call into one atlas image: a mesh with two
quads per material (colour; roughness / NIR / height) whose materials are copies of the frame's
own with the pattern's outputs wired to an Emission shader (``PATTERN_SOCKETS`` says where they
are), baked in a scene of its own (:data:`BAKE_SCENE`) so that the frame's objects play no
part. (An emission switch inside the render materials would cost the renders: Cycles hoists
nodes shared by two closure branches out of the branch skip, so every diffuse bounce would
evaluate the pattern.) Results are cached in this
process by the material's appearance fields, so replays and repeated materials bake once. At the
default 64 px a material costs about 5-20 kB on disk (128 px: 20-60 kB).
"""

from __future__ import annotations

import dataclasses
import hashlib
import json
from collections import OrderedDict
from pathlib import Path

import bpy
import numpy as np

from frameio import atomic_write_bytes, encode_exr, encode_png
from scenes.materials import IMAGE_PATTERN
from scenes.spec import MaterialSpec, SceneSpec
from studio.build import BUMP_DISTANCE_M, PATTERN_SOCKETS, UV_MAP, sky_radiance
from studio.console import filtered_stdout
from studio.materials import Nodes, finish_tree
from studio.passes_defaults import DEFAULTS

BAKE_PX = DEFAULTS["bake_px"]
"""Default bake resolution (pixels per pattern period)."""
TEXTURE_DIR = "textures"
BAKE_KIND_UV = "dtof_bake_kind"
"""UV map of the bake atlas whose u is 1 on a material's colour quad, 0 on its data quad."""
_CACHE: OrderedDict[str, dict[str, bytes]] = OrderedDict()
"""Baked PNGs per material instance (key: its parameters and the bake size), least recently used first."""
_CACHE_MAX = 512
IMAGE_BAKE_SCALE = 4
"""Texture sets (``pattern == "image"``, one image per period) are baked at this many times
``bake_px`` per period (256 px at the default 64): an image covers 1-2 m, a pattern period less."""


def bake_px_of(m: MaterialSpec, px: int) -> int:
    """Pixels per period of ``m``'s baked maps at the export's ``bake_px``."""
    return px * IMAGE_BAKE_SCALE if m.pattern == IMAGE_PATTERN else px


def baked(m: MaterialSpec) -> bool:
    """Whether the export bakes ``m`` (patterned and not glass)."""
    return m.pattern != "none" and m.transmission < 0.5


def _key(m: MaterialSpec, px: int) -> str:
    d = dataclasses.asdict(m)
    for k in ("material_id", "name", "kind"):
        d.pop(k)
    return hashlib.sha256(json.dumps([d, px], sort_keys=True).encode()).hexdigest()


def srgb_encode(linear: np.ndarray) -> np.ndarray:
    """Linear 0..1 -> 8-bit sRGB (IEC 61966-2-1 piecewise OETF)."""
    x = np.clip(linear, 0.0, 1.0)
    y = np.where(x <= 0.0031308, 12.92 * x, 1.055 * np.power(x, 1.0 / 2.4) - 0.055)
    return np.rint(y * 255.0).astype(np.uint8)


def _u8(x: np.ndarray) -> np.ndarray:
    return np.rint(np.clip(x, 0.0, 1.0) * 255.0).astype(np.uint8)


def normal_map(height: np.ndarray, period_m: float, relief_m: float) -> np.ndarray:
    """Tangent-space normals (HxWx3 uint8, ``(n + 1) / 2``) of a periodic height map 0..1 (column
    index grows with u, row index with v) whose full range is ``relief_m`` metres, one period =
    ``period_m`` metres."""
    px = period_m / height.shape[1]
    dh_du = (np.roll(height, -1, axis=1) - np.roll(height, 1, axis=1)) * relief_m / (2 * px)
    dh_dv = (np.roll(height, -1, axis=0) - np.roll(height, 1, axis=0)) * relief_m / (2 * px)
    n = np.stack([-dh_du, -dh_dv, np.ones_like(height)], axis=-1)
    n /= np.linalg.norm(n, axis=-1, keepdims=True)
    return _u8((n + 1.0) / 2.0)


def _bake_copy(m: MaterialSpec, img):
    """A copy of the frame's material ``m`` that emits its pattern: the colour where the
    ``dtof_bake_kind`` UV's u > 0.5, else (roughness, NIR, height); its active node is an image
    node on ``img`` (where the bake writes)."""
    src = bpy.data.materials[m.name]
    mat = src.copy()
    nt = mat.node_tree
    col, rough, nir, height = (
        next(s for s in nt.nodes[name].outputs if s.identifier == ident)
        for name, ident in src[PATTERN_SOCKETS]
    )
    n = Nodes(nt)
    kind = nt.nodes.new("ShaderNodeUVMap")
    kind.uv_map = BAKE_KIND_UV
    sep = nt.nodes.new("ShaderNodeSeparateXYZ")
    nt.links.new(kind.outputs["UV"], sep.inputs[0])
    emit_col = n.rgb_mix(n.xyz(rough, nir, height), col, n.math("GREATER_THAN", sep.outputs[0], 0.5))
    emission = nt.nodes.new("ShaderNodeEmission")
    nt.links.new(emit_col, emission.inputs["Color"])
    out = next(node for node in nt.nodes if node.type == "OUTPUT_MATERIAL")
    nt.links.new(emission.outputs[0], out.inputs["Surface"])
    tex = nt.nodes.new("ShaderNodeTexImage")
    tex.image = img
    nt.nodes.active = tex
    finish_tree(nt)
    return mat


def _atlas(specs: list[MaterialSpec], materials: list, px: int):
    """One mesh with two quads per material (colour, data) laid out in an atlas of tiles of
    ``px`` x ``px``; UV maps: ``bake`` (atlas position, where Cycles writes), ``dtof_uv`` (the
    pattern's coordinate: 0..period metres across each quad) and ``dtof_bake_kind`` (u = 1 on the
    colour quad). Returns the object and the atlas size (columns, rows) in tiles."""
    n = 2 * len(specs)
    cols = int(np.ceil(np.sqrt(n)))
    rows = int(np.ceil(n / cols))
    verts, faces, uv_atlas, uv_pat, uv_kind, mat_index = [], [], [], [], [], []
    for k in range(n):
        m = specs[k // 2]
        r, c = divmod(k, cols)
        x0, y0 = c, r
        base = len(verts)
        verts += [(x0, y0, 0), (x0 + 1, y0, 0), (x0 + 1, y0 + 1, 0), (x0, y0 + 1, 0)]
        faces.append((base, base + 1, base + 2, base + 3))
        uv_atlas += [
            (x0 / cols, y0 / rows),
            ((x0 + 1) / cols, y0 / rows),
            ((x0 + 1) / cols, (y0 + 1) / rows),
            (x0 / cols, (y0 + 1) / rows),
        ]
        S = float(m.pattern_period_m)
        uv_pat += [(0, 0), (S, 0), (S, S), (0, S)]
        uv_kind += [(float(k % 2),) * 2] * 4
        mat_index.append(k // 2)
    mesh = bpy.data.meshes.new("dtof_bake_atlas")
    mesh.from_pydata(verts, [], faces)
    for name, data in (("bake", uv_atlas), (UV_MAP, uv_pat), (BAKE_KIND_UV, uv_kind)):
        layer = mesh.uv_layers.new(name=name)
        layer.data.foreach_set("uv", np.asarray(data, dtype=np.float32).ravel())
    mesh.uv_layers.active = mesh.uv_layers["bake"]
    for mat in materials:
        mesh.materials.append(mat)
    mesh.polygons.foreach_set("material_index", mat_index)
    obj = bpy.data.objects.new("dtof_bake_atlas", mesh)
    return obj, cols, rows


TEXTURE_PNG_LEVEL = 1
"""zlib level of the baked texture PNGs: level 1 encodes them in half the time of level 6 for files
~9 % larger (measured on 192 smooth 128 px maps: 0.53 against 1.05 s, 1.72 against 1.58 MB); the
encode was 0.3-0.6 s of a furnished room's frame. Two threads gain nothing at these sizes (the
row filtering holds the GIL)."""


def _files(m: MaterialSpec, colour: np.ndarray, data: np.ndarray) -> dict[str, bytes]:
    """PNG bytes of the four maps from the baked (px, px, 3) colour and data tiles (Blender's row
    order: row index grows with v), written in that order: Mitsuba's bitmap puts v = 0 on the
    file's first row (checked with a ray-traced quad whose corners carry known UVs)."""
    height = data[..., 2]
    relief = float(m.bump) * BUMP_DISTANCE_M
    if m.pattern == IMAGE_PATTERN and m.texture_normal:
        normal = _resampled_normal_map(m, colour.shape[0])
    else:
        normal = normal_map(height, float(m.pattern_period_m), relief)
    return {
        "rgb": encode_png(srgb_encode(colour), TEXTURE_PNG_LEVEL),
        "rough": encode_png(_u8(data[..., 0]), TEXTURE_PNG_LEVEL),
        "nir": encode_png(_u8(data[..., 1]), TEXTURE_PNG_LEVEL),
        "normal": encode_png(normal, TEXTURE_PNG_LEVEL),
    }


def _resampled_normal_map(m: MaterialSpec, px: int) -> np.ndarray:
    """A texture set's own normal map at ``px`` x ``px`` (one period; Blender's row order, like the
    baked tiles), OpenGL convention (DirectX green flipped), 8-bit ``(n + 1) / 2``."""
    src = bpy.data.images.load(m.texture_normal, check_existing=False)
    try:
        src.colorspace_settings.name = "Non-Color"
        if src.size[0] == 0:
            raise RuntimeError(f"{m.texture_normal}: Blender cannot read this normal map")
        src.scale(px, px)
        buf = np.empty(px * px * 4, dtype=np.float32)
        src.pixels.foreach_get(buf)
    finally:
        bpy.data.images.remove(src)
    rgb = buf.reshape(px, px, 4)[..., :3].copy()
    if m.texture_normal_convention == "dx":
        rgb[..., 1] = 1.0 - rgb[..., 1]
    return _u8(rgb)


def bake_textures(scene, spec: SceneSpec, out_dir: Path, px: int = BAKE_PX) -> dict[int, dict]:
    """Bake every :func:`baked` material of ``spec`` into ``out_dir/textures``; returns
    material id -> {map name: path relative to ``out_dir``, "period_m": metres, "px": pixels}."""
    todo = [m for m in spec.materials if baked(m)]
    if not todo:
        return {}
    (out_dir / TEXTURE_DIR).mkdir(parents=True, exist_ok=True)
    keys = {m.material_id: _key(m, bake_px_of(m, px)) for m in todo}
    found = {keys[m.material_id]: _CACHE[keys[m.material_id]] for m in todo if keys[m.material_id] in _CACHE}
    missing = list({keys[m.material_id]: m for m in todo if keys[m.material_id] not in found}.values())
    for size in sorted({bake_px_of(m, px) for m in missing}):  # one bake per tile size
        found.update(_bake(scene, [m for m in missing if bake_px_of(m, px) == size], size))
    for key, files in found.items():  # keep this frame's bakes the most recent; evict the oldest
        _CACHE[key] = files
        _CACHE.move_to_end(key)
    while len(_CACHE) > _CACHE_MAX:
        _CACHE.popitem(last=False)
    result, written = {}, {}
    for m in todo:
        key = keys[m.material_id]
        if (
            key in written
        ):  # the same appearance (e.g. one texture set on several instances): one set of files
            result[m.material_id] = dict(written[key])
            continue
        entry = {"period_m": m.pattern_period_m, "px": bake_px_of(m, px)}
        for kind, data in found[key].items():
            rel = f"{TEXTURE_DIR}/{m.name}_{kind}.png"
            (out_dir / rel).write_bytes(data)
            entry[kind] = rel
        result[m.material_id] = written[key] = entry
    return result


BAKE_SCENE = "dtof_bake"
"""The scene the atlas is baked in (kept across frames; it holds nothing but the atlas while a
bake runs)."""


def _bake_scene(scene):
    """The bake scene, with ``scene``'s Cycles device and threads: 1 sample, no persistent data.

    A scene of its own spares hiding and re-showing every object of the frame (and the depsgraph
    update that follows) around each bake, ~0.2 s for a furnished room; and Cycles with
    persistent data bakes the first object of a bake after a render black, which the frame's
    scene needs for its renders."""
    bake_scene = bpy.data.scenes.get(BAKE_SCENE)
    if bake_scene is None:
        bake_scene = bpy.data.scenes.new(BAKE_SCENE)
        bake_scene.render.engine = "CYCLES"
        bake_scene.render.use_persistent_data = False
        bake_scene.cycles.samples = 1
        bake_scene.cycles.use_adaptive_sampling = False
        bake_scene.cycles.use_denoising = False
        bake = bake_scene.render.bake
        bake.use_selected_to_active = False
        bake.target = "IMAGE_TEXTURES"
        bake.margin = 0
        bake.use_clear = True
    bake_scene.cycles.device = scene.cycles.device
    bake_scene.render.threads_mode = scene.render.threads_mode
    bake_scene.render.threads = scene.render.threads
    return bake_scene


BAKE_NOTICE = "Baking map saved to internal image"
"""What Blender prints on stdout after every bake to an image it has not saved ("Info: Baking map
saved to internal image, save it externally or pack it"): the atlas is read from memory and
removed, so for ``dtof render`` it is noise, once per frame."""


def _without_bake_notice():
    """Drop :data:`BAKE_NOTICE` lines from what is written to file descriptor 1 inside the block
    (Blender's C code and Python alike); every other line is passed on to stdout afterwards."""
    return filtered_stdout(lambda line: BAKE_NOTICE not in line)


def _bake(scene, materials: list[MaterialSpec], px: int) -> dict[str, dict[str, bytes]]:
    """Bake ``materials`` (built by ``studio/build.py`` in ``scene``) in one Cycles bake call;
    returns cache key -> {map name: PNG bytes}."""
    baked_files: dict[str, dict[str, bytes]] = {}
    n = 2 * len(materials)
    cols = int(np.ceil(np.sqrt(n)))
    rows = int(np.ceil(n / cols))
    img = bpy.data.images.new("dtof_bake_atlas", cols * px, rows * px, alpha=False, float_buffer=True)
    img.colorspace_settings.name = "Non-Color"
    copies = [_bake_copy(m, img) for m in materials]
    obj, cols, rows = _atlas(materials, copies, px)
    bake_scene = _bake_scene(scene)
    try:
        bake_scene.collection.objects.link(obj)
        layer = bake_scene.view_layers[0]
        with bpy.context.temp_override(
            scene=bake_scene,
            view_layer=layer,
            active_object=obj,
            object=obj,
            selected_objects=[obj],
            selected_editable_objects=[obj],
        ):
            with _without_bake_notice():
                bpy.ops.object.bake(type="EMIT")
        buf = np.empty(cols * px * rows * px * 4, dtype=np.float32)
        img.pixels.foreach_get(buf)
        atlas = buf.reshape(rows * px, cols * px, 4)
        for i, m in enumerate(materials):
            tiles = []
            for k in (2 * i, 2 * i + 1):  # data quad, colour quad
                r, c = divmod(k, cols)
                tiles.append(atlas[r * px : (r + 1) * px, c * px : (c + 1) * px, :3])
            baked_files[_key(m, px)] = _files(m, tiles[1], tiles[0])
    finally:  # one batch removal: each single remove scans the whole file for users
        bpy.data.batch_remove([obj, obj.data, img, *copies])
    return baked_files


SKY_FILE = "sky.exr"
"""The physical sky of a frame for the Mitsuba export (``scene/sky.exr``)."""


def bake_sky(spec: SceneSpec, out_dir: Path) -> str | None:
    """Write the frame's physical sky into ``out_dir/sky.exr``: the very image Cycles lit the
    frame with (``studio.build.sky_radiance``: linear RGB radiance in Blender units,
    equirectangular, first row = zenith, 256 x 128, ~0.3 MB). Returns the file name relative to
    ``out_dir``, or None for a uniform sky (the export keeps its ``constant`` emitter). Its
    Mitsuba ``envmap`` to_world is ``studio.mitsuba.scene_rgb.SKY_TO_WORLD``."""
    if spec.world.sky_model == "uniform":
        return None
    atomic_write_bytes(out_dir / SKY_FILE, encode_exr(sky_radiance(spec.world)))
    return SKY_FILE
