"""Render passes -> frame files (design.md 3, docs/studio.md).

Each frame is rendered twice with Cycles:

1. **Beauty**: ``rgb.png`` (8-bit sRGB through the chosen view transform), with the quality
   settings of :class:`RenderSettings` (samples, adaptive sampling, denoising, bounces, a
   1.5 px Blackman-Harris pixel filter). With lens distortion or a ``[photo]`` effect it is
   rendered as a linear EXR instead (:func:`read_linear_beauty`), developed by
   :mod:`studio.imaging` and saved through the same view transform (:func:`save_view_transformed`).
2. **Ground truth**: 1 sample, 0 bounces, pixel filter width 0.01 px (Blender's minimum), so every
   pixel sees exactly one camera ray through its centre (within +-0.005 px) and no value is mixed
   across an edge. Cycles writes the depth, object index and material index passes from the
   first sample only, and AOVs/normals from the only sample. Written to a temporary multilayer
   EXR and converted here:

   - ``z_depth.exr``: Cycles' Depth pass, which is planar depth along the optical axis.
   - ``ray_distance.exr``: ``z_depth * |K^-1 (u, v, 1)|`` at pixel centres (exact for a pinhole).
   - ``normal.exr``: Cycles' world-space shading normal rotated into the OpenCV camera frame.
   - ``albedo.exr`` / ``nir_reflectance.exr``: the material AOVs (linear RGB; 0..1).
   - ``instance.png`` / ``material_id.png``: 16-bit ids (0 = background); ``mask.png``: 255 where
     a ray hit geometry before ``clip_end``.

   Pixels without a hit are 0 in every float map. With lens distortion the ground truth is
   rendered as the wider pinhole image of ``studio.imaging.render_geometry`` and warped to the
   distorted frame by ``studio.imaging.warp_ground_truth`` (edge-preserving, never blending depths).
"""

from __future__ import annotations

import contextlib
import dataclasses
from pathlib import Path

import bpy
import numpy as np

from frameio import read_exr_channels
from scenes.spec import SceneSpec
from studio import compat
from studio.build import AOV_ALBEDO, AOV_NIR, BUMP_NODE
from studio.materials import NORMAL_MAP_NODE
from studio.passes_defaults import DEFAULTS

NO_HIT_Z = 1e9  # Cycles writes 1e10 where the camera ray escapes


@dataclasses.dataclass(frozen=True)
class RenderSettings:
    """Cycles settings of the beauty (RGB) render. Ground truth always uses 1 sample, no filter."""

    samples: int = DEFAULTS["samples"]
    """Maximum samples per pixel, 1..65536."""
    adaptive_threshold: float = DEFAULTS["adaptive_threshold"]
    """Adaptive sampling noise threshold (0 disables adaptive sampling)."""
    denoise: bool = True
    """Denoise the beauty pass (OpenImageDenoise on CPU)."""
    denoise_quality: str = DEFAULTS["denoise_quality"]
    """OpenImageDenoise quality: ``HIGH``, ``BALANCED`` or ``FAST`` (smaller networks, faster)."""
    denoise_prefilter: str = DEFAULTS["denoise_prefilter"]
    """Cleaning of the albedo/normal guides: ``ACCURATE`` (denoised first), ``FAST`` or ``NONE``."""
    sampling_pattern: str = DEFAULTS["sampling_pattern"]
    """Cycles' sampling pattern, one of ``studio.passes_defaults.SAMPLING_PATTERNS``."""
    light_tree: bool = DEFAULTS["light_tree"]
    """Cycles' light tree: each shading point picks the lamp (sun, area lamps, sky) to sample by
    its estimated contribution there; off, by the lamps' power alone, which costs less per sample
    and is noisier where one of several lamps dominates (docs/studio.md)."""
    max_bounces: int = DEFAULTS["max_bounces"]
    """Total light path bounces, 0..1024."""
    diffuse_bounces: int = DEFAULTS["diffuse_bounces"]
    """Diffuse bounces."""
    glossy_bounces: int = DEFAULTS["glossy_bounces"]
    """Glossy bounces (mirrors need some)."""
    transmission_bounces: int = DEFAULTS["transmission_bounces"]
    """Transmission bounces (a glass pane needs 2 per surface pair)."""
    device: str = "cpu"
    """``cpu`` or ``gpu``."""
    threads: int = 0
    """CPU threads (0 = all)."""
    view_transform: str = DEFAULTS["view_transform"]
    """Colour view transform for rgb.png (``AgX``, ``Standard``, ``Filmic``...)."""
    exposure: float = 0.0
    """Film exposure in stops."""


