"""``sample(recipe, seed, index) -> SceneSpec``: deterministic scene sampling, plain numpy.

Per frame, ``SeedSequence(seed, spawn_key=(index,))`` spawns four streams: one for the layout and
materials, one for the camera, so that rejected camera poses never change the scene, and one for
the procedural textures (pattern family and parameters, texture offsets), so that texturing a
recipe's materials leaves its layout unchanged. A fourth stream draws the user assets of
``[assets]`` (environment map, model placement and the models' materials), so that adding a
library leaves the rest of the scene as it was. The entropy
and spawn key are stored in the spec (``frame_entropy``). No global RNG is used anywhere.

Camera poses are rejected when the camera is closer than ``camera.min_clearance_m`` to any
object's oriented bounding box, or when more than ``camera.max_blocked_fraction`` of a 9x7 grid
of test rays through the field of view hits an object box closer than
``camera.min_view_distance_m`` (the view is blocked at very close range).
"""

from __future__ import annotations

import dataclasses
import math
from pathlib import Path

import numpy as np

from frameio.lens import fold_problem
from scenes.assets import MODEL_CATEGORIES, file_record
from scenes.materials import (
    IMAGE_PATTERN,
    TEXTURE_SIZE_M,
    sample_pattern,
    texture_family,
    texture_nir_relation,
)
from scenes.recipe import PRIMITIVES, Dist, Recipe, RecipeError, load_recipe
from scenes.spec import (
    SPEC_VERSION,
    AssetSpec,
    CameraSpec,
    LightSpec,
    MaterialSpec,
    ObjectSpec,
    PhotoSpec,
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
    # Streams 4 and 5 (lens/photo, user assets): spawn(5) leaves the first three as spawn(3) made them.
    layout_ss, camera_ss, texture_ss, lens_ss, asset_ss = ss.spawn(5)
    hdri_ss, model_ss = asset_ss.spawn(2)
    rng = np.random.default_rng(layout_ss)
    b = _Builder(recipe, rng, np.random.default_rng(texture_ss), np.random.default_rng(model_ss))
    generator = {
        "room": _room,
        "office": _office,
        "kitchen": _kitchen,
        "street": _street,
        "tabletop": _tabletop,
    }[recipe.layout]
    pose_sampler, world, lights = generator(b)
    world = _hdri(b, world, np.random.default_rng(hdri_ss))
    camera, attempts = _sample_camera(recipe, b.objects, pose_sampler, np.random.default_rng(camera_ss))
    camera, photo = _sample_lens_photo(recipe, camera, np.random.default_rng(lens_ss))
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
        photo=photo,
        assets=tuple(AssetSpec(**file_record(*key)) for key in sorted(b.asset_files, key=lambda k: k[1:])),
    )


def _sample_lens_photo(recipe: Recipe, camera: CameraSpec, rng: np.random.Generator):
    """Lens distortion and the photo pipeline, from their own stream (so that turning them on
    changes neither the scene nor the camera pose). Constant fields draw no random numbers."""
    cam = recipe.sections["camera"]
    coeffs = tuple(_r(cam[k].sample(rng)) for k in ("k1", "k2", "p1", "p2", "k3"))
    problem = fold_problem(coeffs, camera.K(), camera.width, camera.height)
    if problem:
        raise SamplingError(f"{recipe.path}: camera.k1..k3/p1/p2 drew {coeffs}: {problem}")
    camera = dataclasses.replace(camera, distortion=coeffs)
    ph = recipe.sections["photo"]
    jpeg = bool(ph["jpeg"])
    photo = PhotoSpec(
        auto_exposure=bool(ph["auto_exposure"]),
        exposure_metering=ph["exposure_metering"],
        exposure_percentile=_r(ph["exposure_percentile"].sample(rng)),
        exposure_target=_r(ph["exposure_target"].sample(rng)),
        exposure_compensation_ev=_r(ph["exposure_compensation_ev"].sample(rng)),
        exposure_max_ev=_r(ph["exposure_max_ev"].sample(rng)),
        noise_shot=_r(ph["noise_shot"].sample(rng)),
        noise_read=_r(ph["noise_read"].sample(rng)),
        white_balance_kelvin=_r(ph["white_balance_kelvin"].sample(rng)),
        jpeg_quality=int(ph["jpeg_quality"].sample(rng)) if jpeg else 0,
    )
    if photo.noise_shot > 0 or photo.noise_read > 0:
        photo = dataclasses.replace(photo, noise_seed=int(rng.integers(0, 2**31 - 1)))
    return camera, photo


# --------------------------------------------------------------------------- building blocks


def _r(x: float) -> float:
    """Round to 1e-9 so that specs print compactly and compare exactly after a JSON round trip."""
    return float(round(float(x), 9))


def _v(xs) -> tuple[float, ...]:
    return tuple(_r(x) for x in xs)


class _Builder:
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
        lib = self.recipe.assets
        if lib.textures and values["transmission"] < 0.5 and values["metallic"] < 0.5:
            if trng.uniform() < self.recipe.draw("assets", "texture_probability", trng):
                pattern = self._image_texture(trng, values)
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
            "pattern_scale_m": _r(size),
            "pattern_period_m": _r(size),
            "bump": 1.0 if normal or ts.map("displacement") else 0.0,
            "texture_color": str(root / ts.map("color")),
            "texture_roughness": str(root / ts.map("roughness")) if ts.map("roughness") else "",
            "texture_normal": str(root / normal) if normal else "",
            "texture_normal_convention": ("gl" if ts.map("normal_gl") else "dx") if normal else "",
            "texture_displacement": str(root / ts.map("displacement")) if ts.map("displacement") else "",
            "texture_family": family,
            "texture_nir": (_r(a), _r(k)),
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


class _Frame:
    """The frame of one furniture composition: origin (x, y) on the floor, ``yaw`` degrees about z.
    Local -y is the front (it faces the room when the back stands against a wall), local x runs
    along the front; every part is placed in local coordinates, metres."""

    def __init__(self, b: _Builder, x: float, y: float, yaw: float, group: str):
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
            kw["bevel_m"] = _r(min(bevel, 0.25 * min(size)))
        return self.add("box", lx, ly, z, size, mat, role, **kw)


def _bevel(b: _Builder) -> float:
    """The edge bevel of this frame's furniture boxes (``room.bevel_m``), metres."""
    return _r(b.draw("room", "bevel_m"))


def _wall_slot(b: _Builder, W, D, width, depth, open_side: int = -1):
    """A position against a random wall (never the open side): (x, y, yaw), local -y facing the room."""
    side = int(b.rng.integers(4))
    if side == open_side:
        side = (side + 1 + int(b.rng.integers(3))) % 4
    length = W if side in (0, 1) else D
    a = b.u(-length / 2 + width / 2, length / 2 - width / 2) if length > width else 0.0
    return _wall_point(side, a, depth / 2 + 0.01, W, D)


def _wall_point(side: int, a: float, off: float, W: float, D: float):
    """(x, y, yaw) of the point ``off`` metres into the room from the inner face of wall ``side``
    (0: y = -D/2, 1: y = +D/2, 2: x = -W/2, 3: x = +W/2) at ``a`` along it (x for 0/1, y for 2/3);
    a composition there with that yaw has its back (+y) to the wall."""
    if side in (0, 1):
        return a, (-1 if side == 0 else 1) * (D / 2 - off), 180.0 if side == 0 else 0.0
    return (-1 if side == 2 else 1) * (W / 2 - off), a, 90.0 if side == 2 else -90.0


def _split_rect(lo_a, hi_a, lo_z, hi_z, holes):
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


class _Shell:
    """The sampled room shell: extents (metres), the open side (-1 = none) and the windows
    (side, centre along the wall, width, sill z, top z)."""

    def __init__(self, W, D, H, t, open_side, windows):
        self.W, self.D, self.H, self.t, self.open_side, self.windows = W, D, H, t, open_side, windows

    def sides(self) -> list[int]:
        return [k for k in range(4) if k != self.open_side]

    def length(self, side: int) -> float:
        return self.W if side in (0, 1) else self.D


def _room(b: _Builder):
    return _indoor(b, _room_contents)


_SHELL_GROUPS = ("room", "exterior")
_NOT_TARGETS = ("ceiling_lamp", "lamp_cord", "skirting", "rug", "curtain")


