"""``sample(recipe, seed, index) -> SceneSpec``: deterministic scene sampling, plain numpy.

Per frame, ``SeedSequence(seed, spawn_key=(index,))`` spawns three streams: one for the layout and
materials, one for the camera, so that rejected camera poses never change the scene, and one for
the procedural textures (pattern family and parameters, texture offsets), so that texturing a
recipe's materials leaves its layout unchanged. The entropy
and spawn key are stored in the spec (``frame_entropy``). No global RNG is used anywhere.

Camera poses are rejected when the camera is closer than ``camera.min_clearance_m`` to any
object's oriented bounding box, or when more than ``camera.max_blocked_fraction`` of a 9x7 grid
of test rays through the field of view hits an object box closer than
``camera.min_view_distance_m`` (the view is blocked at very close range).
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np

from scenes.materials import sample_pattern
from scenes.recipe import PRIMITIVES, Dist, Recipe, RecipeError, load_recipe
from scenes.spec import (
    SPEC_VERSION,
    CameraSpec,
    LightSpec,
    MaterialSpec,
    ObjectSpec,
    SceneSpec,
    WorldSpec,
    rotation_matrix_deg,
)
from scenes.sun import diffuse_sky_factor, solar_position, sun_at_elevation

MESH_SUFFIXES = (".obj", ".ply", ".glb", ".gltf")
_TEXTURE_FIELDS = ("pattern", "pattern_scale", "pattern_contrast", "wear")


class SamplingError(RuntimeError):
    """No valid scene/camera could be sampled (e.g. every camera pose was rejected)."""


def frame_seed_sequence(seed: int, index: int) -> np.random.SeedSequence:
    """The frame's seed sequence: ``SeedSequence(seed, spawn_key=(index,))``."""
    if seed < 0 or index < 0:
        raise ValueError(f"seed and index must be >= 0, got seed={seed}, index={index}")
    return np.random.SeedSequence(seed, spawn_key=(index,))


def sample(recipe: Recipe | str | Path, seed: int, index: int) -> SceneSpec:
    """Sample frame ``index`` of a dataset with batch ``seed`` from ``recipe`` (a Recipe or a path)."""
    if not isinstance(recipe, Recipe):
        recipe = load_recipe(recipe)
    ss = frame_seed_sequence(seed, index)
    layout_ss, camera_ss, texture_ss = ss.spawn(3)
    rng = np.random.default_rng(layout_ss)
    b = _Builder(recipe, rng, np.random.default_rng(texture_ss))
    generator = {"room": _room, "street": _street, "tabletop": _tabletop}[recipe.layout]
    pose_sampler, world, lights = generator(b)
    camera, attempts = _sample_camera(recipe, b.objects, pose_sampler, np.random.default_rng(camera_ss))
    return SceneSpec(
        spec_version=SPEC_VERSION,
        recipe=recipe.name,
        recipe_sha256=recipe.sha256,
        dataset_seed=int(seed),
        index=int(index),
        frame_entropy=(int(ss.entropy), *map(int, ss.spawn_key)),
        camera_attempts=attempts,
        camera=camera,
        world=world,
        materials=tuple(b.materials),
        objects=tuple(b.objects),
        lights=tuple(lights),
    )


# --------------------------------------------------------------------------- building blocks


def _r(x: float) -> float:
    """Round to 1e-9 so that specs print compactly and compare exactly after a JSON round trip."""
    return float(round(float(x), 9))


def _v(xs) -> tuple[float, ...]:
    return tuple(_r(x) for x in xs)


class _Builder:
    def __init__(self, recipe: Recipe, rng: np.random.Generator, texture_rng: np.random.Generator):
        self.recipe = recipe
        self.rng = rng
        self.texture_rng = texture_rng
        self.materials: list[MaterialSpec] = []
        self.objects: list[ObjectSpec] = []
        self._groups: dict[str, int] = {}
        self.sun_state: tuple[float, float, float, float] | None = None
        self._shared: dict[tuple[str, str], int] = {}

    def draw(self, section: str, key: str):
        return self.recipe.draw(section, key, self.rng)

    def u(self, lo: float, hi: float) -> float:
        return float(self.rng.uniform(lo, hi))

    def material(self, section: str, key: str) -> int:
        """Sample a new material instance of the class that ``section.key`` draws."""
        cls = self.recipe.draw(section, key, self.rng)
        fields = self.recipe.materials[cls]
        mid = len(self.materials) + 1
        values = {k: d.sample(self.rng) for k, d in fields.items() if k not in _TEXTURE_FIELDS}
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
        self.materials.append(
            MaterialSpec(
                material_id=mid,
                name=f"m{mid:03d}_{cls}",
                kind=cls,
                base_color=_v(values["base_color"]),
                nir_reflectance=_r(values["nir_reflectance"]),
                roughness=_r(values["roughness"]),
                metallic=_r(values["metallic"]),
                transmission=_r(values["transmission"]),
                ior=_r(values["ior"]),
                **pattern,
            )
        )
        return mid

    def shared(self, section: str, key: str) -> int:
        """One material instance of ``section.key`` for the whole frame (window glass, tyres), so
        that hundreds of parts do not each add a material (and a texture bake)."""
        if (section, key) not in self._shared:
            self._shared[(section, key)] = self.material(section, key)
        return self._shared[(section, key)]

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
            kw["uv_offset_m"] = _v(self.texture_rng.uniform(0.0, 100.0, size=2))
        obj = ObjectSpec(
            instance_id=iid,
            name=f"o{iid:04d}_{role}",
            shape=shape,
            location_m=_v(location),
            rotation_deg=_v(rotation),
            size_m=_v(size),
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
    ):
        """A random clutter primitive of overall size ``size_m`` resting on ``on_surface_z``."""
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
        kw: dict = {}
        if shape == "box":
            size = (size_m * self.u(0.4, 1.0), size_m * self.u(0.4, 1.0), size_m * self.u(0.3, 1.0))
            kw["bevel_m"] = _r(min(size) * self.u(0.0, 0.15))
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
                displacement_m=_r(size_m * self.u(0.03, 0.12)),
                displacement_seed=int(rng.integers(0, 2**31 - 1)),
            )
        return self._rest(
            shape, location, size, material_id, group, role, on_surface_z, yaw=self.u(0, 360), **kw
        )

    def _rest(self, shape, location, size, mid, group, role, on_surface_z, yaw=0.0, **kw):
        x, y, z = location
        if on_surface_z is not None:
            z = on_surface_z + size[2] / 2.0
        return self.add(shape, (x, y, z), size, mid, group, role, rotation=(0.0, 0.0, yaw), **kw)


