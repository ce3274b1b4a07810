"""A frame's scene rebuilt in a layout that the other frames of a dataset share, so that Dr.Jit
compiles a sensor's kernels once per dataset instead of once per frame (issue 30).

Dr.Jit keys its kernel cache by the generated code, and that code depends on more than the scene's
kinds of material. Every virtual call (BSDF, shape, emitter) reads a table with one entry per
*live registry instance* of its domain (a Dr.Jit registry id is the lowest free number when the
object is created), so the size of each table, and the offset of every table after it, follows
the highest id alive when the kernel is traced; and each BSDF instance is a callable of its own
unless another has identical code. Measured on 640x480 street frames (``dr.kernel_history()``):
two frames with the same kinds of material still compiled 1.3-1.8 s of kernels each, because the
scene loader had numbered the merged meshes after the ~1300 PLY parts it read (ids 1300-1460) and
each frame had its own number of BSDFs. What makes the frames alike:

* **BSDF slots.** A process-wide pool holds BSDF objects by *signature* (plugin, configuration and
  parameter shapes, :func:`_signature`); a frame's k-th BSDF of a signature takes the pool's k-th
  slot, whose parameters are overwritten with the frame's (``mi.traverse``), and the frame's own
  BSDF objects are released. The pool only grows (by the frame's own objects) when a frame needs
  more slots of a signature than any frame before it, so after the first frames of a dataset its
  BSDF table no longer changes. A load therefore changes the shapes of the load before it:
  :func:`check_current` refuses to render those.
* **Meshes renumbered.** The merged meshes are copied once the loaded scene is released, so they
  take the lowest free ids.
* **Pads.** Point meshes fill the shape ids and dark lamps the emitter ids up to the most any
  frame of the process has needed (rounded up to :data:`SHAPE_BUCKET` and :data:`EMITTER_BUCKET`),
  so that frames with 43 and 47 meshes, or one lamp and three, trace the same tables (the laser
  aperture, made after them, always takes the id after the pads). The pool grows in steps of
  :data:`SLOT_STEP` (spare slots are loaded from the frame's own BSDF element), so that a frame
  with a few more BSDFs of a kind than the first ones seldom changes the table.
* **Helper meshes** in every scene (:func:`helper_meshes`): one of each kind of mesh, whose
  callables are only traced when a scene holds one, and a fixed bounding box, which the sun and
  sky bake into their code.

What still differs is the number of emitters in a scene, a literal of the ambient kernel (its
uniform choice of emitter): frames with as many lamps share it. (The laser's own axes reach the
kernels as an array for the same reason: ``sensors.mitsuba.laser``.)

The rebuilt scene is the loaded one: the same vertices, faces, normals, texture coordinates and
BSDF parameters in the same order (the transient and ambient renders are equal to the loaded
scene's; ``tests/sensors/mitsuba/test_sensors_mitsuba_kernel_reuse.py``). What cannot be
reproduced exactly is left as loaded: a BSDF whose export element is not self-contained (a
``<ref>`` to a shared texture, no element for its id) or whose rebuilt description differs from
the original's keeps its own object, and a scene with a shape that is not a plain mesh (an
emitter, a medium boundary, mesh attributes, an analytic shape) is returned unchanged. Those
frames render correctly and simply compile their own kernels.
"""

from __future__ import annotations

import re
import xml.etree.ElementTree as ET

import drjit as dr
import mitsuba as mi

SHAPE_BUCKET = 128
"""Shape ids are padded up to the most a frame has needed, rounded up to a multiple of this many
meshes (a frame's merged meshes: one per material, 40-120 in the studio's recipes)."""

EMITTER_BUCKET = 16
"""The same for emitter ids (a frame's sun, sky and lamps)."""

SLOT_STEP = 8
"""A signature's pool of BSDF slots grows to a multiple of this many."""

MAX_SLOTS = 4096
"""At most this many BSDF slots are kept per process; beyond it frames keep their own BSDFs."""