def _indoor(b: _Builder, contents):
    """Every indoor layout: the shell (walls with windows and the exterior behind them), the
    layout's ``contents(b, shell, foot) -> tops`` (the (x, y, z, w, d, yaw) surfaces clutter and
    user table-top models may stand on), the user models of ``[assets]``, decoration and lights;
    returns the generator triple (pose sampler, world, lights)."""
    shell = _room_shell(b)
    W, D, H = shell.W, shell.D, shell.H
    foot = _Footprints(b.rng)
    tops = contents(b, shell, foot)
    _asset_models(b, [(foot, (-W / 2, W / 2), (-D / 2, D / 2), 0.0)], tops)
    _room_decor(b, shell, foot)
    lights = _room_lights(b, shell)

    # one look-at point per composition (a bookcase of 60 books is one target, like a chair)
    members: dict[str, list] = {}
    for o in b.objects:
        if o.group not in _SHELL_GROUPS and o.role not in _NOT_TARGETS:
            members.setdefault(o.group, []).append(o.location_m)
    targets = [tuple(np.mean(locs, axis=0)) for locs in members.values()]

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


def _room_contents(b: _Builder, shell: _Shell, foot: _Footprints) -> list:
    """The ``room`` layout's furniture, wall mirrors and clutter."""
    tops = _room_furniture(b, shell, foot)
    _room_wall_items(b, shell)
    _room_clutter(b, shell.W, shell.D, foot, tops)
    return tops


def _room_shell(b: _Builder) -> _Shell:
    """Floor, ceiling and walls (one side open with ``open_side_probability``), windows cut into
    the walls, and the exterior seen through them."""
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
    # An open side (patio door, glass front) lets sunlight and sky in.
    open_side = int(b.rng.integers(4)) if b.rng.uniform() < b.draw("room", "open_side_probability") else -1
    shell = _Shell(W, D, H, t, open_side, [])
    _sample_windows(b, shell)
    for side in shell.sides():
        holes = [(a - w / 2, a + w / 2, z0, z1) for s, a, w, z0, z1 in shell.windows if s == side]
        _wall(b, shell, side, holes, wall_mat)
    for window in shell.windows:
        _window(b, shell, *window)
    _exterior(b, shell)
    return shell


def _sample_windows(b: _Builder, shell: _Shell) -> None:
    """Window openings on the closed walls, 0.25 m from the corners and 0.3 m apart."""
    sides = shell.sides()
    for _ in range(b.draw("room", "windows")):
        w, h = b.u(0.6, 2.0), b.u(0.6, 1.5)
        side = int(sides[int(b.rng.integers(len(sides)))])
        half = shell.length(side) / 2 - 0.25 - w / 2
        if half <= 0:
            continue
        a = b.u(-half, half)
        zc = b.u(0.9 + h / 2, max(0.9 + h / 2, shell.H - h / 2 - 0.1))
        if any(s == side and abs(a - a2) < (w + w2) / 2 + 0.3 for s, a2, w2, _, _ in shell.windows):
            continue
        shell.windows.append((side, a, w, zc - h / 2, min(zc + h / 2, shell.H - 0.05)))


def _wall(b: _Builder, shell: _Shell, side: int, holes, mat: int) -> None:
    """Wall ``side`` as boxes around its window ``holes`` (a0, a1, z0, z1); the pieces share one
    texture placement, so the wall's pattern runs on across them."""
    W, D, H, t = shell.W, shell.D, shell.H, shell.t
    along_y = side in (2, 3)  # walls 2/3 run along y, between the walls 0/1
    half = D / 2 if along_y else W / 2 + t
    off = _v(b.texture_rng.uniform(0.0, 100.0, size=2))
    normal = (-1 if side in (0, 2) else 1) * ((W if along_y else D) / 2 + t / 2)
    for a0, a1, z0, z1 in _split_rect(-half, half, 0.0, H, holes):
        a, z = (a0 + a1) / 2, (z0 + z1) / 2
        loc = (normal, a, z) if along_y else (a, normal, z)
        size = (t, a1 - a0, z1 - z0) if along_y else (a1 - a0, t, z1 - z0)
        b.add("box", loc, size, mat, "room", "wall", uv_offset_m=_v((off[0] + a, off[1] + z - H / 2)))


def _window(b: _Builder, shell: _Shell, side, a, w, z0, z1) -> None:
    """A window in its wall opening: frame, glass pane (in the wall's mid plane), optional
    mullion, an inner sill and, with ``curtain_probability``, two curtains."""
    t = shell.t
    f = _Frame(b, *_wall_point(side, a, -t / 2, shell.W, shell.D), b.group("window"))
    h, fw, fd = z1 - z0, b.u(0.04, 0.07), min(t, b.u(0.06, 0.1))
    frame = b.shared("room", "window_frame_material")
    bev = _bevel(b)
    for z in (z0 + fw / 2, z1 - fw / 2):
        f.box(0, 0, z, (w, fd, fw), frame, "window_frame", bev)
    for sx in (-1, 1):
        f.box(sx * (w / 2 - fw / 2), 0, (z0 + z1) / 2, (fw, fd, h - 2 * fw), frame, "window_frame", bev)
    if w > 1.2:  # two casements
        f.box(0, 0, (z0 + z1) / 2, (fw * 0.8, fd, h - 2 * fw), frame, "window_frame", bev)
    f.box(
        0, 0, (z0 + z1) / 2, (w - 2 * fw, 0.012, h - 2 * fw), b.material("room", "window_material"), "window"
    )
    sill_d = b.u(0.04, 0.2)
    f.box(0, -t / 2 - sill_d / 2, z0 - 0.015, (w + 0.1, sill_d, 0.03), frame, "window_sill", bev)
    if b.rng.uniform() < b.draw("room", "curtain_probability"):
        mat = b.shared("room", "curtain_material")
        top = min(z1 + 0.15, shell.H - 0.02)
        bottom = 0.02 if b.rng.uniform() < 0.6 else max(0.02, z0 - 0.1)
        for sx in (-1, 1):
            cw = b.u(0.25, 0.5) * w
            f.box(
                sx * (w / 2 + 0.1 - cw / 2),
                -t / 2 - 0.08,
                (top + bottom) / 2,
                (cw, 0.03, top - bottom),
                mat,
                "curtain",
                displacement_m=_r(b.u(0.02, 0.04)),
                displacement_seed=int(b.rng.integers(0, 2**31 - 1)),
            )


def _exterior(b: _Builder, shell: _Shell) -> None:
    """What the windows look out on: the ground around the room and, per wall with windows and
    with ``exterior_probability``, a facade across the street (else the sky shows)."""
    sides = sorted({w[0] for w in shell.windows})
    if not sides and shell.open_side < 0:
        return
    W, D, t = shell.W, shell.D, shell.t
    ground = b.material("room", "ground_material")
    b.add("box", (0, 0, -t - 0.11), (W + 200.0, D + 200.0, 0.2), ground, "exterior", "ground")
    for side in sides:
        if b.rng.uniform() >= b.draw("room", "exterior_probability"):
            continue
        dist = b.draw("room", "exterior_distance_m")
        depth, height = b.u(4.0, 12.0), b.u(6.0, 30.0)
        width = shell.length(side) + 4.0 * dist
        x, y, yaw = _wall_point(side, 0.0, -(t + dist + depth / 2), W, D)
        b.add(
            "box",
            (x, y, height / 2 - t - 0.01),
            (width, depth, height),
            b.shared("room", "exterior_material", 2),
            "exterior",
            "facade",
            (0.0, 0.0, yaw),
        )