class _Footprints:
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


SKY_SUN_DNI_AM15 = 131.2
"""Direct-normal irradiance of the sun disc of Blender 5.0's Multiple Scattering sky (altitude 0,
air, aerosol and ozone densities 1, green channel) at air mass 1.5, in the sky's own units
(measured: a white Lambertian plane under the sky with and without its sun disc, Cycles, 64 spp;
red 155.9, blue 99.0). The physical sky is scaled by ``[sun] strength / SKY_SUN_DNI_AM15`` so that
sky and sun lamp keep the model's ratio (diffuse/global 13 % at AM1.5)."""


def _sun_state(b: _Builder) -> tuple[float, float, float, float]:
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


def _clock_sun(b: _Builder, tries: int = 100) -> tuple[float, float]:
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


def _sun(b: _Builder) -> list[LightSpec]:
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
            rotation_deg=_v(rot),
            strength=_r(strength),
            color=_v(color),
            size_m=_r(angle),
            nir_strength=_r(nir),
        )
    ]


def _world(b: _Builder) -> WorldSpec:
    color, strength = _v(b.draw("world", "sky_color")), _r(b.draw("world", "sky_strength"))
    nir_sky = b.draw("world", "nir_sky_radiance")
    if b.draw("world", "sky") == "uniform":
        return WorldSpec(sky_color=color, sky_strength=strength, nir_sky_radiance=_r(nir_sky))
    elev, azim, sun_strength, aod = _sun_state(b)
    return WorldSpec(
        sky_color=color,
        sky_strength=_r(strength * sun_strength / SKY_SUN_DNI_AM15),
        nir_sky_radiance=_r(nir_sky * float(diffuse_sky_factor(elev, aerosol_optical_depth=aod))),
        sky_model="multiple_scattering",
        sun_elevation_deg=_r(elev),
        sun_azimuth_deg=_r(azim),
        aerosol_density=_r(min(aod / 0.1, 10.0)),
    )


# --------------------------------------------------------------------------- layouts


def _four_legs(b: _Builder, x, y, yaw, inset_x_m, inset_y_m, r_leg, height_m, leg_mat, g) -> None:
    """Four vertical cylinder legs (radius ``r_leg``, from the floor up to ``height_m``) at
    (+-inset_x_m, +-inset_y_m) in the furniture's frame, rotated by ``yaw`` degrees about (x, y)."""
    c, s = math.cos(math.radians(yaw)), math.sin(math.radians(yaw))
    for sx in (-1, 1):
        for sy in (-1, 1):
            lx, ly = sx * inset_x_m, sy * inset_y_m
            b.add(
                "cylinder",
                (x + c * lx - s * ly, y + s * lx + c * ly, height_m / 2),
                (2 * r_leg, 2 * r_leg, height_m),
                leg_mat,
                g,
                "leg",
            )


def _table(b: _Builder, x, y, yaw, mat, leg_mat, top_z=None):
    g = b.group("table")
    w, d = b.u(0.8, 1.6), b.u(0.6, 1.0)
    top_z = top_z if top_z is not None else b.u(0.70, 0.78)
    th = b.u(0.025, 0.05)
    b.add(
        "box",
        (x, y, top_z - th / 2),
        (w, d, th),
        mat,
        g,
        "table_top",
        (0, 0, yaw),
        bevel_m=_r(b.u(0.002, 0.01)),
    )
    r_leg = b.u(0.012, 0.03)
    _four_legs(b, x, y, yaw, w / 2 - 0.06, d / 2 - 0.06, r_leg, top_z - th, leg_mat, g)
    return top_z, w, d


def _chair(b: _Builder, x, y, yaw, mat, leg_mat):
    g = b.group("chair")
    w = b.u(0.38, 0.5)
    seat_z, th = b.u(0.42, 0.48), 0.03
    b.add("box", (x, y, seat_z - th / 2), (w, w, th), mat, g, "seat", (0, 0, yaw), bevel_m=0.005)
    c, s = math.cos(math.radians(yaw)), math.sin(math.radians(yaw))
    r_leg = b.u(0.008, 0.018)
    _four_legs(b, x, y, yaw, w / 2 - 0.03, w / 2 - 0.03, r_leg, seat_z - th, leg_mat, g)
    back_h = b.u(0.35, 0.5)
    bx, by = -s * (-w / 2 + 0.015), c * (-w / 2 + 0.015)
    b.add(
        "box",
        (x + bx, y + by, seat_z + back_h / 2),
        (w, 0.03, back_h),
        mat,
        g,
        "chair_back",
        (0, 0, yaw),
        bevel_m=0.005,
    )


def _wall_slot(b: _Builder, W, D, width, depth):
    """A position against a random wall: (x, y, yaw) with the object's local -y facing the room."""
    side = int(b.rng.integers(4))
    if side in (0, 1):  # walls at y = -D/2 (0) and y = +D/2 (1)
        x = b.u(-W / 2 + width / 2, W / 2 - width / 2) if W > width else 0.0
        y = (-1 if side == 0 else 1) * (D / 2 - depth / 2 - 0.01)
        return x, y, 0.0 if side == 1 else 180.0
    y = b.u(-D / 2 + width / 2, D / 2 - width / 2) if D > width else 0.0
    x = (-1 if side == 2 else 1) * (W / 2 - depth / 2 - 0.01)
    return x, y, 90.0 if side == 2 else -90.0


def _room(b: _Builder):
    W, D, H = _room_shell(b)
    foot = _Footprints(b.rng)
    tops = _room_furniture(b, W, D, foot)
    _room_wall_items(b, W, D, H)
    _room_clutter(b, W, D, foot, tops)
    lights = _room_lights(b, W, D, H)

    targets = [o.location_m for o in b.objects if o.group != "room"]

    def pose(rng: np.random.Generator):
        margin = 0.3
        x, y = rng.uniform(-W / 2 + margin, W / 2 - margin), rng.uniform(-D / 2 + margin, D / 2 - margin)
        z = min(b.recipe.draw("camera", "height_m", rng), H - 0.15)
        if targets and rng.uniform() < 0.8:  # mostly look at furniture/clutter, not at bare walls
            tx, ty, _ = targets[int(rng.integers(len(targets)))]
            yaw = math.degrees(math.atan2(ty - y, tx - x)) + rng.uniform(-20.0, 20.0)
        else:
            yaw = rng.uniform(0, 360)
        return (x, y, z), yaw

    return pose, _world(b), lights


