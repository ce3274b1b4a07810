"""Export the built scene for Mitsuba 3: ``scene/scene.xml`` + ``scene/meshes/<object>.ply``.

- Meshes: every object's evaluated mesh (bevel/subdivision applied), triangulated, in Blender
  world coordinates (metres), binary little-endian PLY with float32 x,y,z and int32 triangles.
  This is what ``bpy.ops.wm.ply_export(export_triangulated_mesh=True, forward_axis='Y',
  up_axis='Z')`` writes, done directly from the mesh arrays because the operator costs a
  selection change and a file dialog context per object.
- BSDFs carry the NIR reflectance (the sensor's wavelength), not the RGB albedo:
  transmission >= 0.5 -> ``dielectric``/``roughdielectric`` (int_ior = ior);
  metallic >= 0.5 -> ``conductor``/``roughconductor`` with ``specular_reflectance`` = NIR reflectance;
  otherwise ``diffuse`` with ``reflectance`` = NIR reflectance (Lambertian at the sensor
  wavelength). Rough variants use ``alpha = roughness^2`` (GGX) when roughness > 0.02.
- Lights in NIR units: the sun as ``directional`` (irradiance = spectral irradiance W m^-2 nm^-1),
  the sky as ``constant`` (radiance W m^-2 sr^-1 nm^-1), point and area lamps as ``point``
  (intensity W sr^-1 nm^-1; no emitter geometry, as lights are invisible to Blender's camera);
  lights with zero NIR output are left out.
  The dToF laser is not part of the scene (the sensor model adds it).
- The camera as a ``perspective`` sensor (fov_axis x, box filter, film = image size), whose
  to_world is ``world_from_camera`` with x and y negated (Mitsuba's camera looks down +z with +y up
  and +x left).
- ``scene/materials.json``: material id -> full material (RGB and NIR) and object -> ids, for tools
  that need more than the XML says.
- ``scene/scene_rgb.xml``: the same meshes and camera with the RGB materials and visible lights
  (``studio/mitsuba/scene_rgb.py``), which ``--renderer mitsuba`` renders; a frame lit by an
  environment map gets a copy of it (``scene/textures/envmap.exr``, ``studio/assets.py``) as an
  ``envmap`` emitter there. ``scene.xml`` keeps the constant NIR sky (an RGB map says nothing
  about 905-940 nm). Without an environment map, a physical sky is baked by Cycles into
  ``scene/sky.exr`` and is the RGB scene's ``envmap``; the NIR scene keeps a ``constant`` sky of
  the spec's (elevation-scaled) ``nir_sky_radiance``.
"""

from __future__ import annotations

import json
from pathlib import Path
from xml.sax.saxutils import quoteattr

import bpy
import numpy as np

from frameio import confined
from scenes.spec import MaterialSpec, SceneSpec, rotation_matrix_deg
from studio.assets import export_envmap
from studio.bake import BAKE_PX, bake_sky, bake_textures
from studio.build import UV_MAP
from studio.mitsuba.scene_rgb import bitmap, bsdf_family, rgb_scene_xml

_FLAT_SHAPES = ("box", "plane")


def write_ply(
    path: Path,
    vertices: np.ndarray,
    triangles: np.ndarray,
    normals: np.ndarray | None = None,
    uv: np.ndarray | None = None,
) -> None:
    """Binary little-endian PLY: float32 x,y,z (+ nx,ny,nz, + u,v) vertices, int32 triangle lists."""
    cols = [np.asarray(vertices, dtype="<f4")]
    props = ["x", "y", "z"]
    if normals is not None:
        cols.append(np.asarray(normals, dtype="<f4"))
        props += ["nx", "ny", "nz"]
    if uv is not None:
        cols.append(np.asarray(uv, dtype="<f4"))
        props += ["u", "v"]
    vertices = np.ascontiguousarray(np.concatenate(cols, axis=1), dtype="<f4")
    faces = np.empty(len(triangles), dtype=[("n", "u1"), ("v", "<i4", (3,))])
    faces["n"] = 3
    faces["v"] = triangles
    header = (
        "ply\nformat binary_little_endian 1.0\n"
        "comment dtof-studio export, Blender world coordinates, metres\n"
        f"element vertex {len(vertices)}\n"
        + "".join(f"property float {p}\n" for p in props)
        + f"element face {len(faces)}\nproperty list uchar int vertex_indices\nend_header\n"
    )
    path.write_bytes(header.encode("ascii") + vertices.tobytes() + faces.tobytes())


