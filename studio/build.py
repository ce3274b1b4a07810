"""SceneSpec -> Blender objects, materials, lights, world and camera.

Geometry sizes are baked into the mesh data (object scale stays 1) so that bevel widths and
displacement amplitudes are in metres. Every object gets ``pass_index = instance_id``, every
material ``pass_index = material_id`` and two shader AOVs: ``albedo`` (colour, the RGB base
colour) and ``nir`` (value, the NIR reflectance), which the ground-truth pass writes per pixel.
Custom properties ``dtof_nir_reflectance`` etc. carry the same figures on the material.
"""

from __future__ import annotations

import math
import tempfile
from pathlib import Path

import bmesh
import bpy
import numpy as np

from frameio import read_exr
from scenes.materials import IMAGE_PATTERN
from scenes.spec import LightSpec, MaterialSpec, ObjectSpec, SceneSpec, WorldSpec
from studio import compat
from studio.console import silenced_stdout
from studio.imaging import render_camera
from studio.materials import (
    UV_MAP,
    Nodes,
    TreeProxy,
    finish_tree,
    image_normal,
    image_sockets,
    pattern_sockets,
    set_attr,
    write_socket,
)

AOV_ALBEDO = "albedo"
AOV_NIR = "nir"
PATTERN_SOCKETS = "dtof_pattern_sockets"
"""Material property: [node name, output identifier] of the pattern's colour, roughness, NIR, height."""
BUMP_NODE = "dtof_bump"
BUMP_DISTANCE_M = 0.002
"""Relief depth of a pattern's height 0..1 at bump strength 1, metres."""


class BuildError(RuntimeError):
    """The spec cannot be built (e.g. a mesh file is missing); the message names it."""


def reset_scene(scene) -> None:
    """Remove every object, mesh, material, light, camera, world, image and texture (fast reset
    between frames, keeping the scene's render settings)."""
    for coll in list(scene.collection.children):
        scene.collection.children.unlink(coll)
    ids = []
    # (bpy.data.<x> is a new wrapper at every access: compare the collections' names, not identity)
    keep = {"images": ("Render Result",)}
    for kind in (
        "objects",
        "meshes",
        "materials",
        "lights",
        "cameras",
        "worlds",
        "images",
        "textures",
        "collections",
        "node_groups",
    ):
        ids.extend(
            i
            for i in getattr(bpy.data, kind)
            if i.name not in keep.get(kind, ())
            and not (kind == "materials" and i.name.startswith(TEMPLATE_PREFIX))
            and not (kind == "meshes" and i.name.startswith(MODEL_PREFIX))
        )
    if ids:
        bpy.data.batch_remove(ids)


def build_scene(
    scene, spec: SceneSpec, base_dir: Path | None = None, bump: bool = False
) -> dict[str, bpy.types.Object]:
    """Create everything ``spec`` describes in ``scene``; returns object name -> object.

    ``bump``: give patterned materials their relief (a Bump node of strength ``MaterialSpec.bump``).
    Off by default: Cycles evaluates a bump's height graph three times per shading point, which
    roughly doubled the cost of the patterns in the beauty render."""
    materials = {m.material_id: _material(m, bump) for m in spec.materials}
    objects = {}
    shared: dict[tuple, bpy.types.Mesh] = {}
    for o in spec.objects:
        obj = _object(o, materials[o.material_id], base_dir, shared)
        scene.collection.objects.link(obj)
        objects[o.name] = obj
    for light in spec.lights:
        scene.collection.objects.link(_light(light))
    _world(scene, spec)
    _camera(scene, spec)
    return objects


# --------------------------------------------------------------------------- materials


TEMPLATE_PREFIX = "dtof_template_"
_TEMPLATES: dict[tuple[str, bool], list[str]] = {}
"""(pattern, has bump) -> node creation order of the template material ``dtof_template_<...>``."""


def _material(m: MaterialSpec, bump: bool = False):
    """The Blender material of ``m``; patterned ones are copied from a per-family template (see
    :class:`studio.materials.TreeProxy`) and their constants set by replaying the builder."""
    if m.pattern in ("none", IMAGE_PATTERN):  # image textures: no template (their nodes hold images)
        mat = bpy.data.materials.new(m.name)
        compat.enable_nodes(mat)
        _fill_material(mat, mat.node_tree, m, bump)
        finish_tree(mat.node_tree)
        return mat
    key = (m.pattern, bump and m.bump > 0)
    template = bpy.data.materials.get(TEMPLATE_PREFIX + "_".join(map(str, key)))
    if template is None or key not in _TEMPLATES:
        mat = bpy.data.materials.new(m.name)
        compat.enable_nodes(mat)
        proxy = TreeProxy(mat.node_tree)
        _fill_material(mat, proxy, m, bump)
        finish_tree(mat.node_tree)
        template = mat.copy()
        template.name = TEMPLATE_PREFIX + "_".join(map(str, key))
        template.use_fake_user = True
        _TEMPLATES[key] = proxy.names
        return mat
    mat = template.copy()
    mat.name = m.name
    mat.use_fake_user = False
    _fill_material(mat, TreeProxy(mat.node_tree, _TEMPLATES[key]), m, bump)
    finish_tree(mat.node_tree)
    return mat