def _room_shell(b: _Builder):
    """Floor, ceiling and walls (one side open with ``open_side_probability``); returns W, D, H."""
    W, D, H = b.draw("room", "width_m"), b.draw("room", "depth_m"), b.draw("room", "height_m")
    t = b.draw("room", "wall_thickness_m")
    g = "room"
    b.add("box", (0, 0, -t / 2), (W + 2 * t, D + 2 * t, t), b.material("room", "floor_material"), g, "floor")
    b.add(
        "box",
        (0, 0, H + t / 2),
        (W + 2 * t, D + 2 * t, t),
        b.material("room", "ceiling_material"),
        g,
        "ceiling",
    )
    wall_mat = b.material("room", "wall_material")
    walls = [
        ((0, -D / 2 - t / 2, H / 2), (W + 2 * t, t, H)),
        ((0, D / 2 + t / 2, H / 2), (W + 2 * t, t, H)),
        ((-W / 2 - t / 2, 0, H / 2), (t, D, H)),
        ((W / 2 + t / 2, 0, H / 2), (t, D, H)),
    ]
    # An open side (patio door, glass front) lets sunlight and sky in.
    open_side = int(b.rng.integers(4)) if b.rng.uniform() < b.draw("room", "open_side_probability") else -1
    for k, (loc, size) in enumerate(walls):
        if k != open_side:
            b.add("box", loc, size, wall_mat, g, "wall")
    return W, D, H


def _room_furniture(b: _Builder, W, D, foot: _Footprints):
    """Tables, chairs, cabinets, sofas, shelves and floor lamps; returns the table tops
    (x, y, z, w, d, yaw) that clutter may be put on."""
    xlim, ylim = (-W / 2, W / 2), (-D / 2, D / 2)
    tops: list[tuple[float, float, float, float, float, float]] = []  # x, y, z, w, d, yaw
    for _ in range(b.draw("room", "tables")):
        p = foot.place(0.8, xlim, ylim)
        if p:
            yaw = b.u(0, 180)
            mat = b.material("room", "furniture_material")
            z, w, d = _table(b, p[0], p[1], yaw, mat, b.material("room", "leg_material"))
            tops.append((p[0], p[1], z, w, d, yaw))
    for _ in range(b.draw("room", "chairs")):
        p = foot.place(0.35, xlim, ylim)
        if p:
            _chair(
                b,
                p[0],
                p[1],
                b.u(0, 360),
                b.material("room", "furniture_material"),
                b.material("room", "leg_material"),
            )
    for _ in range(b.draw("room", "cabinets")):
        w, d, h = b.u(0.4, 1.4), b.u(0.35, 0.6), b.u(0.5, 2.0)
        x, y, yaw = _wall_slot(b, W, D, w, d)
        foot.discs.append((x, y, max(w, d) / 2))
        b.add(
            "box",
            (x, y, h / 2),
            (w, d, h),
            b.material("room", "furniture_material"),
            b.group("cabinet"),
            "cabinet",
            (0, 0, yaw),
            bevel_m=_r(b.u(0.005, 0.03)),
        )
    for _ in range(b.draw("room", "sofas")):
        _sofa(b, W, D, foot)
    for _ in range(b.draw("room", "shelves")):
        _shelf(b, W, D)
    for _ in range(b.draw("room", "lamps")):
        p = foot.place(0.2, xlim, ylim)
        if p:
            lg = b.group("lamp")
            h = b.u(1.3, 1.8)
            b.add(
                "cylinder",
                (p[0], p[1], 0.01),
                (0.3, 0.3, 0.02),
                b.material("room", "leg_material"),
                lg,
                "lamp_base",
            )
            b.add(
                "cylinder",
                (p[0], p[1], h / 2),
                (0.024, 0.024, h),
                b.material("room", "leg_material"),
                lg,
                "pole",
            )
            b.add(
                "cone",
                (p[0], p[1], h + 0.1),
                (0.35, 0.35, 0.25),
                b.material("room", "furniture_material"),
                lg,
                "lamp_shade",
            )
    return tops


def _room_wall_items(b: _Builder, W, D, H):
    """Wall mirrors and window panes."""
    for _ in range(b.draw("room", "mirrors")):
        w, h = b.u(0.4, 1.5), b.u(0.5, 1.8)
        x, y, yaw = _wall_slot(b, W, D, w, 0.02)
        b.add(
            "box",
            (x, y, b.u(h / 2 + 0.1, max(h / 2 + 0.1, H - h / 2 - 0.1))),
            (w, 0.02, h),
            b.material("room", "mirror_material"),
            b.group("mirror"),
            "mirror",
            (0, 0, yaw),
        )
    for _ in range(b.draw("room", "windows")):
        w, h = b.u(0.6, 2.0), b.u(0.6, 1.5)
        x, y, yaw = _wall_slot(b, W, D, w, 0.012)
        b.add(
            "box",
            (x, y, b.u(0.9 + h / 2, max(0.9 + h / 2, H - h / 2 - 0.05))),
            (w, 0.012, h),
            b.material("room", "window_material"),
            b.group("window"),
            "window",
            (0, 0, yaw),
        )


def _room_clutter(b: _Builder, W, D, foot: _Footprints, tops):
    """Loose objects on the table tops and the floor."""
    xlim, ylim = (-W / 2, W / 2), (-D / 2, D / 2)
    mesh_dir, mesh_p = b.draw("room", "mesh_dir"), b.draw("room", "mesh_probability")
    for _ in range(b.draw("room", "clutter")):
        size = b.draw("room", "clutter_size_m")
        mat = b.material("room", "clutter_material")
        if tops and b.rng.uniform() < 0.5:
            x, y, z, w, d, yaw = tops[int(b.rng.integers(len(tops)))]
            lx, ly = b.u(-w / 2 + size / 2, w / 2 - size / 2), b.u(-d / 2 + size / 2, d / 2 - size / 2)
            c, s = math.cos(math.radians(yaw)), math.sin(math.radians(yaw))
            b.primitive(
                (x + c * lx - s * ly, y + s * lx + c * ly, 0),
                size,
                mat,
                b.group("clutter"),
                "clutter",
                mesh_dir,
                mesh_p,
                on_surface_z=z,
                shapes=b.recipe.get("room", "clutter_shapes"),
            )
        else:
            p = foot.place(size * 0.75, xlim, ylim)
            if p:
                b.primitive(
                    (p[0], p[1], 0),
                    size,
                    mat,
                    b.group("clutter"),
                    "clutter",
                    mesh_dir,
                    mesh_p,
                    on_surface_z=0.0,
                    shapes=b.recipe.get("room", "clutter_shapes"),
                )