# values the slots take over from a frame (numbers, colours, texture files, transforms); every
# other attribute (strings such as wrap_mode and distribution, booleans, integers, the nesting of
# textures and BSDFs) is part of the generated code and so of the signature
_VALUE_TAGS = {
    "float",
    "rgb",
    "spectrum",
    "vector",
    "point",
    "matrix",
    "translate",
    "rotate",
    "scale",
    "lookat",
}

_NUMBER = re.compile(r"[-+]?\d+(\.\d*)?([eE][-+]?\d+)?")

_slots: dict[tuple, list] = {}
_generation = [0]  # counts the layouts made: the shapes of an older one may hold refilled slots
_pads: list = []  # this frame's pad meshes and emitters
_objects: dict = {}  # variant -> the objects every frame shares (_persistent)
_high_water: dict = {}  # (variant, "shapes" | "emitters") -> the ids padded up to so far

BOUNDS_M = 1000.0
"""Half side of the box an ambient scene is given, metres. The sun and sky emitters bake the
scene's bounding sphere into their code (the length of their shadow rays), so a scene fitted to
its own geometry compiles its own ambient kernels; a fixed box only lengthens those rays, which
cross the same geometry."""


def _element_signature(element: ET.Element) -> str | None:
    """The export element of a BSDF with its values blanked; None when it is not self-contained
    (it refers to an object defined elsewhere, whose configuration the text does not show)."""
    e = ET.fromstring(ET.tostring(element))
    for node in e.iter():
        if node.tag == "ref":
            return None
        node.attrib.pop("id", None)
        if node.tag in _VALUE_TAGS or (node.tag == "string" and node.get("name") == "filename"):
            for key in ("value", "x", "y", "z", "angle"):
                node.attrib.pop(key, None)
    return ET.tostring(e, encoding="unicode")


def _described(obj) -> str:
    """``str(obj)`` without file names: what a slot must print once it holds a frame's values."""
    return re.sub(r'name = "[^"]*"', "", str(obj))


def _signature(bsdf, element: ET.Element | None) -> tuple | None:
    if element is None:
        return None
    text = _element_signature(element)
    if text is None:
        return None
    params = mi.traverse(bsdf)
    shapes = tuple(
        (k, tuple(dr.shape(params[k]) or ()), type(params[k]).__name__) for k in sorted(params.keys())
    )
    return (mi.variant(), type(bsdf).__name__, _NUMBER.sub("#", _described(bsdf)), text, shapes)


def _fill(slot, bsdf) -> bool:
    """Give ``slot`` the parameters of ``bsdf`` (same signature); True when it now describes
    itself exactly as ``bsdf`` does."""
    src, dst = mi.traverse(bsdf), mi.traverse(slot)
    for key in src.keys():
        dst[key] = src[key]
    dst.update()
    return _described(slot) == _described(bsdf)


def _slot_for(bsdf, bsdf_elements: dict, used: dict):
    """The slot that renders as ``bsdf`` (``used``: slots of each signature this frame took), or
    ``bsdf`` itself when none can: it then becomes a new slot when its signature is known, and
    spares loaded from its element fill the pool up to a multiple of :data:`SLOT_STEP` (the
    scene's folder must be on Mitsuba's file resolver, for its textures)."""
    element = bsdf_elements.get(bsdf.id())
    key = _signature(bsdf, element)
    if key is None:
        return bsdf
    pool = _slots.setdefault(key, [])
    k = used.get(key, 0)
    if k < len(pool):
        if _fill(pool[k], bsdf):
            used[key] = k + 1
            return pool[k]
        return bsdf  # its description differs after all: it keeps its own object
    if sum(len(p) for p in _slots.values()) + SLOT_STEP > MAX_SLOTS:
        return bsdf
    pool.append(bsdf)  # the frame's own object becomes the new slot
    used[key] = k + 1
    copy = ET.fromstring(ET.tostring(element))
    copy.set("version", "3.0.0")  # a lone object needs the version its scene file gave
    copy.attrib.pop("id", None)
    text = ET.tostring(copy, encoding="unicode")
    while len(pool) % SLOT_STEP:
        spare = mi.load_string(text)
        if _signature(spare, element) != key:
            break  # not alike after all: no spares for this one
        pool.append(spare)
    return bsdf