def _fill_material(mat, nt, m: MaterialSpec, bump: bool) -> None:
    mat.pass_index = m.material_id
    bsdf = next(n for n in nt.nodes if n.type == "BSDF_PRINCIPLED")
    surface = bsdf
    color = (*m.base_color, 1.0)
    _principled(bsdf, color, m)
    aov_c = nt.nodes.new("ShaderNodeOutputAOV")
    set_attr(aov_c, "aov_name", AOV_ALBEDO)
    write_socket(aov_c.inputs["Color"], color)
    aov_v = nt.nodes.new("ShaderNodeOutputAOV")
    set_attr(aov_v, "aov_name", AOV_NIR)
    write_socket(aov_v.inputs["Value"], m.nir_reflectance)
    if m.pattern != "none":
        uv = nt.nodes.new("ShaderNodeUVMap")
        uv.uv_map = UV_MAP
        image = m.pattern == IMAGE_PATTERN
        col, rough, nir, height = (image_sockets if image else pattern_sockets)(nt, uv.outputs["UV"], m)
        for sock, target in (
            (col, compat.principled_input(bsdf, "Base Color")),
            (rough, compat.principled_input(bsdf, "Roughness")),
            (col, aov_c.inputs["Color"]),
            (nir, aov_v.inputs["Value"]),
        ):
            nt.links.new(sock, target)
        if not image:  # an image lookup is cheap: every ray sees the texture
            surface = _diffuse_rays_plain(nt, bsdf, m)
        # where studio/bake.py finds the pattern's outputs in a copy of this material
        mat[PATTERN_SOCKETS] = [[s.node.name, s.identifier] for s in (col, rough, nir, height)]
        if bump and m.bump > 0 and image and m.texture_normal:
            nt.links.new(image_normal(nt, uv.outputs["UV"], m), compat.principled_input(bsdf, "Normal"))
        elif bump and m.bump > 0:
            node = nt.nodes.new("ShaderNodeBump")
            node.name = BUMP_NODE
            node.inputs["Strength"].default_value = m.bump
            node.inputs["Distance"].default_value = BUMP_DISTANCE_M
            nt.links.new(height, node.inputs["Height"])
            nt.links.new(node.outputs["Normal"], compat.principled_input(bsdf, "Normal"))
    if m.transmission >= 0.5:
        surface = _shadow_transparent(nt, surface, m)
    if surface is not bsdf:
        out = next(node for node in nt.nodes if node.type == "OUTPUT_MATERIAL")
        nt.links.new(surface.outputs[0], out.inputs["Surface"])
    mat.diffuse_color = color
    for key in ("nir_reflectance", "roughness", "metallic", "transmission", "ior"):
        mat[f"dtof_{key}"] = float(getattr(m, key))
    mat["dtof_kind"] = m.kind


def _principled(bsdf, color: tuple, m: MaterialSpec) -> None:
    """Colour (RGBA), roughness, metallic, transmission and IOR of a Principled BSDF node; values
    already there (a replayed template's) are not written again (:func:`studio.materials.write_socket`)."""
    for name, value in (
        ("Base Color", color),
        ("Roughness", m.roughness),
        ("Metallic", m.metallic),
        ("Transmission Weight", m.transmission),
        ("IOR", m.ior),
    ):
        write_socket(compat.principled_input(bsdf, name), value)


MEAN_MASK = 0.25
"""Share of the secondary surface assumed for a pattern's mean colour (diffuse bounces)."""