def configure(scene, settings: RenderSettings) -> str:
    """Set up Cycles once per process; returns the device backend used."""
    scene.render.engine = "CYCLES"
    backend = compat.configure_device(scene, settings.device)
    scene.render.threads_mode = "FIXED" if settings.threads > 0 else "AUTO"
    if settings.threads > 0:
        scene.render.threads = settings.threads
    scene.render.use_persistent_data = True
    scene.render.use_file_extension = False
    scene.render.film_transparent = False
    scene.cycles.use_auto_tile = False
    scene.view_settings.view_transform = settings.view_transform
    scene.view_settings.look = "None"
    scene.view_settings.exposure = settings.exposure
    scene.view_settings.gamma = 1.0
    scene.display_settings.display_device = "sRGB"
    return backend


AOVS = ((AOV_ALBEDO, "COLOR"), (AOV_NIR, "VALUE"))
"""The view-layer AOVs of the ground-truth render (name, type)."""


def _set_gt_passes(layer, on: bool) -> None:
    """Turn the ground-truth passes on (the 1-sample render) or off (the beauty render).

    The AOVs go with them: Cycles drops an AOV Output node whose AOV is not a pass of the
    view layer. With the albedo/NIR AOVs present, a patterned material's texture nodes feed an
    output outside the Mix Shader of :func:`studio.build._diffuse_rays_plain`, so Cycles
    evaluates them at every bounce instead of only in the textured branch (0.4-2 s of a 640x480
    indoor frame); the beauty render has no use for them."""
    layer.use_pass_z = on
    layer.use_pass_normal = on
    layer.use_pass_object_index = on
    layer.use_pass_material_index = on
    present = [a.name for a in layer.aovs]
    if on:
        added = False
        for name, kind in AOVS:
            if name not in present:
                aov = layer.aovs.add()
                aov.name, aov.type = name, kind
                added = True
        if added:  # Cycles keeps the shaders it compiled without the AOV Output nodes otherwise
            for mat in bpy.data.materials:
                mat.update_tag()
    else:
        for aov in [a for a in layer.aovs if a.name in dict(AOVS)]:
            layer.aovs.remove(aov)


def render_beauty(scene, settings: RenderSettings, png_path: Path, seed: int, linear: bool = False) -> None:
    """The RGB render: ``png_path`` through the view transform, or with ``linear`` a float32
    multilayer EXR of the linear scene-referred Combined pass (for :mod:`studio.imaging`)."""
    c = scene.cycles
    c.samples = settings.samples
    c.sampling_pattern = settings.sampling_pattern
    c.use_light_tree = settings.light_tree
    c.use_adaptive_sampling = settings.adaptive_threshold > 0
    if settings.adaptive_threshold > 0:
        c.adaptive_threshold = settings.adaptive_threshold
    c.use_denoising = settings.denoise
    if settings.denoise:
        c.denoiser = "OPENIMAGEDENOISE"
        c.denoising_input_passes = "RGB_ALBEDO_NORMAL"
        c.denoising_quality = settings.denoise_quality
        c.denoising_prefilter = settings.denoise_prefilter
    c.max_bounces = settings.max_bounces
    c.diffuse_bounces = settings.diffuse_bounces
    c.glossy_bounces = settings.glossy_bounces
    c.transmission_bounces = settings.transmission_bounces
    c.transparent_max_bounces = 8
    c.volume_bounces = 0
    c.caustics_reflective = c.caustics_refractive = False
    c.blur_glossy = 1.0
    c.seed = seed % (2**31)
    c.use_animated_seed = False
    scene.render.filter_size = 1.5
    c.pixel_filter_type = "BLACKMAN_HARRIS"
    _set_gt_passes(scene.view_layers[0], False)
    if linear:
        compat.set_multilayer_exr(scene.render.image_settings, "32", "NONE")
    else:
        compat.set_png(scene.render.image_settings, "RGB", "8")
    scene.render.filepath = str(png_path)
    bpy.ops.render.render(write_still=True)
    if not png_path.is_file():
        raise RuntimeError(f"{png_path}: Cycles did not write the RGB image")