def _is_plain_mesh(shape) -> bool:
    return bool(
        shape.is_mesh()
        and not shape.is_emitter()
        and not shape.is_sensor()
        and not shape.is_medium_transition()
        and not shape.has_mesh_attributes()
        and not shape.has_flipped_normals()
    )


def _copy_mesh(mesh, bsdf) -> mi.Mesh:
    """A new mesh with the buffers of ``mesh`` and the BSDF ``bsdf`` (it takes the lowest free id)."""
    props = mi.Properties()
    props["bsdf"] = bsdf
    copy = mi.Mesh(
        mesh.id() or "merged",
        mesh.vertex_count(),
        mesh.face_count(),
        props,
        mesh.has_vertex_normals(),
        mesh.has_vertex_texcoords(),
    )
    src, dst = mi.traverse(mesh), mi.traverse(copy)
    for key in ("vertex_positions", "faces", "vertex_normals", "vertex_texcoords"):
        if key in src.keys() and key in dst.keys():
            dst[key] = src[key]
    dst.update()
    return copy


def _pad_props() -> mi.Properties:
    props = mi.Properties()
    props["bsdf"] = _persistent()["bsdf"]
    return props


def _persistent() -> dict:
    """The objects every frame's layout shares, one set per process and variant, made before the
    first frame is loaded so that they keep the lowest ids: the BSDF of the pads; the bounds mesh
    (:func:`helper_meshes`); one empty-ish mesh of each kind the meshes come in (with or without
    normals and texture coordinates: each kind is its own callable); one dark emitter of each
    type the studio exports (sun, sky, lamp), the sun and sky fitted to the bounds box, which
    gives them the code of a frame's own sun and sky."""
    v = mi.variant()
    if v not in _objects:
        bsdf = mi.load_dict({"type": "diffuse"})
        props = mi.Properties()
        props["bsdf"] = bsdf
        bounds = mi.Mesh("dtof_bounds", 6, 2, props)
        params = mi.traverse(bounds)
        params["vertex_positions"] = mi.Float([-BOUNDS_M] * 9 + [BOUNDS_M] * 9)
        params["faces"] = mi.UInt32(list(range(6)))
        params.update()
        kinds = []
        for normals in (False, True):
            for uv in (False, True):
                mesh = mi.Mesh("dtof_kind", 3, 1, props, normals, uv)
                params = mi.traverse(mesh)
                params["vertex_positions"] = mi.Float([-BOUNDS_M] * 9)  # a point: never hit
                params["faces"] = mi.UInt32([0, 1, 2])
                params.update()
                kinds.append(mesh)
        emitters = [
            mi.load_dict({"type": "directional", "direction": [0, 0, -1], "irradiance": 0.0}),
            mi.load_dict({"type": "constant", "radiance": 0.0}),
            mi.load_dict({"type": "point", "position": [0, 0, 0], "intensity": 0.0}),
        ]
        fitted = mi.load_dict(
            {"type": "scene", "bounds": bounds, **{f"e{i}": e for i, e in enumerate(emitters[:2])}}
        )
        del fitted  # the sun and sky keep the bounding sphere it gave them
        _objects[v] = {"bsdf": bsdf, "bounds": bounds, "kinds": kinds, "emitters": emitters}
    return _objects[v]