def mesh_arrays(
    obj, depsgraph, uv_scale: float | None = None, normals: bool = False, cache: dict | None = None
):
    """World-space vertices (N,3) float64 and triangles (M,3) int32 of the evaluated object.

    With ``uv_scale``, also per-vertex ``dtof_uv`` texture coordinates times ``uv_scale`` (N,2)
    and, with ``normals``, Blender's corner (shading) normals in world space (N,3); vertices are
    then split where a corner's UV or normal differs. Returns (vertices, triangles, normals, uv)
    with None for what was not asked.

    ``cache``: a dict kept across the objects of one export, where the object-space arrays of a
    mesh that several unmodified objects share (the studio's alike parts) are computed once;
    each object's own transform is applied as before, so the arrays are the same.
    """
    key = None
    if cache is not None and not obj.modifiers and obj.data is not None:
        key = (obj.data.name, uv_scale, normals)
    local = cache.get(key) if key is not None else None
    if local is None:
        local = _local_arrays(obj, depsgraph, uv_scale, normals)
        if key is not None:
            cache[key] = local
    co, tris, table, inverse = local
    M = np.array(obj.matrix_world, dtype=np.float64)
    co = co.reshape(-1, 3).astype(np.float64) @ M[:3, :3].T + M[:3, 3]
    if table is None:
        return co, tris, None, None
    verts = co[table[:, 0].astype(np.int64)]
    n_world = None
    if table.shape[1] > 3:
        n_world = table[:, 3:6] @ M[:3, :3].T
        n_world /= np.maximum(np.linalg.norm(n_world, axis=1, keepdims=True), 1e-12)
    return verts, inverse, n_world, table[:, 1:3]


def _local_arrays(obj, depsgraph, uv_scale: float | None, normals: bool):
    """``(vertex coordinates (float32, object space), triangles, split table, split triangles)``
    of the evaluated object: the table (one row per split vertex: original index, u, v and, with
    normals, the object-space corner normal) and its triangles are None without UVs."""
    ev = obj.evaluated_get(depsgraph)
    me = ev.to_mesh()
    try:
        me.calc_loop_triangles()
        co = np.empty(len(me.vertices) * 3, dtype=np.float32)
        me.vertices.foreach_get("co", co)
        tris = np.empty(len(me.loop_triangles) * 3, dtype=np.int32)
        me.loop_triangles.foreach_get("vertices", tris)
        corners = uvs = nrm = None
        if uv_scale is not None and UV_MAP in me.uv_layers:
            corners = np.empty(len(me.loop_triangles) * 3, dtype=np.int32)
            me.loop_triangles.foreach_get("loops", corners)
            uvs = np.empty(len(me.loops) * 2, dtype=np.float32)
            me.uv_layers[UV_MAP].data.foreach_get("uv", uvs)
            if normals:
                nrm = np.empty(len(me.loops) * 3, dtype=np.float32)
                me.corner_normals.foreach_get("vector", nrm)
    finally:
        ev.to_mesh_clear()
    tris = tris.reshape(-1, 3)
    if corners is None:
        return co, tris, None, None
    uv_c = uvs.reshape(-1, 2)[corners].astype(np.float64) * uv_scale
    keys = [tris.reshape(-1, 1).astype(np.float64), uv_c]
    if nrm is not None:
        keys.append(np.round(nrm.reshape(-1, 3)[corners].astype(np.float64), 6))
    table, inverse = np.unique(np.concatenate(keys, axis=1), axis=0, return_inverse=True)
    return co, tris, table, inverse.reshape(-1, 3).astype(np.int32)


def _f(x: float) -> str:
    return repr(float(x))


def _bsdf_xml(m: MaterialSpec, tex: dict | None = None) -> str:
    """NIR BSDF of ``m`` (see the module docstring); with baked textures ``tex`` the reflectance
    is the ``nir`` bitmap (diffuse reflectance, or a metal's specular reflectance)."""
    rho = min(max(m.nir_reflectance, 0.0), 1.0)
    alpha = m.roughness**2
    rough = m.roughness > 0.02
    bid = quoteattr(m.name)
    if m.transmission >= 0.5:
        kind = "roughdielectric" if rough else "dielectric"
        extra = f'<float name="alpha" value="{_f(alpha)}"/>' if rough else ""
        return (
            f'  <bsdf type="{kind}" id={bid}>\n    <float name="int_ior" value="{_f(m.ior)}"/>\n'
            f'    <float name="ext_ior" value="1.000277"/>{extra}\n  </bsdf>\n'
        )
    if m.metallic >= 0.5:
        kind = "roughconductor" if rough else "conductor"
        extra = f'\n    <float name="alpha" value="{_f(alpha)}"/>' if rough else ""
        spec = (
            bitmap("specular_reflectance", tex["nir"], raw=True)
            if tex
            else (f'<float name="specular_reflectance" value="{_f(rho)}"/>')
        )
        return (
            f'  <bsdf type="{kind}" id={bid}>\n    <string name="material" value="none"/>\n'
            f"    {spec}{extra}\n  </bsdf>\n"
        )
    refl = f'<float name="reflectance" value="{_f(rho)}"/>'
    if tex:
        refl = bitmap("reflectance", tex["nir"], raw=True)
    return f'  <bsdf type="diffuse" id={bid}>\n    {refl}\n  </bsdf>\n'