def _room_decor(b: _Builder, shell: _Shell, foot: _Footprints) -> None:
    """Skirting boards, framed pictures, rugs and potted plants (``[room]`` decoration keys)."""
    W, D, H = shell.W, shell.D, shell.H
    if b.rng.uniform() < b.draw("room", "skirting_probability"):
        mat, sh, sd = b.material("room", "skirting_material"), b.draw("room", "skirting_height_m"), 0.015
        for side in shell.sides():
            f = _Frame(b, *_wall_point(side, 0.0, sd / 2, W, D), "room")
            f.box(0, 0, sh / 2, (shell.length(side), sd, sh), mat, "skirting", 0.003)
    for _ in range(b.draw("room", "pictures")):
        w, h = b.u(0.25, 1.2), b.u(0.25, 0.9)
        side = int(b.rng.choice(shell.sides()))
        half = shell.length(side) / 2 - w / 2 - 0.1
        a = b.u(-half, half) if half > 0 else 0.0
        if any(s == side and abs(a - a2) < (w + w2) / 2 + 0.05 for s, a2, w2, _, _ in shell.windows):
            continue
        fd, fw = b.u(0.015, 0.04), b.u(0.015, 0.07)
        f = _Frame(b, *_wall_point(side, a, fd / 2, W, D), b.group("picture"))
        z = b.u(min(1.0 + h / 2, H - h / 2 - 0.1), max(min(1.0 + h / 2, H - h / 2 - 0.1), H - h / 2 - 0.3))
        f.box(0, 0, z, (w, fd, h), b.shared("room", "window_frame_material", 2), "picture_frame", _bevel(b))
        art = (w - 2 * fw, 0.004, h - 2 * fw)
        f.box(0, -fd / 2 - 0.001, z, art, b.shared("room", "picture_material", 3), "picture")
    for _ in range(b.draw("room", "rugs")):
        w, d, th = b.u(1.0, min(3.0, W * 0.7)), b.u(0.7, min(2.2, D * 0.7)), b.u(0.006, 0.015)
        x, y = b.u(-W / 2 + w / 2, W / 2 - w / 2), b.u(-D / 2 + d / 2, D / 2 - d / 2)
        yaw = float(b.rng.choice([0.0, 90.0])) + b.u(-8.0, 8.0)
        b.add(
            "box",
            (x, y, th / 2),
            (w, d, th),
            b.shared("room", "rug_material"),
            b.group("rug"),
            "rug",
            (0.0, 0.0, yaw),
            bevel_m=_r(th * 0.4),
        )
    for _ in range(b.draw("room", "plants")):
        _plant(b, shell, foot)


def _plant(b: _Builder, shell: _Shell, foot: _Footprints) -> None:
    """A pot on the floor with a stem and one to three displaced foliage blobs."""
    r = b.u(0.1, 0.25)
    p = foot.place(r * 1.6, (-shell.W / 2, shell.W / 2), (-shell.D / 2, shell.D / 2))
    if not p:
        return
    g = b.group("plant")
    ph = b.u(0.2, 0.5)
    b.add(
        "cylinder",
        (p[0], p[1], ph / 2),
        (2 * r, 2 * r, ph),
        b.shared("room", "pot_material", 2),
        g,
        "pot",
        bevel_m=0.004,
    )
    leaves = b.shared("room", "plant_material")
    stem_h = b.u(0.05, 0.9)
    b.add("cylinder", (p[0], p[1], ph + stem_h / 2), (0.02, 0.02, stem_h), leaves, g, "stem")
    for _ in range(int(b.rng.integers(1, 4))):
        s = r * b.u(1.3, 2.6)
        lx, ly = b.u(-r, r) * 0.6, b.u(-r, r) * 0.6
        b.add(
            "blob",
            (p[0] + lx, p[1] + ly, ph + stem_h + s * b.u(0.1, 0.4)),
            (s, s * b.u(0.7, 1.0), s * b.u(0.6, 1.1)),
            leaves,
            g,
            "foliage",
            (0.0, 0.0, b.u(0, 360)),
            subdivision=1,
            displacement_m=_r(s * b.u(0.08, 0.18)),
            displacement_seed=int(b.rng.integers(0, 2**31 - 1)),
        )


def _room_lights(b: _Builder, shell: _Shell) -> list[LightSpec]:
    """The sun (maybe) and the ceiling lights, each with a fixture (flush disc, square panel or
    pendant shade on a cord) with ``lamp_fixture_probability``; the light sits just below it."""
    W, D, H = shell.W, shell.D, shell.H
    lights = _sun(b)
    for i in range(b.draw("room", "ceiling_lights")):
        x, y, z = b.u(-W / 3, W / 3), b.u(-D / 3, D / 3), H - 0.02
        size = b.u(0.3, 0.8)
        if b.rng.uniform() < b.draw("room", "lamp_fixture_probability"):
            g, mat = b.group("ceiling_lamp"), b.shared("room", "lamp_fixture_material")
            kind = int(b.rng.integers(3))
            if kind == 0:  # flush disc
                b.add(
                    "cylinder",
                    (x, y, H - 0.03),
                    (size + 0.1, size + 0.1, 0.06),
                    mat,
                    g,
                    "ceiling_lamp",
                    bevel_m=0.01,
                )
                z = H - 0.08
            elif kind == 1:  # square panel
                b.add(
                    "box",
                    (x, y, H - 0.02),
                    (size + 0.05, size + 0.05, 0.04),
                    mat,
                    g,
                    "ceiling_lamp",
                    bevel_m=0.005,
                )
                z = H - 0.06
            else:  # pendant: cord and a shade
                drop, sd, sh = b.u(0.2, max(0.25, H - 2.3)), b.u(0.2, 0.5), b.u(0.12, 0.3)
                b.add("cylinder", (x, y, H - drop / 2), (0.008, 0.008, drop), mat, g, "lamp_cord")
                shape = "cone" if b.rng.uniform() < 0.5 else "cylinder"
                b.add(shape, (x, y, H - drop - sh / 2), (sd, sd, sh), mat, g, "ceiling_lamp")
                z, size = H - drop - sh - 0.04, 0.8 * sd
        lights.append(
            LightSpec(
                kind="area",
                name=f"ceiling_light_{i}",
                location_m=_v((x, y, z)),
                rotation_deg=(0.0, 0.0, 0.0),
                strength=_r(b.draw("room", "light_power_w")),
                color=(1.0, 0.95, 0.88),
                size_m=_r(size),
                nir_strength=_r(b.draw("room", "light_nir_intensity")),
            )
        )
    return lights


# --------------------------------------------------------------------------- furniture with parts


def _fronts(b: _Builder, f: _Frame, w, h, z0, front_y, mat, handle_mat, kind: str) -> None:
    """Doors or drawers covering the front of a carcass (width ``w``, height ``h`` from ``z0``;
    front face at local y = ``front_y``), each with a handle: bar pulls or knobs. ``kind``:
    ``doors`` (1 or 2 leaves), ``drawers`` (2-5 rows) or ``mixed`` (a drawer above doors)."""
    gap, ft, bev = 0.003, 0.018, _bevel(b)
    y = front_y - ft / 2
    hy = front_y - ft - 0.011
    knob = b.rng.uniform() < 0.25
    hl = b.u(0.08, min(0.3, 0.6 * w))
    rows = []  # (z bottom, height, is drawer)
    if kind == "drawers":
        n = int(b.rng.integers(2, 6))
        rows = [(z0 + k * h / n, h / n, True) for k in range(n)]
    elif kind == "mixed" and h > 0.5:
        dh = b.u(0.14, 0.22)
        rows = [(z0, h - dh, False), (z0 + h - dh, dh, True)]
    else:
        rows = [(z0, h, False)]
    for zb, rh, drawer in rows:
        leaves = 1 if drawer or w < 0.55 else 2
        lw = w / leaves
        for k in range(leaves):
            lx = -w / 2 + lw * (k + 0.5)
            f.box(lx, y, zb + rh / 2, (lw - gap, ft, rh - gap), mat, "drawer" if drawer else "door", bev)
            if drawer:
                hx, hz, hs = lx, zb + rh * (0.5 if rh < 0.3 else 0.8), (min(hl, lw * 0.6), 0.022, 0.012)
            else:  # a vertical pull at the opening edge, near the top (base) or bottom (wall units)
                hs = (0.012, 0.022, min(hl, rh * 0.6))
                hx = lx + (1 if k == 0 else -1) * (lw / 2 - 0.05)
                hz = (
                    zb + rh / 2
                    if rh < 0.3
                    else zb + rh - 0.1 - hs[2] / 2
                    if zb < 1.0
                    else zb + 0.1 + hs[2] / 2
                )
            if knob:
                f.add("cylinder", hx, hy, hz, (0.025, 0.025, 0.022), handle_mat, "handle", (90.0, 0.0, 0.0))
            else:
                f.box(hx, hy, hz, hs, handle_mat, "handle", 0.002)


def _cabinet(b: _Builder, f: _Frame, w, d, h, mat, handle_mat, kind: str, z0: float = 0.0) -> None:
    """A closed cabinet: bevelled body (its back at local y = +d/2) with fronts (see _fronts)."""
    body_d = d - 0.018
    f.box(0, d / 2 - body_d / 2, z0 + h / 2, (w, body_d, h), mat, "cabinet", _bevel(b))
    _fronts(b, f, w - 0.006, h - 0.006, z0 + 0.003, d / 2 - body_d, mat, handle_mat, kind)


