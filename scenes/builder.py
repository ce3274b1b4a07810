"""The spec-building helpers every layout builds with: :class:`Builder` (the frame's materials and
objects, drawn from the layout stream; procedural textures from their own), :class:`Footprints`
(rejection placement on a floor), :class:`Frame` (the local frame of one composition), the sun and
the sky of ``[sun]`` and ``[world]``, and the user models of ``[assets]``.

Layouts (``scenes/layouts/``) and furniture (``scenes/furniture.py``) import this module; it imports
neither.
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np

from scenes.assets import MODEL_CATEGORIES
from scenes.materials import (
    IMAGE_PATTERN,
    TEXTURE_SIZE_M,
    sample_pattern,
    texture_family,
    texture_nir_relation,
)
from scenes.objects import OBJECTS
from scenes.objects import parts as object_parts
from scenes.palettes import sample_palette
from scenes.schema import PRIMITIVES, Dist, Recipe, RecipeError
from scenes.spec import LightSpec, MaterialSpec, ObjectSpec, WorldSpec
from scenes.sun import diffuse_sky_factor, solar_position, sun_at_elevation

MESH_SUFFIXES = (".obj", ".ply", ".glb", ".gltf")
_TEXTURE_FIELDS = ("pattern", "pattern_scale", "pattern_contrast", "wear")


class SamplingError(RuntimeError):
    """No valid scene/camera could be sampled (e.g. every camera pose was rejected)."""


# --------------------------------------------------------------------------- building blocks


def r9(x: float) -> float:
    """Round to 1e-9 so that specs print compactly and compare exactly after a JSON round trip."""
    return float(round(float(x), 9))


def v9(xs) -> tuple[float, ...]:
    """:func:`r9` of each value."""
    return tuple(r9(x) for x in xs)


class Builder:
    """The scene under construction: its materials and objects, and the streams they are drawn from
    (``rng`` the layout, ``texture_rng`` procedural textures and texture offsets, ``model_rng`` the
    user models)."""

    def __init__(
        self,
        recipe: Recipe,
        rng: np.random.Generator,
        texture_rng: np.random.Generator,
        model_rng: np.random.Generator | None = None,
    ):
        self.recipe = recipe
        self.rng = rng
        self.texture_rng = texture_rng
        self.model_rng = model_rng if model_rng is not None else np.random.default_rng(0)
        self.materials: list[MaterialSpec] = []
        self.objects: list[ObjectSpec] = []
        self._groups: dict[str, int] = {}
        self.asset_files: set[tuple[str, str, str]] = set()
        """(library, root, relative path) of every user asset file the frame uses."""
        self._pools: dict[tuple[str, str], list[int]] = {}
        self.sun_state: tuple[float, float, float, float] | None = None

    def draw(self, section: str, key: str):
        return self.recipe.draw(section, key, self.rng)

    def u(self, lo: float, hi: float) -> float:
        return float(self.rng.uniform(lo, hi))

    def material(self, section: str, key: str) -> int:
        """Sample a new material instance of the class that ``section.key`` draws."""
        cls = self.recipe.draw(section, key, self.rng)
        fields = self.recipe.materials[cls]
        mid = len(self.materials) + 1
        values = {
            k: d.sample(self.rng)
            for k, d in fields.items()
            if k not in _TEXTURE_FIELDS and isinstance(d, Dist)
        }
        if fields.get("palette"):  # a measured colour distribution (scenes/palettes.py)
            values["base_color"], nir = sample_palette(fields["palette"], self.rng, fields["palette_albedo"])
            if fields["nir_reflectance"] is None:
                values["nir_reflectance"] = nir
        trng = np.random.default_rng(int(self.texture_rng.integers(0, 2**63 - 1)))
        tex = {k: fields[k].sample(trng) for k in _TEXTURE_FIELDS}
        pattern = sample_pattern(
            tex["pattern"],
            values["base_color"],
            values["nir_reflectance"],
            values["roughness"],
            trng,
            scale=tex["pattern_scale"],
            contrast=tex["pattern_contrast"],
            wear=None if tex["wear"] < 0 else tex["wear"],
        )
        lib = self.recipe.assets
        if lib.textures and values["transmission"] < 0.5 and values["metallic"] < 0.5:
            if trng.uniform() < self.recipe.draw("assets", "texture_probability", trng):
                pattern = self._image_texture(trng, values)
        self.materials.append(
            MaterialSpec(
                material_id=mid,
                name=f"m{mid:03d}_{cls}",
                kind=cls,
                base_color=v9(values["base_color"]),
                nir_reflectance=r9(values["nir_reflectance"]),
                roughness=r9(values["roughness"]),
                metallic=r9(values["metallic"]),
                transmission=r9(values["transmission"]),
                ior=r9(values["ior"]),
                **pattern,
            )
        )
        return mid

    def _image_texture(self, trng: np.random.Generator, values: dict) -> dict:
        """The MaterialSpec fields of a texture set of ``[assets] textures`` (drawn with ``trng``);
        sets ``values["nir_reflectance"]`` to the family's NIR relation at the base colour."""
        lib = self.recipe.assets
        ts = lib.textures[int(trng.integers(len(lib.textures)))]
        family = texture_family(ts.name)
        a, k = texture_nir_relation(family)
        size = TEXTURE_SIZE_M.get(family, 1.0) * self.recipe.draw("assets", "texture_scale", trng)
        lum = float(np.dot(values["base_color"], (0.2126, 0.7152, 0.0722)))
        values["nir_reflectance"] = min(max(a + k * lum, 0.0), 1.0)
        for _, rel in ts.maps:
            self.asset_files.add(("textures", lib.textures_root, rel))
        root = Path(lib.textures_root)
        normal = ts.map("normal_gl") or ts.map("normal_dx")
        return {
            "pattern": IMAGE_PATTERN,
            "pattern_scale_m": r9(size),
            "pattern_period_m": r9(size),
            "bump": 1.0 if normal or ts.map("displacement") else 0.0,
            "texture_color": str(root / ts.map("color")),
            "texture_roughness": str(root / ts.map("roughness")) if ts.map("roughness") else "",
            "texture_normal": str(root / normal) if normal else "",
            "texture_normal_convention": ("gl" if ts.map("normal_gl") else "dx") if normal else "",
            "texture_displacement": str(root / ts.map("displacement")) if ts.map("displacement") else "",
            "texture_family": family,
            "texture_nir": (r9(a), r9(k)),
        }

    def shared(self, section: str, key: str, n: int = 1) -> int:
        """A material from this scene's pool of ``n`` instances of ``section.key`` (sampled at the
        first call; later calls pick one of them): parts that are alike in one home (handles,
        window frames, book covers) share materials, which keeps the frame's material count,
        Blender build and bake time down."""
        pool = self._pools.get((section, key))
        if pool is None:
            pool = self._pools[(section, key)] = [self.material(section, key) for _ in range(n)]
        return pool[int(self.rng.integers(len(pool)))] if len(pool) > 1 else pool[0]

    def group(self, kind: str) -> str:
        n = self._groups.get(kind, 0) + 1
        self._groups[kind] = n
        return f"{kind}_{n:02d}"

    def add(
        self, shape, location, size, material_id, group, role, rotation=(0.0, 0.0, 0.0), **kw
    ) -> ObjectSpec:
        iid = len(self.objects) + 1
        if iid > 65535:
            raise SamplingError("more than 65535 objects in one scene")
        if "uv_offset_m" not in kw:
            kw["uv_offset_m"] = v9(self.texture_rng.uniform(0.0, 100.0, size=2))
        obj = ObjectSpec(
            instance_id=iid,
            name=f"o{iid:04d}_{role}",
            shape=shape,
            location_m=v9(location),
            rotation_deg=v9(rotation),
            size_m=v9(size),
            material_id=material_id,
            group=group,
            role=role,
            **kw,
        )
        self.objects.append(obj)
        return obj

    def primitive(
        self,
        location,
        size_m: float,
        material_id: int,
        group: str,
        role: str,
        mesh_dir: str = "",
        mesh_probability: float = 0.0,
        on_surface_z: float | None = None,
        shapes: Dist | None = None,
        max_height_m: float = math.inf,
    ):
        """A random clutter primitive of overall size ``size_m`` resting on ``on_surface_z``, or one
        of the objects of :mod:`scenes.objects` (its footprint at most ``size_m``, its height at
        most ``max_height_m``)."""
        rng = self.rng
        if mesh_dir and rng.uniform() < mesh_probability:
            files = sorted(p for p in Path(mesh_dir).iterdir() if p.suffix.lower() in MESH_SUFFIXES)
            if not files:
                raise RecipeError(f"{mesh_dir}: mesh folder has no {'/'.join(MESH_SUFFIXES)} files")
            path = files[int(rng.integers(len(files)))]
            size = (size_m, size_m * self.u(0.6, 1.4), size_m * self.u(0.6, 1.4))
            return self._rest(
                "mesh",
                location,
                size,
                material_id,
                group,
                role,
                on_surface_z,
                mesh_path=str(path),
                yaw=self.u(0, 360),
            )
        shape = shapes.sample(rng) if shapes is not None else str(rng.choice(list(PRIMITIVES)))
        if shape in OBJECTS:
            return self.small_object(
                shape, location, size_m, material_id, group, role, on_surface_z, max_height_m
            )
        kw: dict = {}
        if shape == "box":
            size = (size_m * self.u(0.4, 1.0), size_m * self.u(0.4, 1.0), size_m * self.u(0.3, 1.0))
            kw["bevel_m"] = r9(min(size) * self.u(0.0, 0.15))
        elif shape in ("cylinder", "cone"):
            d = size_m * self.u(0.3, 1.0)
            size = (d, d, size_m * self.u(0.5, 1.5))
        elif shape == "sphere":
            size = (size_m,) * 3
        elif shape == "torus":
            size = (size_m, size_m, size_m * self.u(0.2, 0.4))
        else:
            size = (size_m, size_m * self.u(0.7, 1.0), size_m * self.u(0.5, 1.0))
            kw.update(
                subdivision=int(rng.integers(0, 2)),
                displacement_m=r9(size_m * self.u(0.03, 0.12)),
                displacement_seed=int(rng.integers(0, 2**31 - 1)),
            )
        return self._rest(
            shape, location, size, material_id, group, role, on_surface_z, yaw=self.u(0, 360), **kw
        )

    def small_object(
        self,
        kind: str,
        location,
        cap_m: float,
        material_id: int,
        group: str,
        role: str,
        on_surface_z=None,
        max_height_m: float = math.inf,
    ) -> ObjectSpec:
        """A believable object of ``kind`` (:data:`scenes.objects.OBJECTS`) at ``location``, its
        footprint at most ``cap_m`` and its height at most ``max_height_m``, standing on
        ``on_surface_z`` (else on ``location``'s z), at a random yaw: its parts
        (:func:`scenes.objects.parts`) as instances of ``group``, all of ``material_id``. Returns
        its first part."""
        yaw = self.u(0, 360)
        c, s = math.cos(math.radians(yaw)), math.sin(math.radians(yaw))
        x, y, z = location
        base = z if on_surface_z is None else on_surface_z
        first = None
        for part in object_parts(kind, self.rng, cap_m, max_height_m):
            px, py, pz = part.centre_m
            rx, ry, rz = part.rotation_deg
            o = self.add(
                part.shape,
                (x + c * px - s * py, y + s * px + c * py, base + pz),
                part.size_m,
                material_id,
                group,
                role,
                rotation=(rx, ry, yaw + rz),
            )
            first = first or o
        return first

    def _rest(self, shape, location, size, mid, group, role, on_surface_z, yaw=0.0, **kw):
        x, y, z = location
        if on_surface_z is not None:
            z = on_surface_z + size[2] / 2.0
        return self.add(shape, (x, y, z), size, mid, group, role, rotation=(0.0, 0.0, yaw), **kw)