def _matrix(M: np.ndarray) -> str:
    return " ".join(_f(x) for x in np.asarray(M, dtype=np.float64).ravel())


def mitsuba_to_world(world_from_camera) -> np.ndarray:
    """Mitsuba sensor to_world from an OpenCV world_from_camera: negate the x and y columns."""
    M = np.array(world_from_camera, dtype=np.float64)
    M[:3, 0] *= -1.0
    M[:3, 1] *= -1.0
    return M


def sensor_xml(spec: SceneSpec) -> str:
    """The Mitsuba ``perspective`` sensor block of the frame camera (both scene files share it)."""
    cam = spec.camera
    to_world = _matrix(mitsuba_to_world(cam.world_from_camera))
    return "".join(
        [
            '  <sensor type="perspective" id="camera">\n',
            '    <string name="fov_axis" value="x"/>\n',
            f'    <float name="fov" value="{_f(cam.hfov_deg)}"/>\n',
            f'    <float name="near_clip" value="{_f(cam.clip_start_m)}"/>\n',
            f'    <float name="far_clip" value="{_f(cam.clip_end_m)}"/>\n',
            f'    <transform name="to_world"><matrix value="{to_world}"/></transform>\n',
            '    <sampler type="independent"><integer name="sample_count" value="$spp"/></sampler>\n',
            f'    <film type="hdrfilm"><integer name="width" value="{cam.width}"/>'
            f'<integer name="height" value="{cam.height}"/><rfilter type="box"/></film>\n',
            "  </sensor>\n",
        ]
    )


def _shapes_xml(spec: SceneSpec, objects: dict, mesh_dir: Path, depsgraph, textures: dict):
    """Write every object's PLY; returns (shape XML parts, RGB shape entries, triangle count)."""
    parts, rgb_shapes, n_tris = [], [], 0
    cache: dict = {}  # object-space arrays of the meshes alike parts share
    for o in spec.objects:
        m = spec.material(o.material_id)
        flat = o.shape in _FLAT_SHAPES and o.bevel_m == 0 and o.subdivision == 0
        tex = textures.get(o.material_id)
        uv_scale = 1.0 / m.pattern_period_m if tex else None
        verts, tris, normals, uv = mesh_arrays(objects[o.name], depsgraph, uv_scale, not flat, cache)
        if len(tris) == 0:
            continue
        n_tris += len(tris)
        # Object names come from recipes and (hand-edited) spec files: never a path out of scene/.
        write_ply(confined(mesh_dir, f"{o.name}.ply", "object name"), verts, tris, normals, uv)
        face_normals = "true" if flat else "false"
        rgb_shapes.append((o.name, o.material_id, flat, o.shape == "plane"))
        parts.append(
            f'  <shape type="ply" id={quoteattr(o.name)}>\n'
            f'    <string name="filename" value="meshes/{o.name}.ply"/>\n'
            f'    <boolean name="face_normals" value="{face_normals}"/>\n'
            f"    <ref id={quoteattr(m.name)}/>\n  </shape>\n"
        )
    return parts, rgb_shapes, n_tris


def _nir_emitters_xml(spec: SceneSpec) -> list[str]:
    parts = []
    for light in spec.lights:
        if light.nir_strength <= 0:
            continue
        R = np.array(rotation_matrix_deg(light.rotation_deg))
        if light.kind == "sun":
            d = -R[:, 2]
            parts.append(
                f'  <emitter type="directional" id={quoteattr(light.name)}>\n'
                f'    <vector name="direction" x="{_f(d[0])}" y="{_f(d[1])}" z="{_f(d[2])}"/>\n'
                f'    <float name="irradiance" value="{_f(light.nir_strength)}"/>\n  </emitter>\n'
            )
        else:
            # Area lights too: Blender does not show lights to camera rays, and a Mitsuba
            # rectangle would be hit by the sensor's rays, so lamps are point emitters here.
            p = light.location_m
            parts.append(
                f'  <emitter type="point" id={quoteattr(light.name)}>\n'
                f'    <point name="position" x="{_f(p[0])}" y="{_f(p[1])}" z="{_f(p[2])}"/>\n'
                f'    <float name="intensity" value="{_f(light.nir_strength)}"/>\n  </emitter>\n'
            )
    if spec.world.nir_sky_radiance > 0:
        parts.append(
            f'  <emitter type="constant" id="sky">\n'
            f'    <float name="radiance" value="{_f(spec.world.nir_sky_radiance)}"/>\n  </emitter>\n'
        )
    return parts