def _diffuse_rays_plain(nt, textured, m: MaterialSpec):
    """Camera rays, the first glossy bounce (mirrors, reflections) and rays through up to two
    transmissive surfaces (a window pane) see the textured BSDF; all other bounces see a uniform
    Principled BSDF of the pattern's mean colour. Cycles skips the unused branch of a Mix Shader
    whose factor is 0 or 1, so indirect light (most of the samples indoors: every diffuse or
    glossy bounce after the first) does not pay for the pattern's noise evaluations, whose effect
    on inter-reflection is invisible. (Letting every glossy ray see the texture cost ~2x per frame
    in rooms: principled surfaces send a share of all their bounces through the specular lobe.)"""
    plain = nt.nodes.new("ShaderNodeBsdfPrincipled")
    mean = tuple(b + (s - b) * MEAN_MASK for b, s in zip(m.base_color, m.secondary_color))
    _principled(plain, (*mean, 1.0), m)
    path = nt.nodes.new("ShaderNodeLightPath")
    n = Nodes(nt)
    depth = path.outputs["Ray Depth"]
    mirror = n.mul(path.outputs["Is Glossy Ray"], n.math("LESS_THAN", depth, 1.5))
    glass = n.mul(path.outputs["Is Transmission Ray"], n.math("LESS_THAN", depth, 2.5))
    direct = n.math("MAXIMUM", path.outputs["Is Camera Ray"], n.math("MAXIMUM", mirror, glass))
    mix = nt.nodes.new("ShaderNodeMixShader")
    nt.links.new(direct, mix.inputs[0])
    nt.links.new(plain.outputs[0], mix.inputs[1])
    nt.links.new(textured.outputs[0], mix.inputs[2])
    return mix


GLASS_SHADOW_TRANSMITTANCE = 0.92
"""Share of light a transmissive surface (a window pane, a glass) passes to a shadow ray: clear
float glass at normal incidence reflects about 4 % at each face (Fresnel at n = 1.5)."""


def _shadow_transparent(nt, surface, m: MaterialSpec):
    """``surface`` for every ray but shadow rays, which pass through as through a clear filter of
    the base colour times :data:`GLASS_SHADOW_TRANSMITTANCE`. With refractive caustics off (as the
    studio renders, studio/passes.py) Cycles blocks the light sampled through glass, so no sun
    or sky reached a room through its windows: the sun patches and window shadows of real rooms
    were missing, and daylight came in only through an open side."""
    path = nt.nodes.new("ShaderNodeLightPath")
    clear = nt.nodes.new("ShaderNodeBsdfTransparent")
    write_socket(clear.inputs["Color"], (*(c * GLASS_SHADOW_TRANSMITTANCE for c in m.base_color), 1.0))
    mix = nt.nodes.new("ShaderNodeMixShader")
    nt.links.new(path.outputs["Is Shadow Ray"], mix.inputs[0])
    nt.links.new(surface.outputs[0], mix.inputs[1])
    nt.links.new(clear.outputs[0], mix.inputs[2])
    return mix


# --------------------------------------------------------------------------- geometry


def _segments(o: ObjectSpec) -> int:
    r = 0.5 * max(o.size_m[0], o.size_m[1])
    return 12 if r < 0.02 else 24 if r < 0.15 else 40


def _canonical_order(bm) -> None:
    """Renumber the vertices of ``bm`` by position and its faces by their vertex indices.

    ``bmesh.ops.create_uvsphere`` (Blender 5.0) returns the same vertices and faces in an order that
    changes from one process to the next, so the triangles of every sphere (heads, casters, pots)
    were written in another order each time the same frame was exported. Sorting makes the order a
    function of the geometry alone; each face keeps its own loop order (its winding and its first
    corner), which the sort does not touch."""

    def renumber(seq, key) -> None:
        seq.index_update()
        rank = {e.index: r for r, e in enumerate(sorted(seq, key=key))}
        seq.sort(key=lambda e: rank[e.index])
        seq.index_update()

    renumber(bm.verts, lambda v: tuple(v.co))
    renumber(bm.faces, lambda f: sorted(v.index for v in f.verts))


def _bm_for(o: ObjectSpec, base_dir: Path | None):
    bm = bmesh.new()
    smooth = False
    sx, sy, sz = o.size_m
    if o.shape == "box":
        bmesh.ops.create_cube(bm, size=1.0)
    elif o.shape in ("cylinder", "cone"):
        bmesh.ops.create_cone(
            bm,
            cap_ends=True,
            cap_tris=False,
            segments=_segments(o),
            radius1=0.5,
            radius2=0.5 if o.shape == "cylinder" else 0.0,
            depth=1.0,
        )
        smooth = "sides"
    elif o.shape == "sphere":
        bmesh.ops.create_uvsphere(bm, u_segments=32, v_segments=16, radius=0.5)
        _canonical_order(bm)
        smooth = True
    elif o.shape == "blob":
        bmesh.ops.create_icosphere(bm, subdivisions=3, radius=0.5)
        smooth = True
    elif o.shape == "plane":
        bmesh.ops.create_grid(bm, x_segments=1, y_segments=1, size=0.5)
        sz = 1.0
    elif o.shape == "torus":
        _torus(bm, sx, sz)
        sx = sy = sz = 1.0
        smooth = True
    elif o.shape == "mesh":
        _import_mesh(bm, o, base_dir)
        smooth = True
    else:
        raise BuildError(f"{o.name}: unknown shape {o.shape!r}")
    bmesh.ops.scale(bm, vec=(sx, sy, sz), verts=bm.verts)
    if o.displacement_m > 0:
        if o.shape not in ("blob", "sphere", "torus", "mesh"):
            bmesh.ops.subdivide_edges(bm, edges=bm.edges[:], cuts=6, use_grid_fill=True)
        _displace(bm, o)
    return bm, smooth