def _shelf_fill(b: _Builder, f: _Frame, x0, x1, z, gap, d, books, item_mat, shapes) -> None:
    """Books (spines of varied height, thickness and colour from the ``books`` materials), storage
    boxes and the odd ornament (``item_mat``) along one shelf board from local x0 to x1, standing on ``z``."""
    x = x0 + b.u(0.0, 0.1)
    end = x0 + (x1 - x0) * b.u(0.3, 0.95)
    while x < end - 0.02:
        r = b.rng.uniform()
        if r < 0.78:  # a run of books
            for _ in range(int(b.rng.integers(3, 12))):
                th = b.u(0.02, 0.06)
                if x + th > x1:
                    break
                bh, bd = min(gap * 0.95, b.u(0.15, 0.38)), d * b.u(0.6, 0.95)
                mat = books[int(b.rng.integers(len(books)))]
                f.box(x + th / 2, d / 2 - bd / 2 - 0.01, z + bh / 2, (th, bd, bh), mat, "book", 0.0015)
                x += th + b.u(0.0, 0.003)
        elif r < 0.92:  # a storage box / binder box
            bw, bh, bd = b.u(0.12, 0.35), gap * b.u(0.5, 0.9), d * b.u(0.7, 0.95)
            if x + bw <= x1:
                f.box(
                    x + bw / 2,
                    d / 2 - bd / 2 - 0.01,
                    z + bh / 2,
                    (bw, bd, bh),
                    item_mat,
                    "storage_box",
                    0.004,
                )
            x += bw + b.u(0.01, 0.05)
        else:  # an ornament
            size = min(b.u(0.06, 0.2), gap * 0.9, d * 0.9)
            if x + size <= x1:
                b.primitive(
                    f.at(x + size / 2, 0.0, 0),
                    size,
                    item_mat,
                    f.g,
                    "shelf_item",
                    on_surface_z=z,
                    shapes=shapes,
                )
            x += size + b.u(0.02, 0.1)
        x += b.u(0.0, 0.15) if b.rng.uniform() < 0.3 else 0.0


def _shelf(b: _Builder, shell: _Shell, mat, book_section: tuple[str, str], item_mat, shapes) -> None:
    """A bookcase against a wall: sides, top, optional back, boards filled with books and boxes
    (``book_section``: the (section, key) of the book material class, 2-5 instances per shelf)."""
    w, d, h = b.u(0.6, 1.6), b.u(0.25, 0.45), b.u(1.0, min(2.2, shell.H - 0.1))
    f = _Frame(b, *_wall_slot(b, shell.W, shell.D, w, d, shell.open_side), b.group("shelf"))
    t, bev = 0.02, _bevel(b)
    for sx in (-1, 1):
        f.box(sx * (w / 2 - t / 2), 0, h / 2, (t, d, h), mat, "shelf_side", bev)
    if b.rng.uniform() < 0.5:
        f.box(0, d / 2 - 0.004, h / 2, (w - 2 * t, 0.008, h), mat, "shelf_back")
    books = sorted({b.shared(*book_section, n=4) for _ in range(int(b.rng.integers(2, 6)))})
    boards = int(b.rng.integers(3, 6))
    step = (h - t) / (boards - 1)
    for k in range(boards):
        z = t / 2 + k * step
        f.box(0, 0, z, (w - 2 * t, d, t), mat, "shelf_board", bev)
        if k < boards - 1:
            _shelf_fill(b, f, -w / 2 + t, w / 2 - t, z + t / 2, step - t, d, books, item_mat, shapes)


def _room_furniture(b: _Builder, shell: _Shell, foot: _Footprints):
    """Tables, chairs, cabinets, sofas, beds, desks, shelves and floor lamps; returns the table
    and desk tops (x, y, z, w, d, yaw) that clutter may be put on."""
    W, D = shell.W, shell.D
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
                b.shared("room", "furniture_material", 2),
                b.shared("room", "leg_material", 2),
            )
    for _ in range(b.draw("room", "cabinets")):
        w, d, h = b.u(0.4, 1.4), b.u(0.35, 0.6), b.u(0.5, 2.0)
        x, y, yaw = _wall_slot(b, W, D, w, d, shell.open_side)
        foot.discs.append((x, y, max(w, d) / 2))
        kind = str(b.rng.choice(["doors", "drawers", "mixed"]))
        mat, handle = b.material("room", "furniture_material"), b.shared("room", "handle_material")
        _cabinet(b, _Frame(b, x, y, yaw, b.group("cabinet")), w, d, h, mat, handle, kind)
    for _ in range(b.draw("room", "sofas")):
        _sofa(b, shell, foot)
    for _ in range(b.draw("room", "beds")):
        _bed(b, shell, foot)
    for _ in range(b.draw("room", "desks")):
        w, d = b.u(1.0, 1.6), b.u(0.55, 0.75)
        x, y, yaw = _wall_slot(b, W, D, w, d, shell.open_side)
        foot.discs.append((x, y, max(w, d) / 2))
        f = _Frame(b, x, y, yaw, b.group("desk"))
        mats = {
            "top": b.material("room", "furniture_material"),
            "leg": b.material("room", "leg_material"),
            "screen": b.shared("room", "screen_material", 2),
            "device": b.shared("room", "device_material"),
        }
        z = _desk(b, f, w, d, mats, int(b.rng.integers(1, 3)))
        tops.append((x, y, z, w * 0.9, d * 0.5, yaw))
        if b.rng.uniform() < 0.7:
            cx, cy, _ = f.at(b.u(-0.2, 0.2), -d / 2 - 0.3, 0.0)
            _chair(b, cx, cy, yaw + b.u(-25, 25), mats["top"], mats["leg"])
    for _ in range(b.draw("room", "shelves")):
        mat = b.material("room", "shelf_material")
        _shelf(
            b,
            shell,
            mat,
            ("room", "book_material"),
            b.material("room", "clutter_material"),
            b.recipe.get("room", "clutter_shapes"),
        )
    for _ in range(b.draw("room", "lamps")):
        p = foot.place(0.2, xlim, ylim)
        if p:
            _floor_lamp(
                b, p[0], p[1], b.material("room", "leg_material"), b.material("room", "furniture_material")
            )
    return tops


def _floor_lamp(b: _Builder, x, y, pole_mat, shade_mat) -> None:
    lg = b.group("lamp")
    h = b.u(1.3, 1.8)
    b.add("cylinder", (x, y, 0.01), (0.3, 0.3, 0.02), pole_mat, lg, "lamp_base", bevel_m=0.004)
    b.add("cylinder", (x, y, h / 2), (0.024, 0.024, h), pole_mat, lg, "pole")
    b.add("cone", (x, y, h + 0.1), (0.35, 0.35, 0.25), shade_mat, lg, "lamp_shade")


def _room_wall_items(b: _Builder, shell: _Shell):
    """Wall mirrors (windows are cut into the walls by the shell)."""
    for _ in range(b.draw("room", "mirrors")):
        w, h = b.u(0.4, 1.5), b.u(0.5, 1.8)
        x, y, yaw = _wall_slot(b, shell.W, shell.D, w, 0.02, shell.open_side)
        b.add(
            "box",
            (x, y, b.u(h / 2 + 0.1, max(h / 2 + 0.1, shell.H - h / 2 - 0.1))),
            (w, 0.02, h),
            b.material("room", "mirror_material"),
            b.group("mirror"),
            "mirror",
            (0, 0, yaw),
        )