class Footprints:
    """2D discs already occupied on a floor, for rejection placement."""

    def __init__(self, rng: np.random.Generator):
        self.rng = rng
        self.discs: list[tuple[float, float, float]] = []

    def place(self, radius: float, xlim: tuple[float, float], ylim: tuple[float, float], tries: int = 40):
        lo_x, hi_x = xlim[0] + radius, xlim[1] - radius
        lo_y, hi_y = ylim[0] + radius, ylim[1] - radius
        if lo_x > hi_x or lo_y > hi_y:
            return None
        for _ in range(tries):
            x, y = float(self.rng.uniform(lo_x, hi_x)), float(self.rng.uniform(lo_y, hi_y))
            if all((x - a) ** 2 + (y - b) ** 2 >= (radius + r) ** 2 for a, b, r in self.discs):
                self.discs.append((x, y, radius))
                return x, y
        return None


class Frame:
    """The frame of one furniture composition: origin (x, y) on the floor, ``yaw`` degrees about z.
    Local -y is the front (it faces the room when the back stands against a wall), local x runs
    along the front; every part is placed in local coordinates, metres."""

    def __init__(self, b: Builder, x: float, y: float, yaw: float, group: str):
        self.b, self.x, self.y, self.yaw, self.g = b, x, y, yaw, group
        self.c, self.s = math.cos(math.radians(yaw)), math.sin(math.radians(yaw))

    def at(self, lx: float, ly: float, z: float) -> tuple[float, float, float]:
        return (self.x + self.c * lx - self.s * ly, self.y + self.s * lx + self.c * ly, z)

    def add(self, shape, lx, ly, z, size, mat, role, rot=(0.0, 0.0, 0.0), **kw) -> ObjectSpec:
        """A part centred at local (lx, ly, z); ``rot`` is its own XYZ rotation before the yaw."""
        rotation = (rot[0], rot[1], self.yaw + rot[2])
        return self.b.add(shape, self.at(lx, ly, z), size, mat, self.g, role, rotation, **kw)

    def box(self, lx, ly, z, size, mat, role, bevel=0.0, **kw) -> ObjectSpec:
        if bevel > 0:
            kw["bevel_m"] = r9(min(bevel, 0.25 * min(size)))
        return self.add("box", lx, ly, z, size, mat, role, **kw)