def box_uv(mesh, offset_m=(0.0, 0.0)) -> None:
    """Write the ``dtof_uv`` layer of ``mesh``: each face's corners projected onto the local plane
    across its dominant normal axis (x -> (y, z), y -> (x, z), z -> (x, y)), metres, plus ``offset_m``."""
    n_poly, n_loop = len(mesh.polygons), len(mesh.loops)
    if n_poly == 0:
        return
    normals = np.empty(n_poly * 3, dtype=np.float32)
    mesh.polygons.foreach_get("normal", normals)
    totals = np.empty(n_poly, dtype=np.int32)
    mesh.polygons.foreach_get("loop_total", totals)
    verts = np.empty(n_loop, dtype=np.int32)
    mesh.loops.foreach_get("vertex_index", verts)
    co = np.empty(len(mesh.vertices) * 3, dtype=np.float32)
    mesh.vertices.foreach_get("co", co)
    axis = np.argmax(np.abs(normals.reshape(-1, 3)), axis=1)  # dominant normal axis per face
    axis = np.repeat(axis, totals)
    pts = co.reshape(-1, 3)[verts]
    first = np.where(axis == 0, 1, 0)
    second = np.where(axis == 2, 1, 2)
    rows = np.arange(n_loop)
    uv = np.stack([pts[rows, first] + offset_m[0], pts[rows, second] + offset_m[1]], axis=1)
    layer = mesh.uv_layers.get(UV_MAP) or mesh.uv_layers.new(name=UV_MAP)
    layer.data.foreach_set("uv", uv.astype(np.float32).ravel())


def _torus(bm, diameter: float, thickness: float, n_major: int = 40, n_minor: int = 16):
    r = thickness / 2
    R = max(diameter / 2 - r, r * 1.05)
    u = np.linspace(0, 2 * np.pi, n_major, endpoint=False)[:, None]
    v = np.linspace(0, 2 * np.pi, n_minor, endpoint=False)[None, :]
    x, y, z = (R + r * np.cos(v)) * np.cos(u), (R + r * np.cos(v)) * np.sin(u), r * np.sin(v) + 0 * u
    verts = [bm.verts.new(p) for p in np.stack([x, y, z], -1).reshape(-1, 3).tolist()]
    for i in range(n_major):
        for j in range(n_minor):
            a, b = i * n_minor + j, ((i + 1) % n_major) * n_minor + j
            c, d = ((i + 1) % n_major) * n_minor + (j + 1) % n_minor, i * n_minor + (j + 1) % n_minor
            bm.faces.new((verts[a], verts[b], verts[c], verts[d]))


def _displace(bm, o: ObjectSpec):
    """Displace vertices along their normals by a seeded sum of 8 plane waves, amplitude metres."""
    rng = np.random.default_rng(o.displacement_seed)
    bm.normal_update()
    co = np.array([v.co[:] for v in bm.verts])
    nrm = np.array([v.normal[:] for v in bm.verts])
    scale = max(max(o.size_m), 1e-6)
    k = rng.normal(size=(8, 3)) * (2 * np.pi * rng.uniform(1.0, 3.0, size=(8, 1)) / scale)
    phase = rng.uniform(0, 2 * np.pi, size=8)
    amp = rng.uniform(0.5, 1.0, size=8)
    d = (amp * np.sin(co @ k.T + phase)).sum(axis=1) / amp.sum()
    new = co + nrm * (o.displacement_m * d)[:, None]
    for v, p in zip(bm.verts, new.tolist()):
        v.co = p