def _sofa(b: _Builder, shell: _Shell, foot: _Footprints):
    """A sofa against a wall: base, arms and back frame, seat and back cushions (bevelled and
    subdivided, the back cushions leaning), in one upholstery material."""
    w, d = b.u(1.4, 2.2), b.u(0.8, 0.95)
    x, y, yaw = _wall_slot(b, shell.W, shell.D, w, d, shell.open_side)
    foot.discs.append((x, y, max(w, d) / 2))
    f = _Frame(b, x, y, yaw, b.group("sofa"))
    mat = b.material("room", "upholstery_material")
    seat_h, arm_w, back_d = b.u(0.38, 0.46), b.u(0.12, 0.25), b.u(0.15, 0.22)
    cush_t = b.u(0.1, 0.16)
    soft = {"bevel_m": _r(b.u(0.02, 0.04)), "subdivision": 1}
    base_h = seat_h - cush_t
    inner = w - 2 * arm_w
    f.add("box", 0, -back_d / 2, base_h / 2, (inner, d - back_d, base_h), mat, "sofa_base", bevel_m=0.01)
    back_h = b.u(0.7, 0.9)
    f.add("box", 0, d / 2 - back_d / 2, back_h / 2, (w, back_d, back_h), mat, "sofa_back", **soft)
    arm_h = seat_h + b.u(0.12, 0.25)
    for sx in (-1, 1):
        f.add(
            "box",
            sx * (w / 2 - arm_w / 2),
            -back_d / 2,
            arm_h / 2,
            (arm_w, d - back_d, arm_h),
            mat,
            "sofa_arm",
            **soft,
        )
    n = 2 if inner < 1.5 else 3
    cw = inner / n
    for k in range(n):
        lx = -inner / 2 + cw * (k + 0.5)
        f.add(
            "box",
            lx,
            -back_d / 2 - 0.01,
            base_h + cush_t / 2,
            (cw - 0.01, d - back_d - 0.02, cush_t),
            mat,
            "cushion",
            **soft,
        )
        bh = min(back_h - seat_h + 0.05, b.u(0.35, 0.5))
        f.add(
            "box",
            lx,
            d / 2 - back_d - 0.06,
            seat_h + bh / 2 - 0.02,
            (cw - 0.02, 0.12, bh),
            mat,
            "back_cushion",
            rot=(b.u(-14.0, -6.0), 0.0, 0.0),
            **soft,
        )


def _bed(b: _Builder, shell: _Shell, foot: _Footprints):
    """A bed, head against a wall: frame, headboard, mattress, duvet (displaced) and pillows."""
    w, length = float(b.rng.choice([0.9, 1.4, 1.6, 1.8])) + b.u(0.0, 0.05), b.u(1.95, 2.1)
    x, y, yaw = _wall_slot(b, shell.W, shell.D, w + 0.1, length + 0.05, shell.open_side)
    foot.discs.append((x, y, max(w, length) / 2 + 0.1))
    f = _Frame(b, x, y, yaw, b.group("bed"))
    frame, linen = b.material("room", "furniture_material"), b.material("room", "upholstery_material")
    fh, mh, bev = b.u(0.2, 0.35), b.u(0.15, 0.25), _bevel(b)
    f.box(0, 0, fh / 2, (w + 0.06, length, fh), frame, "bed_frame", bev)
    hb = b.u(0.5, 1.0)
    f.box(0, length / 2 + 0.03, hb / 2, (w + 0.1, 0.06, hb), frame, "headboard", bev)
    f.add("box", 0, 0, fh + mh / 2, (w, length - 0.04, mh), linen, "mattress", bevel_m=0.03, subdivision=1)
    cover = length * b.u(0.55, 0.8)
    f.add(
        "box",
        0,
        -length / 2 + cover / 2 - 0.02,
        fh + mh + 0.03,
        (w + 0.06, cover, 0.06),
        linen,
        "duvet",
        bevel_m=0.02,
        displacement_m=_r(b.u(0.01, 0.025)),
        displacement_seed=int(b.rng.integers(0, 2**31 - 1)),
    )
    pillow = linen
    n = 1 if w < 1.2 else 2
    for k in range(n):
        pw = w / n - 0.1
        f.add(
            "box",
            -w / 2 + (k + 0.5) * w / n,
            length / 2 - 0.3,
            fh + mh + 0.06,
            (pw, 0.4, 0.12),
            pillow,
            "pillow",
            bevel_m=0.04,
            subdivision=1,
        )


def _desk(b: _Builder, f: _Frame, w, d, mats: dict, monitors: int, top_z: float | None = None) -> float:
    """A desk (bevelled top on 4 legs or 2 panel sides) with ``monitors`` monitors (housing,
    glossy screen, neck and foot), a keyboard and a mouse; returns the top's height, metres.
    ``mats``: material ids ``top``, ``leg``, ``screen``, ``device``."""
    z = top_z if top_z is not None else b.u(0.71, 0.76)
    th, bev = b.u(0.02, 0.035), _bevel(b)
    f.box(0, 0, z - th / 2, (w, d, th), mats["top"], "desk_top", bev)
    if b.rng.uniform() < 0.5:
        _four_legs(
            b, f.x, f.y, f.yaw, w / 2 - 0.05, d / 2 - 0.05, b.u(0.012, 0.025), z - th, mats["leg"], f.g
        )
    else:
        for sx in (-1, 1):
            f.box(
                sx * (w / 2 - 0.0125),
                0,
                (z - th) / 2,
                (0.025, d - 0.04, z - th),
                mats["top"],
                "desk_side",
                bev,
            )
    mw = b.u(0.45, 0.7)
    mh, span = mw * b.u(0.56, 0.62), mw * monitors + 0.02 * (monitors - 1)
    neck = b.u(0.08, 0.2)
    for k in range(monitors):
        lx = -span / 2 + mw / 2 + k * (mw + 0.02)
        my = d / 2 - b.u(0.15, 0.25)
        mz = z + neck + mh / 2
        f.box(lx, my, mz, (mw, 0.025, mh), mats["device"], "monitor", 0.004)
        f.box(lx, my - 0.0135, mz, (mw - 0.02, 0.002, mh - 0.02), mats["screen"], "screen")
        f.box(
            lx,
            my + 0.025,
            z + (neck + mh / 2) / 2,
            (0.05, 0.025, neck + mh / 2),
            mats["device"],
            "monitor_neck",
            0.004,
        )
        f.box(lx, my + 0.01, z + 0.006, (0.22, 0.18, 0.012), mats["device"], "monitor_foot", 0.004)
    kw = b.u(0.35, 0.45)
    ky = -d / 2 + b.u(0.12, 0.22)
    f.box(
        b.u(-0.1, 0.1),
        ky,
        z + 0.012,
        (kw, 0.13, 0.024),
        mats["device"],
        "keyboard",
        0.003,
        rot=(b.u(2.0, 5.0), 0.0, b.u(-6.0, 6.0)),
    )
    f.add(
        "box",
        kw / 2 + 0.15,
        ky,
        z + 0.016,
        (0.062, 0.105, 0.032),
        mats["device"],
        "mouse",
        rot=(0.0, 0.0, b.u(-15.0, 15.0)),
        bevel_m=0.012,
        subdivision=1,
    )
    return z


def _room_clutter(b: _Builder, W, D, foot: _Footprints, tops):
    """Loose objects on the table tops and the floor."""
    xlim, ylim = (-W / 2, W / 2), (-D / 2, D / 2)
    mesh_dir, mesh_p = b.draw("room", "mesh_dir"), b.draw("room", "mesh_probability")
    for _ in range(b.draw("room", "clutter")):
        size = b.draw("room", "clutter_size_m")
        mat = b.material("room", "clutter_material")
        if tops and b.rng.uniform() < 0.5:
            x, y, z, w, d, yaw = tops[int(b.rng.integers(len(tops)))]
            size = min(size, 0.9 * w, 0.9 * d)  # desk tops leave a strip in front of the monitors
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


def _office_chair(b: _Builder, x, y, yaw, seat_mat, chrome_mat) -> None:
    """An office chair facing local +y: five-star base with casters, a polished gas-lift column,
    seat and back (bevelled, subdivided) on a back bar."""
    f = _Frame(b, x, y, yaw, b.group("office_chair"))
    spoke = b.u(0.28, 0.34)
    for k in range(5):
        a = math.radians(72.0 * k + b.u(-3, 3))
        f.add(
            "box",
            math.cos(a) * spoke / 2,
            math.sin(a) * spoke / 2,
            0.07,
            (spoke, 0.04, 0.03),
            chrome_mat,
            "chair_base",
            rot=(0.0, 0.0, math.degrees(a)),
            bevel_m=0.006,
        )
        f.add(
            "sphere", math.cos(a) * spoke, math.sin(a) * spoke, 0.027, (0.05, 0.05, 0.05), seat_mat, "caster"
        )
    seat_z = b.u(0.44, 0.52)
    f.add(
        "cylinder",
        0,
        0,
        (0.085 + seat_z - 0.05) / 2,
        (0.05, 0.05, seat_z - 0.135),
        chrome_mat,
        "chair_column",
    )
    sw = b.u(0.44, 0.52)
    soft = {"bevel_m": _r(b.u(0.015, 0.03)), "subdivision": 1}
    f.add("box", 0, 0, seat_z, (sw, sw * b.u(0.9, 1.0), 0.08), seat_mat, "seat", **soft)
    bh = b.u(0.4, 0.65)
    f.add(
        "box",
        0,
        -sw / 2 - 0.05,
        seat_z + 0.12 + bh / 2,
        (sw * 0.95, 0.06, bh),
        seat_mat,
        "chair_back",
        rot=(b.u(-12.0, -4.0), 0.0, 0.0),
        **soft,
    )
    f.box(0, -sw / 2 - 0.02, seat_z + 0.06, (0.05, 0.1, 0.02), chrome_mat, "chair_back_bar", 0.004)