def read_linear_beauty(exr_path: Path) -> np.ndarray:
    """HxWx3 float32 linear Rec.709 Combined pass of a ``render_beauty(linear=True)`` EXR."""
    ch = read_exr_channels(exr_path)
    return np.stack([_channel(ch, f".Combined.{a}") for a in "RGB"], axis=-1).astype(np.float32)


def save_view_transformed(scene, rgb_linear: np.ndarray, png_path: Path) -> None:
    """Write linear Rec.709 ``rgb_linear`` (HxWx3) as 8-bit ``png_path`` through the scene's view
    transform (Blender's own colour management, as a direct render would be saved)."""
    h, w = rgb_linear.shape[:2]
    image = bpy.data.images.new("dtof_photo", w, h, alpha=True, float_buffer=True)
    try:
        image.colorspace_settings.name = "Linear Rec.709"
        rgba = np.ones((h, w, 4), np.float32)
        rgba[..., :3] = rgb_linear
        image.pixels.foreach_set(rgba[::-1].ravel())  # Blender's rows run bottom to top
        compat.set_png(scene.render.image_settings, "RGB", "8")
        image.save_render(str(png_path), scene=scene)
    finally:
        bpy.data.images.remove(image)
    if not png_path.is_file():
        raise RuntimeError(f"{png_path}: Blender did not write the RGB image")


def _bump_strengths(values: dict | None = None) -> dict:
    """Strengths of the pattern materials' bump and the texture sets' normal-map nodes; with
    ``values``, set them ((material name, node name) -> strength; missing = 0)."""
    out = {}
    for mat in bpy.data.materials:
        for name in (BUMP_NODE, NORMAL_MAP_NODE):
            node = mat.node_tree.nodes.get(name) if mat.node_tree else None
            if node is not None:
                out[mat.name, name] = node.inputs["Strength"].default_value
                if values is not None:
                    node.inputs["Strength"].default_value = values.get((mat.name, name), 0.0)
    return out


def render_ground_truth(scene, exr_path: Path) -> None:
    """The 1-sample ground-truth render. Bump maps are switched off for it, so that
    ``normal.exr`` is the geometric (interpolated) surface normal, as Mitsuba's ray cast gives.
    So is the lighting (:func:`_lights_off`): no ground-truth pass depends on it."""
    saved = _bump_strengths({})
    try:
        with _lights_off(scene):
            _render_ground_truth(scene, exr_path)
    finally:
        _bump_strengths(saved)


@contextlib.contextmanager
def _lights_off(scene):
    """Every lamp's power and the world's Background strength at 0 while the block runs.

    Depth, normals, ids and the albedo/NIR AOVs do not depend on light, but Cycles still traces
    the direct-light (shadow) rays of the Combined pass at 0 bounces: without lights the same
    passes come out bit-identical and a furnished 640x480 room's ground-truth render takes about
    0.95 instead of 1.45 s. Cycles leaves lamps of zero power out of its light sampling; zeroing
    the power is a light-data update, where hiding the lamp objects (as this did before) changes
    the scene's visibility and makes Cycles sync every object again: about 0.2 s of a
    1,300-object street frame's ground-truth render measured on its own (``bench/gt_render_cost.py``;
    in ``dtof render`` the AOVs' shader recompile syncs the scene anyway, docs/benchmarks.md)."""
    # light datablock -> its power (a light shared by two lamp objects appears once)
    powers = {
        obj.data: obj.data.energy for obj in scene.objects if obj.type == "LIGHT" and not obj.hide_render
    }
    background = None
    if scene.world is not None and scene.world.node_tree is not None:
        background = next((n for n in scene.world.node_tree.nodes if n.type == "BACKGROUND"), None)
    strength = background.inputs["Strength"].default_value if background is not None else None
    try:
        for light in powers:
            light.energy = 0.0
        if background is not None:
            background.inputs["Strength"].default_value = 0.0
        yield
    finally:
        for light, energy in powers.items():
            light.energy = energy
        if background is not None:
            background.inputs["Strength"].default_value = strength