def import_objects(path: Path) -> list:
    """Import a model file (OBJ, PLY, glTF/GLB, FBX, .blend) into ``bpy.data``; returns the new
    objects (the caller removes them). Raises :class:`BuildError` naming the file when Blender
    cannot read it."""
    before = set(bpy.data.objects)
    suffix = path.suffix.lower()
    try:
        if suffix == ".obj":
            bpy.ops.wm.obj_import(filepath=str(path))
        elif suffix == ".ply":
            bpy.ops.wm.ply_import(filepath=str(path))
        elif suffix in (".glb", ".gltf"):
            bpy.ops.import_scene.gltf(filepath=str(path))
        elif suffix == ".fbx":
            bpy.ops.import_scene.fbx(filepath=str(path))
        elif suffix == ".blend":
            with bpy.data.libraries.load(str(path), link=False) as (src, dst):
                dst.objects = list(src.objects)
            for ob in dst.objects:  # linked, so that Blender evaluates matrix_world (parents, scale)
                if ob is not None:
                    bpy.context.scene.collection.objects.link(ob)
            bpy.context.view_layer.update()
        else:
            raise BuildError(f"{path}: unsupported model format {suffix!r}")
    except (RuntimeError, OSError, ValueError) as exc:  # the importers' "Error: ..." reports
        new = [ob for ob in bpy.data.objects if ob not in before]
        if new:
            bpy.data.batch_remove(new)
        raise BuildError(f"{path}: Blender cannot import this model ({str(exc).strip()[:200]})") from None
    return [ob for ob in bpy.data.objects if ob not in before]


MODEL_PREFIX = "dtof_model_"
"""Name prefix of the cached model meshes (kept across frames by :func:`reset_scene`)."""
_MODELS: dict[tuple[str, int, int], str] = {}
"""(path, size, mtime) of a model file -> its joined world-space mesh in ``bpy.data.meshes``."""
MODEL_CACHE_MAX = 64


def model_mesh(path: Path):
    """The model file's meshes joined into one Blender mesh in file (world) coordinates, material
    indices 0, imported once per process (an LRU of :data:`MODEL_CACHE_MAX` files). Raises
    :class:`BuildError` naming the file for a file Blender cannot import, without mesh, or of
    zero size (all vertices at one point)."""
    st = path.stat()
    key = (str(path), st.st_size, st.st_mtime_ns)
    mesh = bpy.data.meshes.get(_MODELS.get(key, ""))
    if mesh is not None:
        _MODELS[key] = _MODELS.pop(key)  # most recently used last
        return mesh
    new = import_objects(path)
    joined = bmesh.new()
    try:
        for ob in new:
            if ob.type == "MESH" and len(ob.data.vertices):
                tmp = bmesh.new()
                tmp.from_mesh(ob.data)
                tmp.transform(ob.matrix_world)
                m = bpy.data.meshes.new("tmp_import")
                tmp.to_mesh(m)
                tmp.free()
                joined.from_mesh(m)
                bpy.data.meshes.remove(m)
        for f in joined.faces:
            f.material_index = 0
        co = np.array([v.co[:] for v in joined.verts]).reshape(-1, 3)
        if len(co) == 0:
            raise BuildError(f"{path}: the model contains no mesh")
        if float((co.max(axis=0) - co.min(axis=0)).max()) <= 1e-9:
            raise BuildError(f"{path}: the model has zero size (all vertices at one point)")
        mesh = bpy.data.meshes.new(f"{MODEL_PREFIX}{len(_MODELS)}_{path.stem}"[:60])
        joined.to_mesh(mesh)
        mesh.use_fake_user = True
    finally:
        joined.free()
        if new:
            bpy.data.batch_remove(new)
    _MODELS[key] = mesh.name
    while len(_MODELS) > MODEL_CACHE_MAX:
        old = bpy.data.meshes.get(_MODELS.pop(next(iter(_MODELS))))
        if old is not None:
            bpy.data.meshes.remove(old)
    return mesh


def model_vertices(path: Path, bm=None) -> np.ndarray:
    """World-space vertices (N, 3) of a model file (:func:`model_mesh`), appended to ``bm`` when given."""
    mesh = model_mesh(path)
    if bm is not None:
        bm.from_mesh(mesh)
    co = np.empty(len(mesh.vertices) * 3, dtype=np.float64)
    mesh.vertices.foreach_get("co", co)
    return co.reshape(-1, 3)


def _import_mesh(bm, o: ObjectSpec, base_dir: Path | None):
    path = Path(o.mesh_path)
    if not path.is_absolute() and base_dir is not None:
        path = base_dir / path
    if not path.is_file():
        raise BuildError(f"{o.name}: mesh file not found: {path}")
    model_vertices(path, bm)
    co = np.array([v.co[:] for v in bm.verts])
    lo, hi = co.min(axis=0), co.max(axis=0)
    if o.mesh_fit == "uniform":
        # One scale s (the largest that fits size_m), centred in x, y, bottom on the box's bottom:
        # the caller multiplies by size_m, so divide each axis by it here.
        ext = hi - lo
        s = min(sz / e for sz, e in zip(o.size_m, ext) if e > 1e-9)
        size = np.asarray(o.size_m, dtype=np.float64)
        centre = np.array([(lo[0] + hi[0]) / 2, (lo[1] + hi[1]) / 2, lo[2]])
        unit = (co - centre) * s / size - np.array([0.0, 0.0, 0.5])
    else:  # stretch into a unit box centred at the origin; the caller scales it to size_m
        unit = (co - (lo + hi) / 2) / np.maximum(hi - lo, 1e-9)
    for v, p in zip(bm.verts, unit.tolist()):
        v.co = p