def _room_lights(b: _Builder, W, D, H) -> list[LightSpec]:
    """The sun (maybe) and the ceiling lights."""
    lights = _sun(b)
    n = b.draw("room", "ceiling_lights")
    for i in range(n):
        lights.append(
            LightSpec(
                kind="area",
                name=f"ceiling_light_{i}",
                location_m=_v((b.u(-W / 3, W / 3), b.u(-D / 3, D / 3), H - 0.02)),
                rotation_deg=(0.0, 0.0, 0.0),
                strength=_r(b.draw("room", "light_power_w")),
                color=(1.0, 0.95, 0.88),
                size_m=_r(b.u(0.3, 0.8)),
                nir_strength=_r(b.draw("room", "light_nir_intensity")),
            )
        )

    return lights


def _sofa(b: _Builder, W, D, foot: _Footprints):
    g = b.group("sofa")
    w, d = b.u(1.4, 2.2), b.u(0.8, 0.95)
    x, y, yaw = _wall_slot(b, W, D, w, d)
    foot.discs.append((x, y, max(w, d) / 2))
    mat = b.material("room", "furniture_material")
    c, s = math.cos(math.radians(yaw)), math.sin(math.radians(yaw))

    def at(lx, ly, z):  # local -y faces the room, +y is the wall
        return (x + c * lx - s * ly, y + s * lx + c * ly, z)

    seat_h, arm_w, back_d = b.u(0.38, 0.46), b.u(0.15, 0.25), b.u(0.18, 0.25)
    soft = {"bevel_m": _r(b.u(0.02, 0.05)), "subdivision": 1}
    b.add(
        "box",
        at(0, -back_d / 2, seat_h / 2),
        (w - 2 * arm_w, d - back_d, seat_h),
        mat,
        g,
        "sofa_seat",
        (0, 0, yaw),
        **soft,
    )
    back_h = b.u(0.75, 0.95)
    b.add(
        "box",
        at(0, d / 2 - back_d / 2, back_h / 2),
        (w, back_d, back_h),
        mat,
        g,
        "sofa_back",
        (0, 0, yaw),
        **soft,
    )
    arm_h = seat_h + b.u(0.15, 0.25)
    for sx in (-1, 1):
        b.add(
            "box",
            at(sx * (w / 2 - arm_w / 2), -back_d / 2, arm_h / 2),
            (arm_w, d - back_d, arm_h),
            mat,
            g,
            "sofa_arm",
            (0, 0, yaw),
            **soft,
        )


def _shelf(b: _Builder, W, D):
    g = b.group("shelf")
    w, d, h = b.u(0.6, 1.6), b.u(0.25, 0.45), b.u(1.0, 2.2)
    x, y, yaw = _wall_slot(b, W, D, w, d)
    mat = b.material("room", "shelf_material")
    c, s = math.cos(math.radians(yaw)), math.sin(math.radians(yaw))
    t = 0.02

    def at(lx, ly, z):
        return (x + c * lx - s * ly, y + s * lx + c * ly, z)

    for sx in (-1, 1):
        b.add("box", at(sx * (w / 2 - t / 2), 0, h / 2), (t, d, h), mat, g, "shelf_side", (0, 0, yaw))
    boards = int(b.rng.integers(3, 6))
    for k in range(boards):
        z = 0.05 + k * (h - 0.07) / (boards - 1)
        b.add("box", at(0, 0, z), (w - 2 * t, d, t), mat, g, "shelf_board", (0, 0, yaw))
        if k < boards - 1:
            gap = (h - 0.07) / (boards - 1) - t
            for _ in range(int(b.rng.integers(0, 4))):
                size = min(b.draw("room", "clutter_size_m"), gap * 0.9, d * 0.9)
                lx = b.u(-w / 2 + t + size / 2, w / 2 - t - size / 2) if w - 2 * t > size else 0.0
                b.primitive(
                    at(lx, b.u(-0.05, 0.05), 0),
                    size,
                    b.material("room", "clutter_material"),
                    g,
                    "shelf_item",
                    on_surface_z=z + t / 2,
                    shapes=b.recipe.get("room", "clutter_shapes"),
                )


def _street(b: _Builder):
    L, R = b.draw("street", "length_m"), b.draw("street", "road_width_m")
    S, kh = b.draw("street", "sidewalk_width_m"), b.draw("street", "kerb_height_m")
    _street_ground(b, L, R, S, kh)
    for side in (-1, 1):
        _street_buildings(b, side, L, R, S)
    lane_x = R / 4
    for _ in range(b.draw("street", "cars")):
        _car(b, float(b.rng.choice([-lane_x, lane_x])) + b.u(-0.4, 0.4), b.u(-L / 2 + 3, L / 2 - 3))
    poles = _street_poles(b, L, R, kh)
    _street_wires(b, poles)
    _street_signs(b, L, R, kh)
    _street_trees(b, L, R, S, kh)
    _street_people(b, L, R, S, kh)

    def pose(rng: np.random.Generator):
        x = rng.uniform(-R / 2 + 0.8, R / 2 - 0.8)
        y = rng.uniform(-L / 2 + 2, L / 2 - 2)
        z = b.recipe.draw("camera", "height_m", rng)
        # mostly look along the longer stretch of street ahead (not out of its end into the sky)
        ahead_plus_y = (y < 0) if rng.uniform() < 0.85 else (y >= 0)
        yaw = (90.0 if ahead_plus_y else 270.0) + rng.uniform(-20, 20)
        return (x, y, z), yaw

    return pose, _world(b), _sun(b)