def _glass_partition(b: _Builder, shell: _Shell, foot: _Footprints, mats: dict) -> None:
    """A glass partition or glass door panel across part of the room: a clear pane in a thin metal
    frame (posts are 40 mm), full height or waist-high-plus; a door leaf gets a long pull bar."""
    W, D, H = shell.W, shell.D, shell.H
    along_x = b.rng.uniform() < 0.5
    span = W if along_x else D
    length = b.u(1.0, min(3.5, span * 0.8))
    full = b.rng.uniform() < 0.6
    h = H if full else b.u(1.2, min(2.2, H))
    a = b.u(-span / 2 + length / 2, span / 2 - length / 2)
    across = (D if along_x else W) / 2 - 0.8  # keep 0.8 m from the walls it runs along
    c = b.u(-across, across) if across > 0 else 0.0
    x, y = (a, c) if along_x else (c, a)
    f = _Frame(b, x, y, 0.0 if along_x else 90.0, b.group("partition"))
    fw = 0.04
    for sx in (-1, 1):
        f.box(sx * (length / 2 - fw / 2), 0, h / 2, (fw, 0.05, h), mats["frame"], "partition_post", 0.002)
    for z in (fw / 2, h - fw / 2):
        f.box(0, 0, z, (length - 2 * fw, 0.05, fw), mats["frame"], "partition_rail", 0.002)
    f.box(0, 0, h / 2, (length - 2 * fw, 0.01, h - 2 * fw), mats["glass"], "glass_partition")
    if b.rng.uniform() < 0.4:  # a glass door leaf: a pull bar on both faces
        for sy in (-1, 1):
            f.add(
                "cylinder",
                length / 2 - 0.15,
                sy * 0.04,
                min(1.05, h / 2),
                (0.025, 0.025, min(0.8, h * 0.5)),
                mats["handle"],
                "door_handle",
            )
    for k in range(int(length / 0.4) + 1):
        px, py, _ = f.at(-length / 2 + k * 0.4, 0.0, 0.0)
        foot.discs.append((px, py, 0.25))


def _office(b: _Builder):
    return _indoor(b, _office_contents)


def _office_contents(b: _Builder, shell: _Shell, foot: _Footprints) -> list:
    """Glass partitions, desks with monitors, keyboards and office chairs, filing cabinets,
    bookcases and clutter (``[office]``)."""
    W, D = shell.W, shell.D
    xlim, ylim = (-W / 2, W / 2), (-D / 2, D / 2)
    for _ in range(b.draw("office", "partitions")):
        mats = {k: b.shared("office", f"{k}_material") for k in ("glass", "frame", "handle")}
        _glass_partition(b, shell, foot, mats)
    tops = []
    for _ in range(b.draw("office", "desks")):
        w, d = b.u(1.2, 1.8), b.u(0.65, 0.8)
        if b.rng.uniform() < 0.5:
            x, y, yaw = _wall_slot(b, W, D, w, d, shell.open_side)
            foot.discs.append((x, y, max(w, d) / 2))
        else:
            p = foot.place(max(w, d) / 2 + 0.3, xlim, ylim)
            if not p:
                continue
            (x, y), yaw = p, float(b.rng.choice([0.0, 90.0, 180.0, 270.0])) + b.u(-5, 5)
        f = _Frame(b, x, y, yaw, b.group("desk"))
        mats = {
            "top": b.shared("office", "desk_material", 2),
            "leg": b.shared("office", "leg_material"),
            "screen": b.shared("office", "screen_material", 3),
            "device": b.shared("office", "device_material"),
        }
        z = _desk(b, f, w, d, mats, b.draw("office", "monitors_per_desk"))
        tops.append((x, y, z, w * 0.9, d * 0.4, yaw))
        if b.rng.uniform() < b.draw("office", "office_chairs"):
            cx, cy, _ = f.at(b.u(-0.25, 0.25), -d / 2 - b.u(0.25, 0.45), 0.0)
            _office_chair(
                b,
                cx,
                cy,
                yaw + b.u(-30, 30),
                b.shared("office", "chair_material"),
                b.shared("office", "chrome_material"),
            )
    for _ in range(b.draw("office", "cabinets")):
        w, d, h = b.u(0.4, 0.9), b.u(0.45, 0.65), b.u(0.55, 1.4)
        x, y, yaw = _wall_slot(b, W, D, w, d, shell.open_side)
        foot.discs.append((x, y, max(w, d) / 2))
        f = _Frame(b, x, y, yaw, b.group("cabinet"))
        _cabinet(
            b,
            f,
            w,
            d,
            h,
            b.shared("office", "desk_material", 2),
            b.shared("office", "handle_material"),
            "drawers" if b.rng.uniform() < 0.7 else "doors",
        )
    for _ in range(b.draw("office", "shelves")):
        _shelf(
            b,
            shell,
            b.material("office", "shelf_material"),
            ("office", "book_material"),
            b.material("office", "clutter_material"),
            b.recipe.get("office", "clutter_shapes"),
        )
    _surface_clutter(b, "office", shell, foot, tops)
    return tops


def _surface_clutter(b: _Builder, section: str, shell: _Shell, foot: _Footprints, tops) -> None:
    """``section.clutter`` loose objects, on the ``tops`` (x, y, z, w, d, yaw) or the floor."""
    xlim, ylim = (-shell.W / 2, shell.W / 2), (-shell.D / 2, shell.D / 2)
    shapes = b.recipe.get(section, "clutter_shapes")
    for _ in range(b.draw(section, "clutter")):
        size = b.draw(section, "clutter_size_m")
        mat = b.material(section, "clutter_material")
        if tops and b.rng.uniform() < 0.75:
            x, y, z, w, d, yaw = tops[int(b.rng.integers(len(tops)))]
            s = min(size, 0.9 * w, 0.9 * d)
            f = _Frame(b, x, y, yaw, "")
            loc = f.at(b.u(-w / 2 + s / 2, w / 2 - s / 2), b.u(-d / 2 + s / 2, d / 2 - s / 2), 0.0)
            b.primitive(loc, s, mat, b.group("clutter"), "clutter", on_surface_z=z, shapes=shapes)
        else:
            p = foot.place(size * 0.75, xlim, ylim)
            if p:
                b.primitive(
                    (p[0], p[1], 0), size, mat, b.group("clutter"), "clutter", on_surface_z=0.0, shapes=shapes
                )


def _kitchen(b: _Builder):
    return _indoor(b, _kitchen_contents)