def _mesh_key(o: ObjectSpec) -> tuple | None:
    """What an analytic part's mesh depends on (shape, size, texture placement, material), or None
    for parts whose mesh is their own (displaced, or a model file)."""
    if o.shape == "mesh" or o.displacement_m > 0:
        return None
    return (o.shape, o.size_m, o.uv_offset_m, o.material_id)


def _object(o: ObjectSpec, material, base_dir: Path | None, shared: dict):
    """The Blender object of ``o``. Parts with the same :func:`_mesh_key` (a facade's window
    panes, jambs and heads, its balconies) share one mesh through ``shared`` (key -> mesh, one
    dict per scene): built once, and instanced by Cycles; their modifiers (bevel, subdivision)
    stay per object."""
    key = _mesh_key(o)
    mesh = shared.get(key) if key is not None else None
    if mesh is None:
        bm, smooth = _bm_for(o, base_dir)
        mesh = bpy.data.meshes.new(o.name)
        bm.to_mesh(mesh)
        bm.free()
        box_uv(mesh, o.uv_offset_m)
        if smooth == "sides":
            compat.shade_smooth(mesh, [len(p.vertices) == 4 for p in mesh.polygons])
        elif smooth:
            compat.shade_smooth(mesh)
        mesh.materials.append(material)
        if key is not None:
            shared[key] = mesh
    obj = bpy.data.objects.new(o.name, mesh)
    obj.location = o.location_m
    obj.rotation_mode = "XYZ"
    obj.rotation_euler = tuple(math.radians(a) for a in o.rotation_deg)
    obj.pass_index = o.instance_id
    obj["dtof_instance_id"] = o.instance_id
    obj["dtof_group"] = o.group
    obj["dtof_role"] = o.role
    if o.bevel_m > 0:
        mod = obj.modifiers.new("bevel", "BEVEL")
        mod.width = o.bevel_m
        mod.segments = 3
        mod.limit_method = "ANGLE"
    if o.subdivision > 0:
        mod = obj.modifiers.new("subdivision", "SUBSURF")
        mod.levels = mod.render_levels = o.subdivision
        # Limit-surface accuracy 1 instead of Blender's 3: vertices move by < 2e-7 m on a 1 m
        # displaced icosphere at level 1, and each evaluation (the render's, the ground truth's
        # and the export's depsgraph each do one) takes 9 instead of 49 ms per object.
        mod.quality = 1
    return obj


# --------------------------------------------------------------------------- lights, world, camera


def _light(spec: LightSpec):
    kind = {"sun": "SUN", "point": "POINT", "area": "AREA"}[spec.kind]
    light = bpy.data.lights.new(spec.name, kind)
    light.energy = spec.strength
    light.color = spec.color
    if spec.kind == "sun":
        light.angle = math.radians(spec.size_m)
    elif spec.kind == "point":
        light.shadow_soft_size = spec.size_m
    else:
        light.shape = "SQUARE"
        light.size = spec.size_m
    compat.physical_light(light)
    light["dtof_nir_strength"] = spec.nir_strength
    obj = bpy.data.objects.new(spec.name, light)
    obj.location = spec.location_m
    obj.rotation_mode = "XYZ"
    obj.rotation_euler = tuple(math.radians(a) for a in spec.rotation_deg)
    return obj


def _world(scene, spec: SceneSpec):
    if spec.world.hdri_path:
        return _world_hdri(scene, spec)
    world = bpy.data.worlds.new("world")
    compat.enable_nodes(world)
    bg = next(n for n in world.node_tree.nodes if n.type == "BACKGROUND")
    bg.inputs["Color"].default_value = (*spec.world.sky_color, 1.0)
    bg.inputs["Strength"].default_value = spec.world.sky_strength
    if spec.world.sky_model == "multiple_scattering":
        _physical_sky(world, spec.world)
    world["dtof_nir_sky_radiance"] = spec.world.nir_sky_radiance
    world["dtof_sky_model"] = spec.world.sky_model
    scene.world = world


