"""Blender version differences, in one place. Blender 5.0 first; 4.2/4.5 LTS where cheap.

- Multilayer EXR output: 5.0 selects it with ``image_settings.media_type = 'MULTI_LAYER_IMAGE'``
  (``file_format`` then reads ``OPEN_EXR_MULTILAYER``); 4.x sets ``file_format`` directly.
- Principled BSDF socket names: 4.0+ ``Transmission Weight``; 3.x ``Transmission``.
- Node-based materials/worlds: 5.0 always uses nodes (``use_nodes`` is deprecated); 4.x needs it.
- Point/spot/area "soft falloff" (4.0+) changes near-field irradiance; off for physical lights.
- ``Mesh.shade_smooth`` exists from 4.1; older versions set ``polygon.use_smooth``.
- Cycles GPU devices are enabled through the add-on preferences (CUDA/OPTIX/HIP/ONEAPI/METAL).
"""

from __future__ import annotations

import bpy

VERSION: tuple[int, int, int] = tuple(bpy.app.version)


def version_info() -> dict:
    """Versions recorded in camera.json and manifest.jsonl."""
    return {
        "blender": bpy.app.version_string,
        "blender_build_hash": bpy.app.build_hash.decode()
        if isinstance(bpy.app.build_hash, bytes)
        else str(bpy.app.build_hash),
    }


def set_multilayer_exr(image_settings, color_depth: str = "32", codec: str = "NONE") -> None:
    if hasattr(image_settings, "media_type"):
        image_settings.media_type = "MULTI_LAYER_IMAGE"
    else:
        image_settings.file_format = "OPEN_EXR_MULTILAYER"
    image_settings.color_depth = color_depth
    image_settings.exr_codec = codec


def set_png(image_settings, color_mode: str = "RGB", color_depth: str = "8") -> None:
    if hasattr(image_settings, "media_type"):
        image_settings.media_type = "IMAGE"
    image_settings.file_format = "PNG"
    image_settings.color_mode = color_mode
    image_settings.color_depth = color_depth
    image_settings.compression = 15


def enable_nodes(idblock) -> None:
    if VERSION < (5, 0, 0) and hasattr(idblock, "use_nodes"):
        idblock.use_nodes = True
    elif idblock.node_tree is None and hasattr(idblock, "use_nodes"):
        idblock.use_nodes = True


def principled_input(node, name: str):
    aliases = {"Transmission Weight": ("Transmission Weight", "Transmission")}
    for candidate in aliases.get(name, (name,)):
        if candidate in node.inputs:
            return node.inputs[candidate]
    raise KeyError(f"Principled BSDF has no input {name!r} in Blender {bpy.app.version_string}")


def physical_light(light) -> None:
    if hasattr(light, "use_soft_falloff"):
        light.use_soft_falloff = False


def shade_smooth(mesh, smooth_faces=None) -> None:
    """Smooth every face (``smooth_faces`` None) or the faces whose flag is True."""
    n = len(mesh.polygons)
    if smooth_faces is None:
        flags = [True] * n
    else:
        flags = list(smooth_faces)
    mesh.polygons.foreach_set("use_smooth", flags)
    mesh.update()


def configure_device(scene, device: str) -> str:
    """Select Cycles' device: ``cpu`` or ``gpu`` (the first available GPU backend). Returns what was used."""
    if device == "cpu":
        scene.cycles.device = "CPU"
        return "CPU"
    prefs = bpy.context.preferences.addons["cycles"].preferences
    for backend in ("OPTIX", "CUDA", "HIP", "ONEAPI", "METAL"):
        try:
            prefs.compute_device_type = backend
        except TypeError:
            continue
        prefs.get_devices()
        gpus = [d for d in prefs.devices if d.type == backend]
        if gpus:
            for d in prefs.devices:
                d.use = d.type == backend
            scene.cycles.device = "GPU"
            return backend
    raise RuntimeError("--device gpu: Cycles found no GPU (tried OPTIX, CUDA, HIP, ONEAPI, METAL)")