def split_rect(lo_a, hi_a, lo_z, hi_z, holes):
    """Rectangles (a0, a1, z0, z1) that tile [lo_a, hi_a] x [lo_z, hi_z] minus the ``holes``
    (a0, a1, z0, z1), which must not overlap along a: full-height strips between the holes, and
    the strips below and above each hole."""
    rects, cur = [], lo_a
    for a0, a1, z0, z1 in sorted(holes):
        if a0 > cur + 1e-6:
            rects.append((cur, a0, lo_z, hi_z))
        if z0 > lo_z + 1e-6:
            rects.append((a0, a1, lo_z, z0))
        if z1 < hi_z - 1e-6:
            rects.append((a0, a1, z1, hi_z))
        cur = a1
    if hi_a > cur + 1e-6:
        rects.append((cur, hi_a, lo_z, hi_z))
    return rects


# --------------------------------------------------------------------------- sun and sky


SKY_SUN_DNI_AM15 = 131.2
"""Direct-normal irradiance of the sun disc of Blender 5.0's Multiple Scattering sky (altitude 0,
air, aerosol and ozone densities 1, green channel) at air mass 1.5, in the sky's own units
(measured: a white Lambertian plane under the sky with and without its sun disc, Cycles, 64 spp;
red 155.9, blue 99.0). The physical sky is scaled by ``[sun] strength / SKY_SUN_DNI_AM15`` so that
sky and sun lamp keep the model's ratio (diffuse/global 13 % at AM1.5)."""