def _street_ground(b: _Builder, L, R, S, kh) -> None:
    """Road (lane markings on its centre line), kerb stones and sidewalks on both sides."""
    g = "street"
    road = b.material("street", "road_material")
    # no texture offset: lane markings of an asphalt pattern run along the road's centre line
    b.add("box", (0, 0, -0.1), (R, L, 0.2), road, g, "road", uv_offset_m=(0.0, 0.0))
    sw_mat, kerb_mat = b.material("street", "sidewalk_material"), b.material("street", "kerb_material")
    kw = min(b.draw("street", "kerb_width_m"), S * 0.5)
    for side in (-1, 1):
        b.add(
            "box",
            (side * (R / 2 + kw + (S - kw) / 2), 0, (kh - 0.2) / 2),
            (S - kw, L, kh + 0.2),
            sw_mat,
            g,
            "sidewalk",
        )
        b.add(
            "box",
            (side * (R / 2 + kw / 2), 0, (kh + 0.005 - 0.2) / 2),
            (kw, L, kh + 0.205),
            kerb_mat,
            g,
            "kerb",
            bevel_m=_r(min(0.02, kw * 0.2)),
        )


def _street_buildings(b: _Builder, side: int, L, R, S) -> None:
    """Buildings along one side of the street, each with a framed-window facade."""
    y = -L / 2
    for _ in range(b.draw("street", "buildings_per_side")):
        bw = b.u(6.0, 20.0)
        if y + bw > L / 2:
            break
        bh, bd = b.draw("street", "building_height_m"), b.draw("street", "building_depth_m")
        gap = b.u(0.0, 3.0)
        cx, cy = side * (R / 2 + S + bd / 2 + b.u(0.0, 2.0)), y + bw / 2
        bg = b.group("building")
        b.add("box", (cx, cy, bh / 2), (bd, bw, bh), b.material("street", "building_material"), bg, "facade")
        _facade(b, bg, side, cx - side * bd / 2, cy, bw, bh)
        y += bw + gap