def helper_meshes(meshes: list) -> list:
    """The meshes every frame's scenes hold besides its own (:func:`_persistent`): the bounds
    mesh, whose corners give every scene the same bounding box (the sun and sky bake the scene's
    bounding sphere into their code: the length of their shadow rays, which a larger box only
    lengthens across the same geometry), and one mesh of each kind (a kind's callable is only
    traced when a scene holds a mesh of it). All are points, which no ray hits; none when the
    frame's geometry does not fit in the box."""
    box = mi.ScalarBoundingBox3f()
    for s in meshes:
        box.expand(s.bbox())
    if not box.valid() or max(abs(v) for v in (*box.min, *box.max)) >= BOUNDS_M:
        return []
    shared = _persistent()
    return [shared["bounds"], *shared["kinds"]]


def begin_frame() -> None:
    """Call before loading a frame's scene: frees the last frame's pads, so that the new frame's
    objects take the lowest free ids, and makes the shared objects on first use."""
    _pads.clear()  # reference counting frees them at once (no cycles: no gc.collect needed)
    _persistent()


class FrameShapes(list):
    """The meshes of one :func:`shared_layout`; ``generation`` says which (see :func:`check_current`)."""

    generation: int = 0


def check_current(shapes) -> None:
    """Raise when ``shapes`` come from a layout older than the last one: the BSDF slots they use
    have since been given another frame's parameters, so a render of them would be wrong."""
    generation = getattr(shapes, "generation", None)
    if generation is not None and generation != _generation[0]:
        raise RuntimeError(
            "these shapes were loaded before the last frame scene was loaded, which gave their shared "
            "BSDF slots its own parameters (sensors.mitsuba.layout): load the frame again to render it"
        )


def _padded(kind: str, count: int, size: int) -> int:
    """How many ids of ``kind`` to fill: the most so far, and at least ``count`` rounded up to a
    multiple of ``size``."""
    key = (mi.variant(), kind)
    _high_water[key] = max(_high_water.get(key, 0), size * (count // size + 1))
    return _high_water[key]


def shared_layout(scene: mi.Scene, bsdf_elements: dict[str, ET.Element]) -> tuple[list, list]:
    """``(meshes, emitters)`` of ``scene`` rebuilt in the shared layout (module docstring; the
    meshes end with the :func:`helper_meshes`), after
    :func:`begin_frame`. ``scene`` is consumed: the caller keeps no reference to it (its loaded
    meshes and the BSDFs the slots replace are released here) and renders the returned objects.

    ``bsdf_elements``: the export's ``<bsdf>`` elements by id, whose text shows each BSDF's
    configuration. A scene with a shape that is not a plain mesh is returned as loaded."""
    shapes = list(scene.shapes())
    emitters = list(scene.emitters())
    if not shapes or not all(_is_plain_mesh(s) for s in shapes):
        return shapes, emitters
    used: dict[tuple, int] = {}
    chosen: dict[int, object] = {}  # a BSDF that two meshes share takes one slot
    bsdfs = []
    for s in shapes:
        bsdf = s.bsdf()
        if id(bsdf) not in chosen:
            chosen[id(bsdf)] = _slot_for(bsdf, bsdf_elements, used)
        bsdfs.append(chosen[id(bsdf)])
    meshes = [_copy_mesh(s, bsdf) for s, bsdf in zip(shapes, bsdfs)]
    del s, bsdf, bsdfs, chosen, shapes, scene
    # the loaded meshes and the frame's unused BSDFs are gone now; the copies took the low ids
    shared = _persistent()
    props = _pad_props()
    alive = len(meshes) + 1 + len(shared["kinds"])
    _pads.extend(
        mi.Mesh("dtof_pad", 3, 1, props) for _ in range(_padded("shapes", alive, SHAPE_BUCKET) - alive)
    )
    alive = len(emitters) + len(shared["emitters"])
    _pads.extend(
        mi.load_dict({"type": "point", "position": [0, 0, 0], "intensity": 0.0})
        for _ in range(_padded("emitters", alive, EMITTER_BUCKET) - alive)
    )
    _generation[0] += 1
    out = FrameShapes(meshes + helper_meshes(meshes))
    out.generation = _generation[0]
    return out, emitters