def _kitchen_contents(b: _Builder, shell: _Shell, foot: _Footprints) -> list:
    """One or two counter runs (L-shape) with base units, sink, oven, dishwasher, fridge, glossy
    worktop, tiled backsplash and wall cabinets; dining tables with chairs; clutter (``[kitchen]``)."""
    k = "kitchen"
    mats = {
        name: b.material(k, f"{name}_material")
        for name in ("cabinet", "handle", "worktop", "backsplash", "appliance", "sink", "glass", "clutter")
    }
    depth, height = b.draw(k, "counter_depth_m"), b.draw(k, "counter_height_m")
    sides = shell.sides()
    first = int(sides[int(b.rng.integers(len(sides)))])
    runs = [(first, False)]
    if b.draw(k, "counter_walls") == 2:
        nxt = {0: 3, 3: 1, 1: 2, 2: 0}[first]  # the wall at the run's +a end corner
        if nxt != shell.open_side:
            runs.append((nxt, True))
    tops = []
    for n, (side, after_corner) in enumerate(runs):
        length = shell.length(side)
        lo, hi = -length / 2 + 0.02, length / 2 - 0.02
        if after_corner:  # the second run starts where the first run's depth ends
            first_sign = {3: -1, 1: 1, 2: -1, 0: 1}[side]
            lo, hi = (lo + depth, hi) if first_sign < 0 else (lo, hi - depth)
        tops += _counter_run(b, shell, foot, side, lo, hi, depth, height, mats, first=n == 0)
    for _ in range(b.draw(k, "tables")):
        p = foot.place(0.8, (-shell.W / 2, shell.W / 2), (-shell.D / 2, shell.D / 2))
        if p:
            tm, lm = b.material(k, "table_material"), b.material(k, "leg_material")
            yaw = b.u(0, 180)
            z, w, d = _table(b, p[0], p[1], yaw, tm, lm)
            tops.append((p[0], p[1], z, w, d, yaw))
            f = _Frame(b, p[0], p[1], yaw, "")
            for sy in (-1, 1):
                if b.rng.uniform() < 0.8:
                    cx, cy, _ = f.at(b.u(-w / 4, w / 4), sy * (d / 2 + 0.2), 0.0)
                    _chair(b, cx, cy, yaw + (90.0 - 90.0 * sy) + b.u(-10, 10), tm, lm)
    _surface_clutter(b, k, shell, foot, tops)
    return tops


def _counter_run(b: _Builder, shell, foot, side, lo, hi, depth, height, mats, first: bool):
    """Base units along wall ``side`` from ``lo`` to ``hi`` (along the wall), under one worktop;
    the first run holds the fridge (at its low end), sink, dishwasher and oven. Returns the
    worktop pieces as clutter surfaces (x, y, z, w, d, yaw)."""
    k = "kitchen"
    modules = []  # (kind, width)
    a = lo
    if first and b.rng.uniform() < b.draw(k, "fridge_probability"):
        modules.append(("fridge", b.u(0.6, 0.75)))
    specials = ["sink", "dishwasher", "oven"] if first else []
    b.rng.shuffle(specials)
    while True:
        kind = specials.pop() if specials and b.rng.uniform() < 0.6 else "unit"
        w = {"sink": 0.8, "dishwasher": 0.6, "oven": 0.6}.get(
            kind, float(b.rng.choice([0.3, 0.4, 0.5, 0.6, 0.8]))
        )
        if a + sum(m[1] for m in modules) + w > hi:
            break
        modules.append((kind, w))
    wt = b.u(0.02, 0.04)
    bev = _bevel(b)
    top_z = height - wt
    tops, holes = [], []
    for kind, w in modules:
        ca = a + w / 2
        f = _Frame(b, *_wall_point(side, ca, depth / 2, shell.W, shell.D), b.group(kind))
        foot.discs.append((f.x, f.y, depth / 2))
        if kind == "fridge":
            _fridge(b, f, w, depth, shell.H, mats, bev)
        else:
            _base_unit(b, f, kind, w, depth, height, top_z, mats, bev)
        if kind == "sink":
            holes.append((ca - w / 2 + 0.1, ca + w / 2 - 0.1))
            _sink(b, f, w - 0.2, depth, top_z, mats)
        a += w
    end = a
    start = lo + (modules[0][1] if modules and modules[0][0] == "fridge" else 0.0)
    if end - start > 0.05:
        tops += _worktop(b, shell, side, start, end, depth, height, wt, holes, mats)
    return tops


def _fridge(b: _Builder, f: _Frame, w, depth, room_h, mats, bev) -> None:
    """A tall fridge-freezer in glossy appliance material: body, two doors, two long handles."""
    fh = min(b.u(1.75, 2.05), room_h - 0.05)
    f.box(0, 0.01, fh / 2, (w, depth - 0.02, fh), mats["appliance"], "fridge", bev)
    split = fh * b.u(0.3, 0.4)
    for z0, z1 in ((0.0, split), (split, fh)):
        f.box(
            0,
            -depth / 2 + 0.01,
            (z0 + z1) / 2 + 0.002,
            (w - 0.006, 0.02, z1 - z0 - 0.006),
            mats["appliance"],
            "fridge_door",
            bev,
        )
        f.box(
            w / 2 - 0.06,
            -depth / 2 - 0.015,
            z0 + (z1 - z0) * 0.5,
            (0.02, 0.03, min(0.6, (z1 - z0) * 0.6)),
            mats["handle"],
            "handle",
            0.003,
        )


def _base_unit(b: _Builder, f: _Frame, kind, w, depth, height, top_z, mats, bev) -> None:
    """A base unit under the worktop (top at ``top_z``): plinth, carcass (lowered under a sink)
    and its front: an oven (panel, handle, window, hob on the worktop), a dishwasher (panel,
    handle) or doors/drawers with handles."""
    plinth = 0.1
    body_h = top_z - plinth
    f.box(0, 0.01, plinth / 2, (w, depth - 0.1, plinth), mats["cabinet"], "plinth")
    carcass_h = body_h - (0.25 if kind == "sink" else 0.0)  # room for the basin under the hole
    f.box(0, 0.01, plinth + carcass_h / 2, (w, depth - 0.02, carcass_h), mats["cabinet"], "cabinet", bev)
    front_y = -depth / 2 + 0.02  # the carcass's front face
    if kind in ("oven", "dishwasher"):
        f.box(
            0,
            front_y - 0.01,
            plinth + body_h / 2,
            (w - 0.006, 0.02, body_h - 0.006),
            mats["appliance"],
            kind,
            0.003,
        )
        f.box(
            0,
            front_y - 0.0325,
            plinth + body_h - 0.08,
            (w * 0.8, 0.025, 0.02),
            mats["handle"],
            "handle",
            0.003,
        )
        if kind == "oven":
            f.box(
                0,
                front_y - 0.021,
                plinth + body_h * 0.45,
                (w * 0.7, 0.002, body_h * 0.4),
                mats["glass"],
                "oven_window",
            )
            hob = f.at(0, 0, height + 0.003)
            b.add(
                "box",
                hob,
                (w - 0.04, depth - 0.12, 0.006),
                mats["appliance"],
                f.g,
                "hob",
                (0, 0, f.yaw),
                bevel_m=0.002,
            )
    else:
        fronts = "drawers" if b.rng.uniform() < 0.35 and kind == "unit" else "mixed"
        _fronts(
            b,
            f,
            w - 0.006,
            body_h - 0.006,
            plinth + 0.003,
            front_y,
            mats["cabinet"],
            mats["handle"],
            fronts if kind == "unit" else "doors",
        )


def _worktop(b: _Builder, shell, side, start, end, depth, height, wt, sinks, mats):
    """The worktop from ``start`` to ``end`` along wall ``side`` (pieces around the sink holes,
    one texture placement so that the stone's veins run on), the tiled backsplash above it
    (around the windows) and the wall cabinets; returns the worktop pieces as clutter surfaces."""
    g = b.group("worktop")
    sign = 1.0 if side in (1, 2) else -1.0  # local x of a piece runs along +a (1, 2) or -a (0, 3)
    off = _v(b.texture_rng.uniform(0.0, 100.0, size=2))
    holes = [(a0, a1, 0.1, depth - 0.08) for a0, a1 in sinks]
    tops = []
    for a0, a1, c0, c1 in _split_rect(start, end, 0.0, depth + 0.02, holes):
        a, c = (a0 + a1) / 2, (c0 + c1) / 2
        x, y, yaw = _wall_point(side, a, c, shell.W, shell.D)
        b.add(
            "box",
            (x, y, height - wt / 2),
            (a1 - a0, c1 - c0, wt),
            mats["worktop"],
            g,
            "worktop",
            (0, 0, yaw),
            bevel_m=_r(min(0.004, wt / 4)),
            uv_offset_m=_v((off[0] + sign * a, off[1] - c)),
        )
        if a1 - a0 > 0.2 and c1 - c0 > 0.2:
            tops.append((x, y, height, a1 - a0, c1 - c0, yaw))
    windows = [(a - w / 2, a + w / 2, z0, z1) for s, a, w, z0, z1 in shell.windows if s == side]
    wall_z0 = height + b.u(0.5, 0.65)
    bs_top = wall_z0 if b.rng.uniform() < b.draw("kitchen", "wall_cabinet_probability") else -1.0
    bs_h = (bs_top if bs_top > 0 else height + b.u(0.1, 0.65)) - height
    bs = [(max(a0, start), min(a1, end), z0, z1) for a0, a1, z0, z1 in windows if a1 > start and a0 < end]
    for a0, a1, z0, z1 in _split_rect(start, end, height, height + bs_h, bs):
        x, y, yaw = _wall_point(side, (a0 + a1) / 2, 0.005, shell.W, shell.D)
        b.add(
            "box",
            (x, y, (z0 + z1) / 2),
            (a1 - a0, 0.01, z1 - z0),
            mats["backsplash"],
            g,
            "backsplash",
            (0, 0, yaw),
        )
    if bs_top > 0:
        _wall_units(b, shell, side, start, end, wall_z0, windows, mats)
    return tops