_MATERIAL_KEYS = (
    "name",
    "kind",
    "base_color",
    "nir_reflectance",
    "roughness",
    "metallic",
    "transmission",
    "ior",
)


def _materials_info(spec: SceneSpec, textures: dict) -> dict:
    materials = {}
    for m in spec.materials:
        entry = {k: getattr(m, k) for k in _MATERIAL_KEYS}
        entry["pattern"] = m.pattern
        entry["mitsuba_bsdf"] = _bsdf_xml(m).split('"')[1]
        entry["mitsuba_rgb_bsdf"] = bsdf_family(m)
        if m.material_id in textures:
            entry["textures"] = textures[m.material_id]
        materials[str(m.material_id)] = entry
    objects = {
        o.name: {"instance_id": o.instance_id, "material_id": o.material_id, "group": o.group, "role": o.role}
        for o in spec.objects
    }
    return {"materials": materials, "objects": objects}


def export_scene(
    spec: SceneSpec,
    objects: dict,
    out_dir: Path,
    depsgraph=None,
    scene=None,
    bake_px: int = BAKE_PX,
    bump: bool = False,
) -> dict:
    """Write ``out_dir/scene.xml``, ``scene_rgb.xml``, ``meshes/*.ply``, ``textures/*.png``,
    ``materials.json`` and, for a physical sky, ``sky.exr`` (``studio.bake.bake_sky``).

    ``objects``: object name -> Blender object, as returned by ``build_scene``. The procedural
    textures are baked at ``bake_px`` pixels per period (0 = no textures: uniform materials, as
    before patterns existed); with ``bump`` the RGB scene also gets the baked normal maps (as
    Cycles got bump nodes). Returns counts.
    """
    depsgraph = depsgraph or bpy.context.evaluated_depsgraph_get()
    mesh_dir = out_dir / "meshes"
    mesh_dir.mkdir(parents=True, exist_ok=True)
    textures = bake_textures(scene or bpy.context.scene, spec, out_dir, bake_px) if bake_px > 0 else {}
    sensor = sensor_xml(spec)
    shape_parts, rgb_shapes, n_tris = _shapes_xml(spec, objects, mesh_dir, depsgraph, textures)
    emitters = _nir_emitters_xml(spec)
    parts = [
        '<?xml version="1.0" encoding="utf-8"?>\n',
        f"<!-- dtof-studio: recipe {spec.recipe}, seed {spec.dataset_seed}, frame {spec.index}. "
        "World = Blender world (z up), metres. BSDF values are NIR reflectances; "
        "emitters are spectral NIR figures "
        "(W m^-2 nm^-1, W m^-2 sr^-1 nm^-1, W sr^-1 nm^-1). -->\n",
        '<scene version="3.0.0">\n',
        '  <default name="spp" value="16"/>\n',
        sensor,
        '  <integrator type="path"><integer name="max_depth" value="4"/></integrator>\n',
        *(_bsdf_xml(m, textures.get(m.material_id)) for m in spec.materials),
        *shape_parts,
        *emitters,
        "</scene>\n",
    ]
    (out_dir / "scene.xml").write_text("".join(parts), encoding="utf-8")
    rgb_tex = textures if bump else {k: {**v, "normal": None} for k, v in textures.items()}
    envmap = export_envmap(spec, out_dir)
    sky_map = None if envmap else bake_sky(spec, out_dir)  # an environment map replaces the sky
    rgb_xml = rgb_scene_xml(spec, rgb_shapes, sensor, rgb_tex, envmap, sky_map)
    (out_dir / "scene_rgb.xml").write_text(rgb_xml, encoding="utf-8")
    (out_dir / "materials.json").write_text(
        json.dumps(_materials_info(spec, textures), indent=1, sort_keys=True) + "\n", encoding="utf-8"
    )
    return {
        "triangles": n_tris,
        "nir_emitters": len(emitters),
        "shapes": len(spec.objects),
        "textured_materials": len(textures),
    }