def _facade(b: _Builder, bg: str, side: int, face_x, cy, bw, bh) -> None:
    """Windows on a floor grid of the facade plane x = ``face_x`` (the street is at -side): each a
    glass pane 6 mm off the facade, set back behind a protruding frame (jambs and head), and a sill
    that stands out further (5 boxes; a tinted glass class darkens the wall seen through it);
    balconies (slab + parapet) under some upper-floor windows."""
    floor_h = b.u(2.8, 3.6)
    ww, wh = b.u(0.8, 1.8), b.u(1.1, min(2.0, floor_h - 0.7))
    cols, floors = max(int((bw - 1.0) // (ww + 0.8)), 1), max(int((bh - 0.5) // floor_h), 1)
    slots = cols * floors
    n = min(b.draw("street", "windows_per_building"), slots)
    if n == 0:
        return
    chosen = sorted(int(k) for k in b.rng.choice(slots, size=n, replace=False))
    glass, frame = b.shared("street", "glass_material"), b.shared("street", "window_frame_material")
    ft, depth = b.u(0.05, 0.1), b.u(0.06, 0.14)  # frame bar width, how far the frame stands out
    balconies = b.rng.uniform() < b.draw("street", "balcony_probability")
    bal_mat = b.shared("street", "balcony_material") if balconies else 0
    pitch = bw / cols
    out = -side  # towards the street

    def x_at(d):  # a plane d metres in front of the facade
        return face_x + out * d

    for k in chosen:
        row, col = divmod(k, cols)
        yc, zc = cy - bw / 2 + pitch * (col + 0.5), floor_h * row + 0.9 + wh / 2
        b.add("box", (x_at(0.012), yc, zc), (0.012, ww, wh), glass, bg, "window")
        for dy, dz, sy, sz in (
            (-(ww + ft) / 2, ft / 2, ft, wh + ft),
            ((ww + ft) / 2, ft / 2, ft, wh + ft),
            (0.0, (wh + ft) / 2, ww, ft),
        ):
            b.add("box", (x_at(depth / 2), yc + dy, zc + dz), (depth, sy, sz), frame, bg, "window_frame")
        sill_d = depth + b.u(0.04, 0.1)  # the sill is the frame's bottom bar, standing out further
        b.add(
            "box",
            (x_at(sill_d / 2), yc, zc - wh / 2 - 0.025),
            (sill_d, ww + 2 * ft + 0.1, 0.05),
            frame,
            bg,
            "window_sill",
        )
        if balconies and row >= 1 and b.rng.uniform() < 0.5:
            _balcony(b, bg, x_at, yc, floor_h * row, ww + 1.0, bal_mat)


def _balcony(b: _Builder, bg: str, x_at, yc, z_floor, width, mat) -> None:
    """A balcony slab at floor height ``z_floor`` sticking out ``d`` from the facade, with a solid
    front parapet and two side parapets."""
    d, t, ph = b.u(0.8, 1.5), b.u(0.12, 0.2), b.u(0.9, 1.1)
    b.add("box", (x_at(d / 2), yc, z_floor - t / 2), (d, width, t), mat, bg, "balcony", bevel_m=0.01)
    pt = 0.05
    b.add("box", (x_at(d - pt / 2), yc, z_floor + ph / 2), (pt, width, ph), mat, bg, "balcony_parapet")
    for s in (-1, 1):
        b.add(
            "box",
            (x_at(d / 2), yc + s * (width / 2 - pt / 2), z_floor + ph / 2),
            (d - pt, pt, ph),
            mat,
            bg,
            "balcony_parapet",
        )


def _street_poles(b: _Builder, L, R, kh) -> dict[int, list[tuple[float, float, float]]]:
    """Poles on the sidewalk edge, some of them street lights (an arm over the road and a lamp
    head); returns the pole tops per side for the wires."""
    pr = b.draw("street", "pole_radius_m")
    poles: dict[int, list[tuple[float, float, float]]] = {-1: [], 1: []}
    for _ in range(b.draw("street", "poles")):
        side = int(b.rng.choice([-1, 1]))
        x, y, h = side * (R / 2 + 0.4), b.u(-L / 2 + 1, L / 2 - 1), b.u(4.5, 9.0)
        g, mat = b.group("pole"), b.material("street", "pole_material")
        b.add("cylinder", (x, y, kh + h / 2), (2 * pr, 2 * pr, h), mat, g, "pole")
        poles[side].append((x, y, kh + h))
        if b.rng.uniform() < b.draw("street", "street_light_probability"):
            arm = b.u(1.0, 2.5)
            ar = max(pr * 0.6, 0.02)
            b.add(
                "cylinder",
                (x - side * arm / 2, y, kh + h - 0.15),
                (2 * ar, 2 * ar, arm),
                mat,
                g,
                "light_arm",
                (0.0, 90.0, 0.0),
            )
            b.add(
                "box",
                (x - side * (arm - 0.1), y, kh + h - 0.25),
                (b.u(0.4, 0.7), b.u(0.2, 0.35), b.u(0.1, 0.18)),
                mat,
                g,
                "lamp_head",
                bevel_m=0.02,
            )
    return poles


def _street_wires(b: _Builder, poles) -> None:
    if not b.draw("street", "wires"):
        return
    wr = b.draw("street", "wire_radius_m")
    mat = b.material("street", "pole_material")
    for side in (-1, 1):
        ps = sorted(poles[side], key=lambda p: p[1])
        for (x0, y0, z0), (_x1, y1, z1) in zip(ps, ps[1:]):
            z = min(z0, z1) - 0.3
            length = abs(y1 - y0)
            if length > 0.1:
                b.add(
                    "cylinder",
                    (x0, (y0 + y1) / 2, z),
                    (2 * wr, 2 * wr, length),
                    mat,
                    b.group("wire"),
                    "wire",
                    (90.0, 0.0, 0.0),
                )


def _street_signs(b: _Builder, L, R, kh) -> None:
    """Sign posts near the kerb: a thin pole and a printed plate (square or round) facing the road."""
    for _ in range(b.draw("street", "signs")):
        side = int(b.rng.choice([-1, 1]))
        x, y, h = side * (R / 2 + 0.5), b.u(-L / 2 + 1, L / 2 - 1), b.u(2.0, 2.8)
        g = b.group("sign")
        b.add("cylinder", (x, y, kh + h / 2), (0.06, 0.06, h), b.shared("street", "pole_material"), g, "pole")
        plate, s = b.material("street", "sign_material"), b.u(0.5, 0.9)
        yaw = 90.0 if b.rng.uniform() < 0.5 else 0.0  # facing along the road or across it
        if b.rng.uniform() < 0.5:
            b.add("box", (x, y, kh + h - s / 2), (s, 0.02, s), plate, g, "sign", (0.0, 0.0, yaw))
        else:
            b.add("cylinder", (x, y, kh + h - s / 2), (s, s, 0.02), plate, g, "sign", (90.0, 0.0, yaw))


def _street_trees(b: _Builder, L, R, S, kh) -> None:
    """Trees on the sidewalks: a trunk and a canopy of several displaced blobs around its top."""
    for _ in range(b.draw("street", "trees")):
        side = int(b.rng.choice([-1, 1]))
        x, y = side * (R / 2 + S * b.u(0.5, 0.9)), b.u(-L / 2 + 2, L / 2 - 2)
        tg = b.group("tree")
        leaves, bark = b.material("street", "tree_material"), b.shared("street", "trunk_material")
        th, tr = b.u(2.0, 4.0), b.u(0.1, 0.2)
        b.add("cylinder", (x, y, kh + th / 2), (2 * tr, 2 * tr, th), bark, tg, "trunk")
        cs = b.u(2.0, 4.0)
        for k in range(b.draw("street", "canopy_parts")):
            part = cs * (b.u(0.7, 0.9) if k == 0 else b.u(0.45, 0.7))
            ang, rad = b.u(0, 2 * math.pi), 0.0 if k == 0 else cs * b.u(0.2, 0.4)
            b.add(
                "blob",
                (x + rad * math.cos(ang), y + rad * math.sin(ang), kh + th + cs * 0.3 + b.u(-0.2, 0.3) * cs),
                (part, part, part * b.u(0.7, 0.9)),
                leaves,
                tg,
                "canopy",
                displacement_m=_r(part * 0.08),
                displacement_seed=int(b.rng.integers(0, 2**31 - 1)),
            )


def _street_people(b: _Builder, L, R, S, kh) -> None:
    """Pedestrians on the sidewalks: legs, torso, arms (clothing), head (skin), standing upright."""
    for _ in range(b.draw("street", "pedestrians")):
        side = int(b.rng.choice([-1, 1]))
        x, y = side * (R / 2 + 0.3 + (S - 0.3) * b.u(0.2, 0.8)), b.u(-L / 2 + 2, L / 2 - 2)
        _person(b, x, y, kh)


def _person(b: _Builder, x, y, kh) -> None:
    """One pedestrian of height 1.5-1.95 m standing at (x, y) on ground height ``kh``."""
    g, yaw = b.group("person"), b.u(0, 360)
    c, s = math.cos(math.radians(yaw)), math.sin(math.radians(yaw))
    height = b.u(1.5, 1.95)
    legs, top = b.shared("street", "clothing_material"), b.material("street", "clothing_material")
    skin = b.material("street", "skin_material")
    leg_h, torso_h, head = height * 0.47, height * 0.33, height * 0.13
    sw, depth = height * b.u(0.2, 0.24), height * b.u(0.1, 0.13)

    def at(lx, ly, z):  # person-local x = forward, y = left
        return (x + c * lx - s * ly, y + s * lx + c * ly, kh + z)

    for sy in (-1, 1):
        b.add(
            "cylinder",
            at(0, sy * sw * 0.25, leg_h / 2),
            (depth * 0.9, depth * 0.9, leg_h),
            legs,
            g,
            "leg",
        )
        b.add(
            "cylinder",
            at(0, sy * (sw / 2 + 0.04), leg_h + torso_h * 0.55),
            (0.08, 0.08, torso_h * 1.05),
            top,
            g,
            "arm",
        )
    b.add(
        "box",
        at(0, 0, leg_h + torso_h / 2),
        (depth, sw, torso_h),
        top,
        g,
        "torso",
        (0, 0, yaw),
        bevel_m=_r(depth * 0.3),
    )
    b.add(
        "sphere",
        at(0, 0, leg_h + torso_h + head * 0.6),
        (head * 0.8, head * 0.75, head),
        skin,
        g,
        "head",
        (0, 0, yaw),
    )


def _car(b: _Builder, x, y):
    g = b.group("car")
    yaw = 90.0 + (180.0 if b.rng.uniform() < 0.5 else 0.0) + b.u(-4, 4)
    length, width, body_h = b.u(3.8, 4.8), b.u(1.65, 1.9), b.u(0.6, 0.8)
    clearance, wheel_r = 0.18, b.u(0.3, 0.36)
    c, s = math.cos(math.radians(yaw)), math.sin(math.radians(yaw))

    def at(lx, ly, z):  # car-local x = forward, y = left
        return (x + c * lx - s * ly, y + s * lx + c * ly, z)

    body = b.material("street", "car_material")
    b.add(
        "box",
        at(0, 0, clearance + body_h / 2),
        (length, width, body_h),
        body,
        g,
        "car_body",
        (0, 0, yaw),
        bevel_m=_r(b.u(0.05, 0.12)),
        subdivision=0,
    )
    cab_l, cab_h = length * b.u(0.45, 0.6), b.u(0.45, 0.6)
    cab_z = clearance + body_h + cab_h / 2
    b.add(
        "box",
        at(-0.1, 0, cab_z),
        (cab_l, width * 0.9, cab_h),
        body,
        g,
        "car_cabin",
        (0, 0, yaw),
        bevel_m=_r(b.u(0.03, 0.08)),
    )
    glass = b.shared("street", "glass_material")
    for side in (-1, 1):
        b.add(
            "box",
            at(-0.1, side * width * 0.455, cab_z),
            (cab_l * 0.85, 0.02, cab_h * 0.75),
            glass,
            g,
            "car_window",
            (0, 0, yaw),
        )
    for end, role in ((1, "windscreen"), (-1, "rear_window")):
        b.add(
            "box",
            at(-0.1 + end * (cab_l / 2 + 0.005), 0, cab_z),
            (0.02, width * 0.8, cab_h * 0.75),
            glass,
            g,
            role,
            (0, 0, yaw),
        )
    _wheels(b, g, at, yaw, length, width, wheel_r)


def _wheels(b: _Builder, g: str, at, yaw, length, width, wheel_r) -> None:
    """Four wheels: a dark rubber tyre (0.2 m wide, flush with the body side) and a metal rim
    disc (60 % of the tyre's diameter) standing 1.5 cm out of it."""
    tyre, rim = b.shared("street", "tyre_material"), b.shared("street", "rim_material")
    tw = 0.2
    for lx in (length * 0.32, -length * 0.32):
        for side in (-1, 1):
            ly = side * (width / 2 - tw / 2 - 0.01)
            b.add(
                "cylinder",
                at(lx, ly, wheel_r),
                (2 * wheel_r, 2 * wheel_r, tw),
                tyre,
                g,
                "wheel",
                (90.0, 0.0, yaw),
            )
            b.add(
                "cylinder",
                at(lx, ly + side * (tw / 2 + 0.0075), wheel_r),
                (1.2 * wheel_r, 1.2 * wheel_r, 0.015),
                rim,
                g,
                "rim",
                (90.0, 0.0, yaw),
            )


def _tabletop(b: _Builder):
    tw, td = b.draw("tabletop", "table_width_m"), b.draw("tabletop", "table_depth_m")
    top = b.u(0.70, 0.78)
    g = "table"
    wall_mat = b.material("tabletop", "wall_material")
    b.add("box", (0, 0, -0.05), (8.0, 8.0, 0.1), wall_mat, g, "floor")
    b.add(
        "box",
        (0, 0, top - 0.02),
        (tw, td, 0.04),
        b.material("tabletop", "table_material"),
        g,
        "table_top",
        bevel_m=0.004,
    )
    for sx in (-1, 1):
        for sy in (-1, 1):
            b.add(
                "cylinder",
                (sx * (tw / 2 - 0.05), sy * (td / 2 - 0.05), (top - 0.04) / 2),
                (0.05, 0.05, top - 0.04),
                wall_mat,
                g,
                "leg",
            )
    if b.draw("tabletop", "back_wall"):
        b.add("box", (0, td / 2 + b.u(0.05, 0.5) + 0.05, 1.5), (8.0, 0.1, 3.0), wall_mat, g, "wall")
    foot = _Footprints(b.rng)
    xlim, ylim = (-tw / 2, tw / 2), (-td / 2, td / 2)
    mesh_dir, mesh_p = b.draw("tabletop", "mesh_dir"), b.draw("tabletop", "mesh_probability")
    centres = []
    for _ in range(b.draw("tabletop", "objects")):
        size = b.draw("tabletop", "object_size_m")
        p = foot.place(size * 0.72, xlim, ylim)
        if p:
            o = b.primitive(
                (p[0], p[1], 0),
                size,
                b.material("tabletop", "object_material"),
                b.group("object"),
                "object",
                mesh_dir,
                mesh_p,
                on_surface_z=top,
                shapes=b.recipe.get("tabletop", "object_shapes"),
            )
            centres.append(o.location_m)
    for _ in range(b.draw("tabletop", "thin_objects")):
        length, r = b.u(0.08, 0.3), b.u(0.001, 0.005)
        x, y = b.u(-tw / 2 + 0.15, tw / 2 - 0.15), b.u(-td / 2 + 0.15, td / 2 - 0.15)
        b.add(
            "cylinder",
            (x, y, top + r),
            (2 * r, 2 * r, length),
            b.material("tabletop", "object_material"),
            b.group("thin"),
            "thin",
            (0.0, 90.0, b.u(0, 180)),
        )

    def pose(rng: np.random.Generator):
        if centres and rng.uniform() < 0.7:
            tx, ty, tz = centres[int(rng.integers(len(centres)))]
        else:
            tx, ty, tz = rng.uniform(-tw / 3, tw / 3), rng.uniform(-td / 3, td / 3), top
        dist = b.recipe.draw("camera", "distance_m", rng)
        pitch = math.radians(b.recipe.draw("camera", "pitch_deg", rng))
        yaw = rng.uniform(45.0, 135.0)  # looking towards +y (the wall), from the front half
        f = np.array(
            [
                math.cos(pitch) * math.cos(math.radians(yaw)),
                math.cos(pitch) * math.sin(math.radians(yaw)),
                math.sin(pitch),
            ]
        )
        pos = np.array([tx, ty, tz]) - dist * f
        return tuple(pos), yaw, math.degrees(pitch)

    return (
        pose,
        _world(b),
        _sun(b)
        + [
            LightSpec(
                kind="point",
                name="lamp",
                location_m=_v((b.u(-0.5, 0.5), b.u(-0.8, 0.0), top + b.u(0.8, 1.5))),
                rotation_deg=(0.0, 0.0, 0.0),
                strength=_r(b.draw("tabletop", "lamp_power_w")),
                color=(1.0, 0.95, 0.9),
                size_m=0.05,
                nir_strength=_r(b.draw("tabletop", "lamp_nir_intensity")),
            )
        ],
    )


# --------------------------------------------------------------------------- camera


def look_rotation(yaw_deg: float, pitch_deg: float, roll_deg: float) -> np.ndarray:
    """World-from-camera rotation (OpenCV axes) for a forward direction given by yaw (from +x, about
    +z) and pitch (elevation), rolled by ``roll_deg`` about the optical axis; world z is up."""
    yaw, pitch, roll = (math.radians(a) for a in (yaw_deg, pitch_deg, roll_deg))
    f = np.array([math.cos(pitch) * math.cos(yaw), math.cos(pitch) * math.sin(yaw), math.sin(pitch)])
    right = np.cross(f, [0.0, 0.0, 1.0])
    right /= np.linalg.norm(right)
    down = np.cross(f, right)
    cr, sr = math.cos(roll), math.sin(roll)
    x = cr * right + sr * down
    y = -sr * right + cr * down
    return np.stack([x, y, f], axis=1)


def _sample_camera(recipe: Recipe, objects, pose_sampler, rng: np.random.Generator):
    cam = recipe.sections["camera"]
    boxes = _object_boxes(objects)
    width, height = cam["width"].sample(rng), cam["height"].sample(rng)
    clip_start, clip_end = cam["clip_start_m"].sample(rng), cam["clip_end_m"].sample(rng)
    min_clear = cam["min_clearance_m"].sample(rng)
    min_view = cam["min_view_distance_m"].sample(rng)
    max_blocked = cam["max_blocked_fraction"].sample(rng)
    attempts = cam["max_attempts"].sample(rng)
    for attempt in range(1, attempts + 1):
        hfov = cam["hfov_deg"].sample(rng)
        pose = pose_sampler(rng)
        if len(pose) == 3:  # pose sampler fixed the pitch (look-at cameras)
            pos, yaw, pitch = pose
        else:
            (pos, yaw), pitch = pose, cam["pitch_deg"].sample(rng)
        roll = cam["roll_deg"].sample(rng) if isinstance(cam["roll_deg"], Dist) else 0.0
        R = look_rotation(yaw, pitch, roll)
        pos = np.asarray(pos, dtype=np.float64)
        if _min_box_distance(pos, boxes) < min_clear:
            continue
        vfov = 2 * math.degrees(math.atan(math.tan(math.radians(hfov) / 2) * height / width))
        if _blocked_fraction(pos, R, hfov, vfov, boxes, min_view) > max_blocked:
            continue
        M = np.eye(4)
        M[:3, :3], M[:3, 3] = R, pos
        return CameraSpec(
            width=int(width),
            height=int(height),
            hfov_deg=_r(hfov),
            world_from_camera=tuple(_v(row) for row in M),
            clip_start_m=_r(clip_start),
            clip_end_m=_r(clip_end),
        ), attempt
    raise SamplingError(
        f"{recipe.path}: no valid camera pose in {attempts} attempts "
        "(camera.min_clearance_m / min_view_distance_m / max_blocked_fraction too strict?)"
    )


def _object_boxes(objects):
    """Arrays (N,3) centres, (N,3,3) rotations (columns = local axes), (N,3) half extents."""
    if not objects:
        return np.zeros((0, 3)), np.zeros((0, 3, 3)), np.zeros((0, 3))
    c = np.array([o.location_m for o in objects], dtype=np.float64)
    R = np.array([rotation_matrix_deg(o.rotation_deg) for o in objects], dtype=np.float64)
    h = np.array([o.size_m for o in objects], dtype=np.float64) / 2.0
    h[[o.shape == "plane" for o in objects], 2] = 0.0
    return c, R, h


def _min_box_distance(p: np.ndarray, boxes) -> float:
    c, R, h = boxes
    if len(c) == 0:
        return math.inf
    local = np.einsum("nji,nj->ni", R, p[None, :] - c)  # R^T (p - c)
    d = np.maximum(np.abs(local) - h, 0.0)
    return float(np.sqrt((d**2).sum(axis=1)).min())


def ray_box_hits(origin: np.ndarray, dirs: np.ndarray, boxes) -> np.ndarray:
    """Nearest hit distance along each unit ray (K,3) against oriented boxes; inf where none.

    A ray starting inside a box reports 0 for it (the camera is inside geometry)."""
    c, R, h = boxes
    if len(c) == 0:
        return np.full(len(dirs), np.inf)
    o_local = np.einsum("nji,nj->ni", R, origin[None, :] - c)  # (N,3)
    d_local = np.einsum("nji,kj->kni", R, dirs)  # (K,N,3)
    with np.errstate(divide="ignore", invalid="ignore"):
        inv = 1.0 / d_local
        t1 = (-h[None] - o_local[None]) * inv
        t2 = (h[None] - o_local[None]) * inv
    parallel = np.abs(d_local) < 1e-12
    outside = np.abs(o_local[None]) > h[None]
    t_lo = np.where(parallel, np.where(outside, np.inf, -np.inf), np.minimum(t1, t2))
    t_hi = np.where(parallel, np.where(outside, -np.inf, np.inf), np.maximum(t1, t2))
    t_near, t_far = np.nanmax(t_lo, axis=2), np.nanmin(t_hi, axis=2)
    hit = (t_near <= t_far) & (t_far >= 0)
    t = np.where(hit, np.maximum(t_near, 0.0), np.inf)
    return t.min(axis=1)


def _blocked_fraction(pos, R, hfov, vfov, boxes, min_view) -> float:
    if min_view <= 0:
        return 0.0
    tx = np.tan(np.radians(hfov) / 2) * np.linspace(-0.9, 0.9, 9)
    ty = np.tan(np.radians(vfov) / 2) * np.linspace(-0.9, 0.9, 7)
    gx, gy = np.meshgrid(tx, ty)
    d_cam = np.stack([gx.ravel(), gy.ravel(), np.ones(gx.size)], axis=1)
    d_cam /= np.linalg.norm(d_cam, axis=1, keepdims=True)
    t = ray_box_hits(pos, d_cam @ R.T, boxes)
    return float((t < min_view).mean())