def _render_ground_truth(scene, exr_path: Path) -> None:
    c = scene.cycles
    c.samples = 1
    c.sampling_pattern = "TABULATED_SOBOL"  # the one sample's place does not follow the beauty's pattern
    c.use_adaptive_sampling = False
    c.use_denoising = False
    c.max_bounces = 0
    c.seed = 0
    c.pixel_filter_type = "BOX"
    scene.render.filter_size = 0.01  # Blender's minimum: the one sample lies within 0.005 px of the centre
    _set_gt_passes(scene.view_layers[0], True)
    compat.set_multilayer_exr(scene.render.image_settings, "32", "NONE")
    scene.render.filepath = str(exr_path)
    bpy.ops.render.render(write_still=True)
    if not exr_path.is_file():
        raise RuntimeError(f"{exr_path}: Cycles did not write the ground-truth EXR")


def _channel(channels: dict, suffix: str) -> np.ndarray:
    hits = [k for k in channels if k.endswith(suffix)]
    if len(hits) != 1:
        raise RuntimeError(f"ground-truth EXR: expected one channel ending in {suffix!r}, found {hits}")
    return channels[hits[0]]


def pixel_ray_norms(K: np.ndarray, width: int, height: int) -> np.ndarray:
    """|K^-1 (u, v, 1)| at pixel centres (u = column, v = row): ray_distance / z_depth."""
    u, v = np.meshgrid(np.arange(width, dtype=np.float64), np.arange(height, dtype=np.float64))
    x = (u - K[0, 2]) / K[0, 0]
    y = (v - K[1, 2]) / K[1, 1]
    return np.sqrt(x * x + y * y + 1.0)


def ground_truth_maps(exr_path: Path, spec: SceneSpec, K: np.ndarray | None = None) -> dict[str, np.ndarray]:
    """Convert the ground-truth EXR into the frame's maps (see module docstring). ``K``: the
    render's intrinsics when it is not the frame's (the wider pinhole render of a distorted lens)."""
    ch = read_exr_channels(exr_path)
    z = _channel(ch, ".Depth.Z").astype(np.float64)
    inst = np.rint(_channel(ch, ".Object Index.X")).astype(np.int64)
    mat = np.rint(_channel(ch, ".Material Index.X")).astype(np.int64)
    n_world = np.stack([_channel(ch, f".Normal.{a}") for a in "XYZ"], axis=-1).astype(np.float64)
    albedo = np.stack([_channel(ch, f".{AOV_ALBEDO}.{a}") for a in "RGB"], axis=-1)
    nir = _channel(ch, f".{AOV_NIR}.X")
    cam = spec.camera
    mask = (inst > 0) & np.isfinite(z) & (z > 0) & (z < min(NO_HIT_Z, cam.clip_end_m * 1.0001))
    R = np.array(cam.world_from_camera, dtype=np.float64)[:3, :3]
    n_cam = n_world @ R  # rows: R^T n
    length = np.linalg.norm(n_cam, axis=-1, keepdims=True)
    n_cam = np.where(length > 1e-12, n_cam / np.maximum(length, 1e-12), 0.0)
    K = np.array(cam.K() if K is None else K, dtype=np.float64)
    z_depth = np.where(mask, z, 0.0)
    m3 = mask[..., None]
    return {
        "z_depth": z_depth.astype(np.float32),
        "ray_distance": (z_depth * pixel_ray_norms(K, z.shape[1], z.shape[0])).astype(np.float32),
        "normal": np.where(m3, n_cam, 0.0).astype(np.float32),
        "albedo": np.where(m3, np.clip(albedo, 0, None), 0.0).astype(np.float32),
        "nir_reflectance": np.where(mask, np.clip(nir, 0, 1), 0.0).astype(np.float32),
        "instance": np.where(mask, np.clip(inst, 0, 65535), 0).astype(np.uint16),
        "material_id": np.where(mask, np.clip(mat, 0, 65535), 0).astype(np.uint16),
        "mask": np.where(mask, 255, 0).astype(np.uint8),
    }