def _world_hdri(scene, spec: SceneSpec):
    """World lit by the environment map ``spec.world.hdri_path`` (``[assets] hdris``): Environment
    Texture (equirectangular) looked up with the view direction rotated by ``hdri_rotation_deg``
    about +z (Mapping node, type Vector), Background strength ``hdri_strength``."""
    w = spec.world
    world = bpy.data.worlds.new("world")
    compat.enable_nodes(world)
    nt = world.node_tree
    bg = next(n for n in nt.nodes if n.type == "BACKGROUND")
    env = nt.nodes.new("ShaderNodeTexEnvironment")
    env.image = bpy.data.images.load(w.hdri_path, check_existing=True)
    if env.image.size[0] == 0:
        raise BuildError(f"{w.hdri_path}: Blender cannot read this environment map")
    env.projection = "EQUIRECTANGULAR"
    coord = nt.nodes.new("ShaderNodeTexCoord")
    mapping = nt.nodes.new("ShaderNodeMapping")
    mapping.vector_type = "VECTOR"
    mapping.inputs["Rotation"].default_value = (0.0, 0.0, math.radians(w.hdri_rotation_deg))
    nt.links.new(coord.outputs["Generated"], mapping.inputs["Vector"])
    nt.links.new(mapping.outputs["Vector"], env.inputs["Vector"])
    nt.links.new(env.outputs["Color"], bg.inputs["Color"])
    bg.inputs["Strength"].default_value = w.hdri_strength
    world["dtof_nir_sky_radiance"] = w.nir_sky_radiance
    scene.world = world


def _physical_sky(world, w: WorldSpec) -> None:
    """The physical sky as the background: Blender's Multiple Scattering Sky Texture rendered
    once into an equirectangular image (:func:`sky_radiance`), which an Environment Texture
    shows. Cycles then evaluates the sky model once per frame (its atmosphere tables cost ~1 s on
    2 cores each time a render syncs a Sky Texture), and the Mitsuba export uses the same image."""
    sky = sky_radiance(w)
    h, wpx = sky.shape[:2]
    img = bpy.data.images.new("dtof_sky", wpx, h, alpha=False, float_buffer=True)
    img.colorspace_settings.name = "Non-Color"  # linear radiance, no transform
    rgba = np.concatenate([sky, np.ones((h, wpx, 1), np.float32)], axis=2)[::-1]  # Blender: bottom row first
    img.pixels.foreach_set(np.ascontiguousarray(rgba).ravel())
    nt = world.node_tree
    env = nt.nodes.new("ShaderNodeTexEnvironment")
    env.image = img
    env.interpolation = "Linear"
    bg = next(n for n in nt.nodes if n.type == "BACKGROUND")
    nt.links.new(env.outputs["Color"], bg.inputs["Color"])
    bg.inputs["Strength"].default_value = 1.0  # sky_strength is in the image
    # The sky without its sun disc (the sun is a lamp) is smooth, so the BSDF's own samples find
    # it well: no importance map and no next-event estimation for the world. Measured on a
    # 640x480 street frame at 16 spp: 22 % less beauty render time than a 256 px importance map
    # (10.6 vs 13.5 s), 0.2 dB lower PSNR against a 1024-spp reference (46.9 vs 47.1 dB).
    world.cycles.sampling_method = "NONE"


SKY_PX = 256
"""Width of the baked physical sky, pixels (equirectangular, height = width / 2: 1.4 deg/pixel)."""
_SKY_CACHE: dict[str, np.ndarray] = {}
GROUND_FACTOR = 0.35
"""Radiance of the sky image below the horizon relative to the horizon just above it."""