def _sun_state(b: Builder) -> tuple[float, float, float, float]:
    """(elevation_deg, azimuth_deg CCW from +x, strength, aerosol optical depth) of the frame's
    sun, drawn once and shared by the sun light and the physical sky (in this order; the aerosol
    only when the sun or the sky is physical, so older recipes draw what they always drew)."""
    if b.sun_state is None:
        if b.draw("sun", "position") == "clock":
            elev, azim = _clock_sun(b)
        else:
            elev, azim = b.draw("sun", "elevation_deg"), b.draw("sun", "azimuth_deg")
        strength = float(b.draw("sun", "strength"))
        physical = b.draw("sun", "physical") or b.draw("world", "sky") == "physical"
        aod = float(b.draw("sun", "aerosol_optical_depth")) if physical else 0.0
        b.sun_state = (float(elev), float(azim), strength, aod)
    return b.sun_state


def _clock_sun(b: Builder, tries: int = 100) -> tuple[float, float]:
    """Sun elevation and scene azimuth from a drawn day, solar time and latitude; draws whose sun
    is lower than ``[sun] min_elevation_deg`` are drawn again (night, or too low)."""
    lowest = b.draw("sun", "min_elevation_deg")
    for _ in range(tries):
        day, hour = b.draw("sun", "day_of_year"), b.draw("sun", "time_of_day_h")
        elev, compass = solar_position(day, hour, b.draw("sun", "latitude_deg"))
        if float(elev) >= lowest:
            return float(elev), (float(b.draw("sun", "north_deg")) - float(compass)) % 360.0
    raise SamplingError(
        f"{b.recipe.path}: sun.min_elevation_deg = {lowest}: no drawn day/time/latitude in {tries} "
        "tries puts the sun that high (check time_of_day_h, day_of_year, latitude_deg)"
    )