def _sink(b: _Builder, f: _Frame, sw, depth, top_z, mats) -> None:
    """A metal basin under the worktop's hole (bottom and four sides, 0.15-0.22 m deep) and a tap
    (thin polished column and spout) behind it, in the sink module's frame ``f``."""
    bd = b.u(0.15, 0.22)
    y0, y1 = -depth / 2 + 0.08, depth / 2 - 0.1  # the hole across the module (front, back)
    sd, t = y1 - y0, 0.008
    yc = (y0 + y1) / 2
    m = mats["sink"]
    f.box(0, yc, top_z - bd - t / 2, (sw, sd, t), m, "sink")
    for sx in (-1, 1):
        f.box(sx * (sw / 2 - t / 2), yc, top_z - bd / 2, (t, sd, bd), m, "sink")
    for sy, yy in ((-1, y0), (1, y1)):
        f.box(0, yy - sy * t / 2, top_z - bd / 2, (sw - 2 * t, t, bd), m, "sink")
    th, spout = b.u(0.22, 0.35), b.u(0.14, 0.22)
    height = top_z + 0.03
    ty = depth / 2 - 0.05
    f.add("cylinder", 0, ty, height + th / 2, (0.025, 0.025, th), mats["handle"], "tap")
    f.add(
        "cylinder",
        0,
        ty - spout / 2,
        height + th - 0.012,
        (0.02, 0.02, spout),
        mats["handle"],
        "tap_spout",
        rot=(90.0, 0.0, 0.0),
    )


def _wall_units(b: _Builder, shell, side, start, end, z0, windows, mats) -> None:
    """Wall cabinets from ``z0`` (0.55-0.75 m high, 0.3-0.36 m deep) along the run, none over a
    window; with ``glass_door_probability`` one has a glass door, a board and cups inside."""
    h = min(b.u(0.55, 0.75), shell.H - 0.05 - z0)
    if h < 0.3:
        return
    d, a, t = b.u(0.3, 0.36), start, 0.018
    while a < end - 0.3:
        w = min(float(b.rng.choice([0.4, 0.5, 0.6, 0.8])), end - a)
        if any(
            a < a1 + 0.05 and a + w > a0 - 0.05 and z0 < wz1 and z0 + h > wz0 for a0, a1, wz0, wz1 in windows
        ):
            a += w
            continue
        f = _Frame(b, *_wall_point(side, a + w / 2, d / 2, shell.W, shell.D), b.group("wall_cabinet"))
        if b.rng.uniform() < b.draw("kitchen", "glass_door_probability"):
            f.box(0, d / 2 - 0.005, z0 + h / 2, (w, 0.01, h), mats["cabinet"], "cabinet_back")
            for sx in (-1, 1):
                f.box(sx * (w / 2 - t / 2), 0.009, z0 + h / 2, (t, d - t, h), mats["cabinet"], "cabinet_side")
            for z in (z0 + t / 2, z0 + h / 2, z0 + h - t / 2):
                f.box(0, 0.009, z, (w - 2 * t, d - t, t), mats["cabinet"], "shelf_board")
            for zb in (z0 + t, z0 + h / 2 + t / 2):
                for _ in range(int(b.rng.integers(1, 4))):
                    s = b.u(0.07, min(0.14, h / 2 - 0.04))
                    lx = b.u(-w / 2 + t + s / 2, w / 2 - t - s / 2) if w - 2 * t > s else 0.0
                    b.primitive(
                        f.at(lx, b.u(-0.03, 0.03), 0),
                        s,
                        mats["clutter"],
                        f.g,
                        "shelf_item",
                        on_surface_z=zb,
                        shapes=Dist("const", ("cylinder",), 0, 0),
                    )
            f.box(0, -d / 2 + 0.003, z0 + h / 2, (w - 0.006, 0.006, h - 0.006), mats["glass"], "glass_door")
            f.box(
                w / 2 - 0.04, -d / 2 - 0.011, z0 + 0.1, (0.012, 0.022, 0.1), mats["handle"], "handle", 0.002
            )
        else:
            _cabinet(b, f, w, d, h, mats["cabinet"], mats["handle"], "doors", z0=z0)
        a += w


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
    _asset_models(b, _sidewalks(b, R, S, L, kh), [])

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
    centres += _asset_models(b, _tabletop_floor(b, tw, td), [(0.0, 0.0, top, tw, td, 0.0)], {0: foot})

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


# --------------------------------------------------------------------------- user assets


def _hdri(b: _Builder, world: WorldSpec, rng: np.random.Generator) -> WorldSpec:
    """The world with an environment map of ``[assets] hdris`` (with ``hdri_probability``)."""
    lib = b.recipe.assets
    if not lib.hdris or rng.uniform() >= b.recipe.draw("assets", "hdri_probability", rng):
        return world
    rel = lib.hdris[int(rng.integers(len(lib.hdris)))]
    b.asset_files.add(("hdris", lib.hdris_root, rel))
    return dataclasses.replace(
        world,
        hdri_path=str(Path(lib.hdris_root) / rel),
        hdri_rotation_deg=_r(b.recipe.draw("assets", "hdri_rotation_deg", rng)),
        hdri_strength=_r(b.recipe.draw("assets", "hdri_strength", rng)),
    )


def _floor_discs(b: _Builder, foot: _Footprints, xlim, ylim, z: float) -> _Footprints:
    """``foot`` with a disc for every object standing on the floor at height ``z`` inside the region."""
    for o in b.objects:
        bottom = o.location_m[2] - o.size_m[2] / 2
        x, y = o.location_m[:2]
        if abs(bottom - z) < 0.05 and xlim[0] <= x <= xlim[1] and ylim[0] <= y <= ylim[1]:
            foot.discs.append((x, y, 0.5 * math.hypot(o.size_m[0], o.size_m[1])))
    return foot


def _sidewalks(b: _Builder, R, S, L, kh):
    """The street's two sidewalks as model floors (poles and trees already on them are avoided),
    and the road for ``road`` models (cars; the parked cars' footprints are avoided)."""
    road = _Footprints(b.model_rng)
    road.discs += [
        (o.location_m[0], o.location_m[1], 0.5 * math.hypot(o.size_m[0], o.size_m[1]))
        for o in b.objects
        if o.role == "car_body"
    ]
    floors = [(road, (-R / 2, R / 2), (-L / 2, L / 2), 0.0, "road")]
    for side in (-1, 1):
        xlim = tuple(sorted((side * R / 2, side * (R / 2 + S))))
        floors.append(
            (
                _floor_discs(b, _Footprints(b.model_rng), xlim, (-L / 2, L / 2), kh),
                xlim,
                (-L / 2, L / 2),
                kh,
                "floor",
            )
        )
    return floors


def _tabletop_floor(b: _Builder, tw, td):
    """The tabletop layout's floor in front of the wall, around the table."""
    foot = _Footprints(b.model_rng)
    foot.discs.append((0.0, 0.0, 0.5 * math.hypot(tw, td) + 0.1))
    return [(foot, (-3.0, 3.0), (-3.0, td / 2), 0.0, "floor")]


def _asset_models(b: _Builder, floors, tops, top_feet: dict | None = None) -> list:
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
    feet = {i: _Footprints(rng) for i in range(len(tops))} | dict(top_feet or {})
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
                uv_offset_m=_v(rng.uniform(0.0, 100.0, size=2)),
            )
            b.asset_files.add(("models", lib.models_root, rel))
            centres.append(o.location_m)
    finally:
        b.rng = saved
    return centres


def _shared(foot: _Footprints, rng: np.random.Generator) -> _Footprints:
    """Footprints with the same (shared, growing) discs as ``foot`` but drawing from ``rng``."""
    out = _Footprints(rng)
    out.discs = foot.discs
    return out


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