def sky_radiance(w: WorldSpec, px: int = SKY_PX) -> np.ndarray:
    """(px/2, px, 3) float32 linear radiance (Blender units, ``sky_strength`` included) of the
    physical sky of ``w``: Blender's Multiple Scattering Sky Texture (sun at the spec's elevation
    and azimuth; its ``sun_rotation`` is measured from +y towards -x, so it is 90 deg minus the
    azimuth from +x), sea level, air and ozone density 1, the spec's aerosol density, without its
    own sun disc (the sun light is the sun). Rendered by a Cycles equirectangular panorama (16
    spp, box filter) in a scratch scene; first row = zenith; below the horizon (where the model
    is black) the horizon row times ``GROUND_FACTOR``; texel (u, v) looks along
    ``SKY_TO_WORLD @ (sin 2pi u sin pi v, cos pi v, -cos 2pi u sin pi v)`` (Mitsuba's envmap
    convention, ``studio/mitsuba/scene_rgb.py``; checked with a world that emits its own view
    direction, error 1e-4). Cached in this process by the sky's parameters (16 entries)."""
    key = repr((w.sun_elevation_deg, w.sun_azimuth_deg, w.aerosol_density, w.sky_strength, px))
    if key not in _SKY_CACHE:
        if len(_SKY_CACHE) >= 16:
            _SKY_CACHE.pop(next(iter(_SKY_CACHE)))
        scratch = bpy.data.worlds.new("dtof_sky_model")
        try:
            nt = scratch.node_tree
            sky = nt.nodes.new("ShaderNodeTexSky")
            sky.sky_type = "MULTIPLE_SCATTERING"
            sky.sun_disc = False
            sky.sun_elevation = math.radians(w.sun_elevation_deg)
            sky.sun_rotation = math.radians(90.0 - w.sun_azimuth_deg)
            sky.altitude = 0.0
            sky.air_density, sky.aerosol_density, sky.ozone_density = 1.0, w.aerosol_density, 1.0
            bg = next(n for n in nt.nodes if n.type == "BACKGROUND")
            nt.links.new(sky.outputs["Color"], bg.inputs["Color"])
            bg.inputs["Strength"].default_value = w.sky_strength
            scratch.cycles.sampling_method = "NONE"  # camera rays only: no importance map needed
            sky = _render_panorama(scratch, px)
            # Below the horizon the model is black; the distant ground there is given the
            # colour of the horizon above it, darker (a stand-in, not a ground model).
            sky[px // 4 :] = sky[px // 4 - 1] * GROUND_FACTOR
            _SKY_CACHE[key] = sky
        finally:
            bpy.data.worlds.remove(scratch)
    return _SKY_CACHE[key]


def _render_panorama(world, px: int) -> np.ndarray:
    """(px/2, px, 3) float32 radiance of ``world`` seen by an equirectangular Cycles panorama at
    rotation (90, 0, -90) deg, no objects, first row = zenith."""
    tmp = bpy.data.scenes.new("dtof_sky_bake")
    cam = bpy.data.cameras.new("dtof_sky_bake")
    obj = bpy.data.objects.new("dtof_sky_bake", cam)
    with tempfile.TemporaryDirectory(prefix="dtof_sky_") as folder:
        path = Path(folder) / "sky.exr"
        try:
            tmp.world = world
            tmp.render.engine = "CYCLES"
            tmp.cycles.samples = 16
            tmp.cycles.use_denoising = tmp.cycles.use_adaptive_sampling = False
            tmp.cycles.pixel_filter_type = "BOX"
            tmp.render.resolution_x, tmp.render.resolution_y = px, px // 2
            tmp.render.resolution_percentage = 100
            tmp.view_settings.view_transform = "Standard"
            tmp.render.image_settings.file_format = "OPEN_EXR"
            tmp.render.image_settings.color_depth = "32"
            cam.type, cam.panorama_type = "PANO", "EQUIRECTANGULAR"
            tmp.collection.objects.link(obj)
            obj.rotation_euler = (math.pi / 2, 0.0, -math.pi / 2)
            tmp.camera = obj
            tmp.render.filepath = str(path)
            # the operator updates the context's view layer before and after it runs: give it
            # the scratch scene's, or it evaluates the whole frame's scene twice for nothing
            with silenced_stdout(), bpy.context.temp_override(scene=tmp, view_layer=tmp.view_layers[0]):
                bpy.ops.render.render(write_still=True, scene=tmp.name)
            sky = read_exr(path)
        finally:
            bpy.data.objects.remove(obj)
            bpy.data.cameras.remove(cam)
            bpy.data.scenes.remove(tmp)
    return np.ascontiguousarray(np.clip(np.nan_to_num(sky[..., :3]), 0.0, None), dtype=np.float32)


def blender_matrix_world(world_from_camera) -> list[list[float]]:
    """Blender camera matrix_world from an OpenCV world_from_camera (negate the y and z columns)."""
    M = np.array(world_from_camera, dtype=np.float64)
    M[:3, 1] *= -1.0
    M[:3, 2] *= -1.0
    return M.tolist()


def _camera(scene, spec: SceneSpec):
    """The render camera: the frame's pinhole, or with lens distortion the wider pinhole image of
    ``studio.imaging.render_geometry`` (same focal length, margins on every side)."""
    c = render_camera(spec.camera)
    cam = bpy.data.cameras.new("camera")
    cam.type = "PERSP"
    cam.sensor_fit = "HORIZONTAL"
    cam.sensor_width = 36.0
    cam.lens = 36.0 / (2.0 * math.tan(math.radians(c.hfov_deg) / 2.0))
    cam.shift_x = cam.shift_y = 0.0
    cam.clip_start, cam.clip_end = c.clip_start_m, c.clip_end_m
    obj = bpy.data.objects.new("camera", cam)
    scene.collection.objects.link(obj)
    from mathutils import Matrix

    obj.matrix_world = Matrix(blender_matrix_world(c.world_from_camera))
    scene.camera = obj
    scene.render.resolution_x, scene.render.resolution_y = c.width, c.height
    scene.render.resolution_percentage = 100
    scene.render.pixel_aspect_x = scene.render.pixel_aspect_y = 1.0
    return obj