def sun_lights(b: Builder) -> list[LightSpec]:
    if b.rng.uniform() >= b.draw("sun", "probability"):
        return []
    elev, azim, strength, aod = _sun_state(b)
    color, angle, nir = b.draw("sun", "color"), b.draw("sun", "angle_deg"), b.draw("sun", "nir_irradiance")
    if b.draw("sun", "physical"):
        strength, color, nir = sun_at_elevation(elev, strength, color, nir, aod)
    if elev < 0.0:
        return []  # below the horizon: no direct sun (the physical sky still shows twilight)
    # Blender's sun shines along its local -z; tilt -z from straight down to the given elevation.
    rot = (0.0, 90.0 - elev, azim)
    return [
        LightSpec(
            kind="sun",
            name="sun",
            location_m=(0.0, 0.0, 10.0),
            rotation_deg=v9(rot),
            strength=r9(strength),
            color=v9(color),
            size_m=r9(angle),
            nir_strength=r9(nir),
        )
    ]


def world_spec(b: Builder) -> WorldSpec:
    color, strength = v9(b.draw("world", "sky_color")), r9(b.draw("world", "sky_strength"))
    nir_sky = b.draw("world", "nir_sky_radiance")
    if b.draw("world", "sky") == "uniform":
        return WorldSpec(sky_color=color, sky_strength=strength, nir_sky_radiance=r9(nir_sky))
    elev, azim, sun_strength, aod = _sun_state(b)
    return WorldSpec(
        sky_color=color,
        sky_strength=r9(strength * sun_strength / SKY_SUN_DNI_AM15),
        nir_sky_radiance=r9(nir_sky * float(diffuse_sky_factor(elev, aerosol_optical_depth=aod))),
        sky_model="multiple_scattering",
        sun_elevation_deg=r9(elev),
        sun_azimuth_deg=r9(azim),
        aerosol_density=r9(min(aod / 0.1, 10.0)),
    )


# --------------------------------------------------------------------------- user models


def asset_models(b: Builder, floors, tops, top_feet: dict | None = None) -> list:
    """Place ``models_per_frame`` user models of ``[assets] models`` by their category
    (:data:`scenes.assets.MODEL_CATEGORIES`): floor models on one of ``floors`` ((footprints,
    xlim, ylim, z) with non-overlapping footprints), table-top models on one of ``tops`` ((x, y,
    z, w, d, yaw); ``top_feet``: footprints of a top in its own frame). Every draw comes from the
    model stream, so adding models leaves the rest of the scene as it was. Returns the centres."""
    lib = b.recipe.assets
    if not lib.models:
        return []
    rng = b.model_rng
    saved, b.rng = b.rng, rng  # b.material() draws the models' materials from the model stream
    feet = {i: Footprints(rng) for i in range(len(tops))} | dict(top_feet or {})
    floors = [(_shared(f[0], rng), *f[1:4], f[4] if len(f) > 4 else "floor") for f in floors]
    centres = []
    try:
        for _ in range(b.recipe.draw("assets", "models_per_frame", rng)):
            category, rel = lib.models[int(rng.integers(len(lib.models)))]
            (h_lo, h_hi), side, where = MODEL_CATEGORIES[category]
            size = (side, side, float(rng.uniform(h_lo, h_hi)))
            r = side / math.sqrt(2.0)
            on_top = tops and (where == "top" or (where == "any" and rng.uniform() < 0.5))
            kinds = [f for f in floors if f[4] == ("road" if where == "road" else "floor")] or [
                f for f in floors if f[4] == "floor"
            ]
            if on_top:
                k = int(rng.integers(len(tops)))
                x, y, z, w, d, yaw = tops[k]
                p = _shared(feet[k], rng).place(r, (-w / 2, w / 2), (-d / 2, d / 2))
                if p is None:
                    continue
                c, s = math.cos(math.radians(yaw)), math.sin(math.radians(yaw))
                p = (x + c * p[0] - s * p[1], y + s * p[0] + c * p[1])
            elif kinds:
                foot, xlim, ylim, z, _ = kinds[int(rng.integers(len(kinds)))]
                p = foot.place(r, xlim, ylim)
                if p is None:
                    continue
            else:
                continue
            o = b.add(
                "mesh",
                (p[0], p[1], z + size[2] / 2),
                size,
                b.material("assets", "model_material"),
                b.group("model"),
                f"model_{category}",
                (0.0, 0.0, float(rng.uniform(0, 360))),
                mesh_path=str(Path(lib.models_root) / rel),
                mesh_fit="uniform",
                uv_offset_m=v9(rng.uniform(0.0, 100.0, size=2)),
            )
            b.asset_files.add(("models", lib.models_root, rel))
            centres.append(o.location_m)
    finally:
        b.rng = saved
    return centres


def _shared(foot: Footprints, rng: np.random.Generator) -> Footprints:
    """Footprints with the same (shared, growing) discs as ``foot`` but drawing from ``rng``."""
    out = Footprints(rng)
    out.discs = foot.discs
    return out
