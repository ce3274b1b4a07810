"""SceneSpec: one sampled scene as plain, frozen data (saved as ``spec.json``).

Coordinates are Blender world coordinates (right-handed, z up), metres. Rotations are XYZ Euler
angles in degrees (``_deg``). The camera pose is stored as ``world_from_camera`` in the OpenCV
convention (x right, y down, z forward), the same matrix that ``camera.json`` carries.

Everything here is JSON-serialisable and round-trips exactly: ``SceneSpec.from_dict(s.to_dict())
== s`` and ``spec_to_json`` is byte-identical for identical specs (sorted keys, repr floats).
"""

from __future__ import annotations

import dataclasses
import json
import math
import re
from typing import Any

from frameio.atomic import atomic_write_text
from frameio.camera import intrinsics
from frameio.errors import FrameError
from frameio.layout import SPEC
from frameio.lens import COEFF_RANGE, fold_problem

SPEC_VERSION = 1

SHAPES = ("box", "cylinder", "sphere", "cone", "torus", "plane", "blob", "mesh")
LIGHT_KINDS = ("sun", "point", "area")
SKY_MODELS = ("uniform", "multiple_scattering")


@dataclasses.dataclass(frozen=True)
class MaterialSpec:
    """A surface as the RGB camera and the dToF sensor see it."""

    material_id: int
    """1..65535; written to ``material_id.png`` (0 = background)."""
    name: str
    """Unique name, e.g. ``"m003_dark"``."""
    kind: str
    """The recipe's material class (``"dark"``, ``"mirror"``, ``"glass"``, ...), for statistics."""
    base_color: tuple[float, float, float]
    """Linear RGB albedo, each 0..1."""
    nir_reflectance: float
    """Diffuse (or, for metals, specular) reflectance at the sensor wavelength (~905-940 nm), 0..1."""
    roughness: float
    """Principled roughness, 0 (mirror-like) .. 1."""
    metallic: float
    """0 (dielectric) .. 1 (metal)."""
    transmission: float
    """0 (opaque) .. 1 (clear glass)."""
    ior: float
    """Index of refraction, 1.0..3.0 (glass about 1.5)."""
    pattern: str = "none"
    """Procedural texture family (``scenes.materials.PATTERNS``); ``none`` = uniform surface."""
    pattern_seed: int = 0
    """Seed of the pattern's noise and per-cell randomness, 0..2**31-1."""
    pattern_scale_m: float = 0.1
    """Feature size: plank width, tile side, brick length, weave period, blotch size, metres."""
    pattern_period_m: float = 1.0
    """The pattern repeats every this many metres along both texture axes (a whole number of
    features); the Mitsuba export bakes one period into an image texture."""
    secondary_color: tuple[float, float, float] = (0.0, 0.0, 0.0)
    """Linear RGB of the pattern's second surface (grain, grout, mortar, ink, veins, paint), 0..1."""
    secondary_nir: float = 0.0
    """NIR reflectance of the second surface, 0..1."""
    secondary_roughness: float = 0.5
    """Roughness of the second surface, 0..1."""
    variation: float = 0.0
    """Relative amplitude of the low-frequency colour/NIR variation (stains, fading), 0..1."""
    bump: float = 0.0
    """Bump strength of the pattern's relief, 0..1 (Blender Bump node strength)."""
    wear: float = 0.0
    """Amount of scratches, dust, dirt or road markings, 0..1."""
    texture_color: str = ""
    """For ``pattern == "image"`` (a texture set of ``[assets] textures``): absolute path of the
    colour map (sRGB). One image covers ``pattern_period_m`` metres square, repeated."""
    texture_roughness: str = ""
    """Roughness map (linear, 0..1), or ``""`` for the constant ``roughness``."""
    texture_normal: str = ""
    """Tangent-space normal map, or ``""``; used (like a pattern's bump) only when relief is on."""
    texture_normal_convention: str = ""
    """``gl`` (OpenGL, +y up: ambientCG ``NormalGL``, Poly Haven ``nor_gl``) or ``dx`` (green flipped)."""
    texture_displacement: str = ""
    """Height map 0..1 (relief through a bump of ``bump`` strength when there is no normal map)."""
    texture_family: str = ""
    """The family guessed from the texture folder's name (``scenes.materials.texture_family``)."""
    texture_nir: tuple[float, float] = (0.0, 0.0)
    """``(a, b)``: NIR reflectance = clip(a + b * luminance of the colour map) per pixel."""


@dataclasses.dataclass(frozen=True)
class ObjectSpec:
    """One mesh object. Its extents are ``size_m`` before rotation, centred on ``location_m``."""

    instance_id: int
    """1..65535; written to ``instance.png`` (0 = background)."""
    name: str
    """Unique object name, e.g. ``"o0012_chair_leg"``."""
    shape: str
    """One of SHAPES. ``plane`` is a zero-thickness quad in its local xy plane; ``blob`` is a
    displaced icosphere; ``mesh`` loads ``mesh_path`` and fits it into ``size_m``."""
    location_m: tuple[float, float, float]
    """Centre of the object's bounding box in world coordinates, metres."""
    rotation_deg: tuple[float, float, float]
    """XYZ Euler rotation, degrees."""
    size_m: tuple[float, float, float]
    """Full extents along the local x, y, z axes, metres (> 0; z ignored for ``plane``)."""
    material_id: int
    """The :class:`MaterialSpec` this object uses."""
    group: str
    """Composition it belongs to (``"chair_02"``, ``"car_01"``, ``"room"``); instances of one group
    share it."""
    role: str
    """Semantic role (``"wall"``, ``"leg"``, ``"pole"``, ``"wire"``, ``"clutter"``, ...)."""
    bevel_m: float = 0.0
    """Bevel width in metres (0 = sharp edges)."""
    subdivision: int = 0
    """Catmull-Clark subdivision levels, 0..3."""
    displacement_m: float = 0.0
    """Amplitude of the normal displacement, metres (0 = none)."""
    displacement_seed: int = 0
    """Seed of the displacement pattern, 0..2**31-1."""
    mesh_path: str = ""
    """For ``shape == "mesh"``: path of an OBJ/PLY/glTF file (absolute, or relative to the recipe)."""
    uv_offset_m: tuple[float, float] = (0.0, 0.0)
    """Offset of the object's texture coordinates, metres (so that objects sharing a material do
    not show the same patch of its pattern)."""
    mesh_fit: str = "stretch"
    """How a ``mesh`` fills ``size_m``: ``stretch`` (each axis scaled to the box) or ``uniform``
    (one scale, proportions kept, the largest that fits; centred in x and y, resting on the box's
    bottom face): user models of ``[assets] models``."""

    def bounds_axes(self) -> tuple[tuple[float, float, float], tuple[tuple[float, ...], ...]]:
        """Half extents and the 3x3 rotation (rows = world coords of local axes, as columns)."""
        half = tuple(0.5 * s for s in self.size_m)
        return half, rotation_matrix_deg(self.rotation_deg)


@dataclasses.dataclass(frozen=True)
class LightSpec:
    """A light. Blender units for the visible part; explicit NIR figures for the sensor side."""

    kind: str
    """``"sun"`` (directional), ``"point"`` or ``"area"`` (square, facing its local -z)."""
    name: str
    """Unique light name."""
    location_m: tuple[float, float, float]
    """Position, metres (ignored for ``sun``)."""
    rotation_deg: tuple[float, float, float]
    """XYZ Euler rotation of the light's -z (emission) axis, degrees (sun and area)."""
    strength: float
    """Blender strength: sun irradiance in W/m^2 (0..20), point/area power in W (0..5000)."""
    color: tuple[float, float, float]
    """Linear RGB tint, 0..1."""
    size_m: float
    """Point radius or area side length, metres; for ``sun`` the angular diameter in degrees."""
    nir_strength: float
    """At the sensor wavelength: sun spectral irradiance W m^-2 nm^-1 (clear sky ~0.3-0.8);
    point/area spectral radiant intensity W sr^-1 nm^-1 (LED lamps ~0)."""


@dataclasses.dataclass(frozen=True)
class WorldSpec:
    """Uniform sky / ambient light."""

    sky_color: tuple[float, float, float]
    """Linear RGB of the background, 0..1."""
    sky_strength: float
    """Blender background strength, 0..10."""
    nir_sky_radiance: float
    """Sky spectral radiance at the sensor wavelength, W m^-2 sr^-1 nm^-1 (0 indoors)."""
    sky_model: str = "uniform"
    """``uniform`` (``sky_color`` times ``sky_strength``) or ``multiple_scattering`` (Blender's
    physical Sky Texture for the sun below, times ``sky_strength``; ``sky_color`` is then only the
    preview colour)."""
    sun_elevation_deg: float = 45.0
    """Sun elevation that the physical sky is computed for, degrees (-90..90; below 0: twilight)."""
    sun_azimuth_deg: float = 0.0
    """Sun azimuth of the physical sky, degrees counter-clockwise from +x (as the sun light's)."""
    aerosol_density: float = 1.0
    """Aerosol density of the physical sky, Blender's units (1 = its default), 0..10."""
    hdri_path: str = ""
    """An equirectangular environment map (``[assets] hdris``, absolute path) that replaces the
    uniform sky colour for lighting and background; ``""`` = none."""
    hdri_rotation_deg: float = 0.0
    """Rotation of the environment map about world +z, degrees (Blender Mapping node rotation)."""
    hdri_strength: float = 1.0
    """Multiplier of the environment map's radiance (Blender Background strength)."""


@dataclasses.dataclass(frozen=True)
class AssetSpec:
    """One file of a user asset library that the frame uses (``SceneSpec.assets``)."""

    library: str
    """``textures``, ``hdris`` or ``models``."""
    root: str
    """The library folder (absolute)."""
    path: str
    """The file, relative to ``root`` (POSIX separators)."""
    sha256: str
    """SHA-256 of the file's bytes when the frame was sampled: a replay checks it."""
    size_bytes: int
    """File size, bytes."""


@dataclasses.dataclass(frozen=True)
class CameraSpec:
    """A pinhole camera with a centred principal point and square pixels."""

    width: int
    """Image width in pixels, 8..8192."""
    height: int
    """Image height in pixels, 8..8192."""
    hfov_deg: float
    """Horizontal field of view, degrees (10..150)."""
    world_from_camera: tuple[tuple[float, ...], ...]
    """4x4 camera-to-world transform, OpenCV camera axes (x right, y down, z forward)."""
    clip_start_m: float
    """Near clip, metres."""
    clip_end_m: float
    """Far clip, metres; nothing beyond is rendered (mask 0)."""
    distortion: tuple[float, float, float, float, float] = (0.0, 0.0, 0.0, 0.0, 0.0)
    """OpenCV lens distortion ``k1, k2, p1, p2, k3`` of the image (``frameio.lens``); all 0 = pinhole.
    K (from ``hfov_deg``) stays the distorted image's K; ``camera.json`` records the coefficients."""

    @property
    def fx_px(self) -> float:
        return self.width / (2.0 * math.tan(math.radians(self.hfov_deg) / 2.0))

    def K(self) -> list[list[float]]:
        """OpenCV intrinsics: f = W / (2 tan(hfov/2)), cx = W/2 - 0.5, cy = H/2 - 0.5."""
        f = self.fx_px
        return intrinsics(f, f, self.width / 2.0 - 0.5, self.height / 2.0 - 0.5).tolist()


METERINGS = ("mean_log", "percentile")


@dataclasses.dataclass(frozen=True)
class PhotoSpec:
    """What the camera does to the linear render before ``rgb.png`` is written (``[photo]``).

    The defaults change nothing: rgb.png is the render through the view transform. Ground truth is
    never touched by any of it.
    """

    auto_exposure: bool = False
    """Scale the linear render so that the metered luminance equals ``exposure_target``."""
    exposure_metering: str = "mean_log"
    """``mean_log`` (geometric mean of the luminance) or ``percentile`` (its ``exposure_percentile``)."""
    exposure_percentile: float = 97.0
    """Percentile of the luminance metered by ``percentile`` metering, 1..100."""
    exposure_target: float = 0.18
    """Metered linear luminance after exposure (0.18 = mid grey for ``mean_log``), 0.001..10."""
    exposure_compensation_ev: float = 0.0
    """Stops added after metering (under/over-exposure), -4..4."""
    exposure_max_ev: float = 8.0
    """Largest |log2 scale| auto exposure may apply, stops, 0..16."""
    noise_shot: float = 0.0
    """Shot noise: std at linear value 1 (variance noise_shot^2 * value, Poisson-like), 0..0.5."""
    noise_read: float = 0.0
    """Read noise: std in linear units, signal independent, 0..0.5."""
    noise_seed: int = 0
    """Seed of the noise, 0..2**31-1 (the same seed gives the same rgb.png)."""
    white_balance_kelvin: float = 6504.0
    """Colour temperature the camera white-balances for; the render is neutral at 6504 K (D65),
    a lower value tints rgb.png blue, a higher one orange. 2000..20000."""
    jpeg_quality: int = 0
    """JPEG quality (IJG scale) of the compression round trip of rgb.png, 1..100; 0 = none."""
    vignetting: float = 0.0
    """Share of the natural cos^4 falloff left after the camera's lens-shading correction, 0..1
    (0 = none; each pixel gets ``1 - vignetting (1 - cos^4 theta)`` of its light, theta its ray's
    angle to the optical axis)."""
    defocus_sigma_frac: float = 0.0
    """Defocus: std of a Gaussian point spread as a fraction of the image width, 0..0.02 (0 =
    sharp; 0.001 = 0.64 px at 640 px). A fraction, like the blur circle on the sensor, so that a
    recipe blurs alike at every render resolution."""
    motion_blur_frac: float = 0.0
    """Camera shake during the exposure: length of a straight streak as a fraction of the image
    width, 0..0.1 (0 = none; 0.005 = 3.2 px at 640 px)."""
    motion_blur_angle_deg: float = 0.0
    """Direction of the streak in the image, degrees from +u towards +v, 0..180."""
    sharpen_amount: float = 0.0
    """The camera's edge enhancement (unsharp mask on luma, after the view transform and before
    JPEG): each pixel gains ``sharpen_amount`` times its luma minus a Gaussian blur of it, 0..4
    (0 = none; phone and webcam ISPs sharpen by about 0.5-1.5)."""
    sharpen_sigma_px: float = 1.0
    """Std of that blur, pixels of rgb.png, 0.3..5 (the width of the halo the sharpening draws).
    In pixels, not a fraction of the width: an ISP sharpens its output pixels."""

    @property
    def active(self) -> bool:
        """Whether any effect is on (else rgb.png is the plain render)."""
        return (
            self.auto_exposure
            or self.exposure_compensation_ev != 0.0
            or self.noise_shot > 0
            or self.noise_read > 0
            or self.white_balance_kelvin != 6504.0
            or self.jpeg_quality > 0
            or self.vignetting > 0
            or self.defocus_sigma_frac > 0
            or self.motion_blur_frac > 0
            or self.sharpen_amount > 0
        )


@dataclasses.dataclass(frozen=True)
class SceneSpec:
    """One frame's scene, fully determined by (recipe, dataset_seed, index)."""

    spec_version: int
    """Format version of this structure (SPEC_VERSION)."""
    recipe: str
    """Recipe name (``[recipe] name``)."""
    recipe_sha256: str
    """SHA-256 of the recipe file's bytes: a spec is only reproducible from the same recipe."""
    dataset_seed: int
    """The batch seed, >= 0."""
    index: int
    """Frame index in the dataset, >= 0."""
    frame_entropy: tuple[int, ...]
    """``SeedSequence(dataset_seed, spawn_key=(index,))`` entropy and spawn key, for replay."""
    camera_attempts: int
    """How many camera poses were rejected before this one (+1)."""
    camera: CameraSpec
    """The camera."""
    world: WorldSpec
    """Sky and ambient."""
    materials: tuple[MaterialSpec, ...]
    """All materials, ``material_id`` 1..N in order."""
    objects: tuple[ObjectSpec, ...]
    """All objects, ``instance_id`` 1..M in order."""
    lights: tuple[LightSpec, ...]
    """All lights."""
    photo: PhotoSpec = PhotoSpec()
    """The camera's photo pipeline on rgb.png (optics, exposure, noise, white balance, JPEG)."""
    assets: tuple[AssetSpec, ...] = ()
    """User asset files the frame uses (textures, environment map, models), sorted by path."""

    def material(self, material_id: int) -> MaterialSpec:
        return self.materials[material_id - 1]

    def to_dict(self) -> dict[str, Any]:
        return dataclasses.asdict(self)

    @staticmethod
    def from_dict(data: dict[str, Any]) -> SceneSpec:
        return _from_dict(SceneSpec, data, "spec")


def _tuplify(value: Any) -> Any:
    if isinstance(value, list):
        return tuple(_tuplify(v) for v in value)
    return value


def _from_dict(cls, data: Any, where: str):
    if not isinstance(data, dict):
        raise FrameError(f"{where}: expected an object for {cls.__name__}, got {type(data).__name__}")
    fields = {f.name: f for f in dataclasses.fields(cls)}
    unknown = set(data) - set(fields)
    if unknown:
        raise FrameError(f"{where}: unknown key(s) {sorted(unknown)} for {cls.__name__}")
    kwargs = {}
    nested = {"camera": CameraSpec, "world": WorldSpec, "photo": PhotoSpec}
    seqs = {"materials": MaterialSpec, "objects": ObjectSpec, "lights": LightSpec, "assets": AssetSpec}
    for name, f in fields.items():
        if name not in data:
            if f.default is dataclasses.MISSING:
                raise FrameError(f"{where}: missing key '{name}' for {cls.__name__}")
            continue
        value = data[name]
        if cls is SceneSpec and name in nested:
            value = _from_dict(nested[name], value, f"{where}.{name}")
        elif cls is SceneSpec and name in seqs:
            value = tuple(_from_dict(seqs[name], v, f"{where}.{name}[{i}]") for i, v in enumerate(value))
        else:
            value = _tuplify(value)
        kwargs[name] = value
    return cls(**kwargs)


def spec_to_json(spec: SceneSpec) -> str:
    """Canonical JSON text of a spec (sorted keys, 2-space indent, trailing newline)."""
    return json.dumps(spec.to_dict(), indent=2, sort_keys=True) + "\n"


def spec_from_json(text: str) -> SceneSpec:
    """Parse and validate ``spec.json`` text (see :func:`validate_spec`); errors name the key path."""
    data = json.loads(text)
    if not isinstance(data, dict):
        raise FrameError(f"spec: expected a JSON object, got {type(data).__name__}")
    if data.get("spec_version") != SPEC_VERSION:
        raise FrameError(f"spec.spec_version: expected {SPEC_VERSION}, got {data.get('spec_version')!r}")
    for key in ("materials", "objects", "lights", "assets"):
        if key in data and not isinstance(data[key], list):
            raise FrameError(f"spec.{key}: expected a list, got {type(data[key]).__name__}")
    spec = SceneSpec.from_dict(data)
    validate_spec(spec)
    return spec


# --------------------------------------------------------------------------- validation

_RANGES: dict[tuple[str, str], tuple[float, float]] = {
    ("SceneSpec", "dataset_seed"): (0, 2**63 - 1),
    ("SceneSpec", "index"): (0, 999_999),
    ("SceneSpec", "camera_attempts"): (0, 10**9),
    ("CameraSpec", "width"): (8, 8192),
    ("CameraSpec", "height"): (8, 8192),
    ("CameraSpec", "hfov_deg"): (1.0, 179.0),
    ("CameraSpec", "clip_start_m"): (1e-6, 1e6),
    ("CameraSpec", "clip_end_m"): (1e-6, 1e9),
    ("CameraSpec", "distortion"): COEFF_RANGE,
    ("PhotoSpec", "exposure_percentile"): (1.0, 100.0),
    ("PhotoSpec", "exposure_target"): (0.001, 10.0),
    ("PhotoSpec", "exposure_compensation_ev"): (-4.0, 4.0),
    ("PhotoSpec", "exposure_max_ev"): (0.0, 16.0),
    ("PhotoSpec", "noise_shot"): (0.0, 0.5),
    ("PhotoSpec", "noise_read"): (0.0, 0.5),
    ("PhotoSpec", "noise_seed"): (0, 2**31 - 1),
    ("PhotoSpec", "white_balance_kelvin"): (2000.0, 20000.0),
    ("PhotoSpec", "jpeg_quality"): (0, 100),
    ("PhotoSpec", "vignetting"): (0.0, 1.0),
    ("PhotoSpec", "defocus_sigma_frac"): (0.0, 0.02),
    ("PhotoSpec", "motion_blur_frac"): (0.0, 0.1),
    ("PhotoSpec", "motion_blur_angle_deg"): (0.0, 180.0),
    ("PhotoSpec", "sharpen_amount"): (0.0, 4.0),
    ("PhotoSpec", "sharpen_sigma_px"): (0.3, 5.0),
    ("WorldSpec", "sky_color"): (0.0, 1.0),
    ("WorldSpec", "sky_strength"): (0.0, 1e3),
    ("WorldSpec", "nir_sky_radiance"): (0.0, 1e6),
    ("WorldSpec", "sun_elevation_deg"): (-90.0, 90.0),
    ("WorldSpec", "sun_azimuth_deg"): (-1e4, 1e4),
    ("WorldSpec", "aerosol_density"): (0.0, 10.0),
    ("MaterialSpec", "material_id"): (1, 65535),
    ("MaterialSpec", "base_color"): (0.0, 1.0),
    ("MaterialSpec", "nir_reflectance"): (0.0, 1.0),
    ("MaterialSpec", "roughness"): (0.0, 1.0),
    ("MaterialSpec", "metallic"): (0.0, 1.0),
    ("MaterialSpec", "transmission"): (0.0, 1.0),
    ("MaterialSpec", "ior"): (1.0, 3.0),
    ("ObjectSpec", "instance_id"): (1, 65535),
    ("ObjectSpec", "size_m"): (0.0, 1e5),
    ("ObjectSpec", "bevel_m"): (0.0, 1e3),
    ("ObjectSpec", "subdivision"): (0, 3),
    ("ObjectSpec", "displacement_m"): (0.0, 1e3),
    ("ObjectSpec", "displacement_seed"): (0, 2**31 - 1),
    ("WorldSpec", "hdri_rotation_deg"): (-360.0, 360.0),
    ("WorldSpec", "hdri_strength"): (0.0, 1e3),
    ("AssetSpec", "size_bytes"): (0, 2**62),
    ("LightSpec", "strength"): (0.0, 1e7),
    ("LightSpec", "color"): (0.0, 1.0),
    ("LightSpec", "size_m"): (0.0, 1e4),
    ("LightSpec", "nir_strength"): (0.0, 1e6),
}
"""(class, field) -> inclusive (lo, hi) of a hand-edited value (numbers, or every element of a tuple)."""


def _bad(where: str, value: Any, expected: str) -> FrameError:
    shown = repr(value)
    return FrameError(f"{where}: expected {expected}, got {shown[:80]}{'...' if len(shown) > 80 else ''}")


def _check_number(where: str, value: Any, kind: str, lo_hi: tuple[float, float] | None) -> None:
    if kind == "int":
        ok = isinstance(value, int) and not isinstance(value, bool)
    else:
        ok = isinstance(value, int | float) and not isinstance(value, bool) and math.isfinite(value)
    if not ok:
        raise _bad(where, value, "an integer" if kind == "int" else "a finite number")
    if lo_hi is not None and not lo_hi[0] <= value <= lo_hi[1]:
        raise _bad(where, value, f"a value in [{lo_hi[0]:g}, {lo_hi[1]:g}]")


def _check_value(where: str, value: Any, annotation: str, lo_hi) -> None:
    """Check ``value`` against a field annotation string of this module (``int``, ``float``,
    ``str``, ``tuple[float, float, float]``, ``tuple[int, ...]``, ``tuple[tuple[float, ...], ...]``)."""
    ann = annotation.replace(" ", "")
    if ann in ("int", "float"):
        _check_number(where, value, ann, lo_hi)
    elif ann == "bool":
        if not isinstance(value, bool):
            raise _bad(where, value, "true or false")
    elif ann == "str":
        if not isinstance(value, str):
            raise _bad(where, value, "a string")
    elif ann.startswith("tuple[tuple["):
        if not isinstance(value, tuple) or not all(isinstance(r, tuple) for r in value):
            raise _bad(where, value, "a list of lists of numbers")
        for i, row in enumerate(value):
            for j, x in enumerate(row):
                _check_number(f"{where}[{i}][{j}]", x, "float", lo_hi)
    elif ann.startswith("tuple["):
        items = ann[len("tuple[") : -1].split(",")
        if not isinstance(value, tuple) or (items[-1] != "..." and len(value) != len(items)):
            n = "a list of numbers" if items[-1] == "..." else f"a list of {len(items)} numbers"
            raise _bad(where, value, n)
        for i, x in enumerate(value):
            _check_number(f"{where}[{i}]", x, items[0], lo_hi)


def _check_fields(obj: Any, where: str) -> None:
    for f in dataclasses.fields(obj):
        if f.name in ("camera", "world", "materials", "objects", "lights", "photo", "assets"):
            continue
        lo_hi = _RANGES.get((type(obj).__name__, f.name))
        _check_value(f"{where}.{f.name}", getattr(obj, f.name), str(f.type), lo_hi)


def _check_name(where: str, name: str, seen: set[str]) -> None:
    # Names become file names (scene/meshes/<name>.ply): a plain, unique name, never a path.
    if not name or name.startswith(".") or any(c in name for c in "/\\\0<>&\"'") or name != name.strip():
        raise _bad(where, name, "a plain name (no '/', '\\', quotes, '<>&', leading '.' or edge spaces)")
    if name in seen:
        raise _bad(where, name, "a name not used by another entry")
    seen.add(name)


def _check_camera(cam: CameraSpec) -> None:
    if cam.clip_end_m <= cam.clip_start_m:
        raise _bad("spec.camera.clip_end_m", cam.clip_end_m, f"more than clip_start_m = {cam.clip_start_m}")
    m = cam.world_from_camera
    if len(m) != 4 or any(len(r) != 4 for r in m):
        raise _bad("spec.camera.world_from_camera", m, "a 4x4 matrix")
    if [float(x) for x in m[3]] != [0.0, 0.0, 0.0, 1.0]:
        raise _bad("spec.camera.world_from_camera[3]", m[3], "the row [0, 0, 0, 1]")
    r = [[float(x) for x in row[:3]] for row in m[:3]]
    for i in range(3):
        for j in range(3):
            dot = sum(r[k][i] * r[k][j] for k in range(3))
            if abs(dot - (1.0 if i == j else 0.0)) > 1e-4:
                raise _bad("spec.camera.world_from_camera", m, "a rigid transform (orthonormal rotation)")
    problem = fold_problem(cam.distortion, cam.K(), cam.width, cam.height)
    if problem:
        raise _bad(
            "spec.camera.distortion", cam.distortion, f"a lens that does not fold the image ({problem})"
        )


def validate_spec(spec: SceneSpec) -> None:
    """Raise :class:`FrameError` (a ``ValueError``) naming the first key of a (hand-edited) spec that
    is wrong: types, ranges, shape and light kinds, material references, unique plain names, a rigid
    camera pose."""
    _check_fields(spec, "spec")
    _check_fields(spec.camera, "spec.camera")
    _check_camera(spec.camera)
    _check_fields(spec.world, "spec.world")
    _check_fields(spec.photo, "spec.photo")
    if spec.photo.exposure_metering not in METERINGS:
        raise _bad(
            "spec.photo.exposure_metering", spec.photo.exposure_metering, f"one of {', '.join(METERINGS)}"
        )
    if spec.world.sky_model not in SKY_MODELS:
        raise _bad("spec.world.sky_model", spec.world.sky_model, f"one of {', '.join(SKY_MODELS)}")
    names: set[str] = set()
    for i, m in enumerate(spec.materials):
        where = f"spec.materials[{i}]"
        _check_fields(m, where)
        if m.material_id != i + 1:
            raise _bad(f"{where}.material_id", m.material_id, f"{i + 1} (materials are numbered 1..N)")
        _check_name(f"{where}.name", m.name, names)
    names = set()
    for i, o in enumerate(spec.objects):
        where = f"spec.objects[{i}]"
        _check_fields(o, where)
        if o.instance_id != i + 1:
            raise _bad(f"{where}.instance_id", o.instance_id, f"{i + 1} (objects are numbered 1..M)")
        if o.shape not in SHAPES:
            raise _bad(f"{where}.shape", o.shape, f"one of {', '.join(SHAPES)}")
        if not 1 <= o.material_id <= len(spec.materials):
            raise _bad(f"{where}.material_id", o.material_id, f"a material id in 1..{len(spec.materials)}")
        flat = o.size_m[:2] if o.shape == "plane" else o.size_m
        if any(v <= 0 for v in flat):
            raise _bad(f"{where}.size_m", o.size_m, "extents > 0 metres")
        if o.shape == "mesh" and not o.mesh_path:
            raise _bad(f"{where}.mesh_path", o.mesh_path, "a mesh file path (shape is 'mesh')")
        if o.mesh_fit not in ("stretch", "uniform"):
            raise _bad(f"{where}.mesh_fit", o.mesh_fit, "stretch or uniform")
        _check_name(f"{where}.name", o.name, names)
    for i, a in enumerate(spec.assets):
        _check_fields(a, f"spec.assets[{i}]")
        if a.library not in ("textures", "hdris", "models"):
            raise _bad(f"spec.assets[{i}].library", a.library, "textures, hdris or models")
        if not re.fullmatch(r"[0-9a-f]{64}", a.sha256):
            raise _bad(f"spec.assets[{i}].sha256", a.sha256, "64 lower-case hex digits")
    names = set()
    for i, light in enumerate(spec.lights):
        where = f"spec.lights[{i}]"
        _check_fields(light, where)
        if light.kind not in LIGHT_KINDS:
            raise _bad(f"{where}.kind", light.kind, f"one of {', '.join(LIGHT_KINDS)}")
        _check_name(f"{where}.name", light.name, names)


def rotation_matrix_deg(rotation_deg: tuple[float, float, float]) -> tuple[tuple[float, ...], ...]:
    """Blender's XYZ Euler rotation matrix (R = Rz @ Ry @ Rx) as nested tuples."""
    ax, ay, az = (math.radians(a) for a in rotation_deg)
    cx, sx, cy, sy, cz, sz = (
        math.cos(ax),
        math.sin(ax),
        math.cos(ay),
        math.sin(ay),
        math.cos(az),
        math.sin(az),
    )
    return (
        (cy * cz, sx * sy * cz - cx * sz, cx * sy * cz + sx * sz),
        (cy * sz, sx * sy * sz + cx * cz, cx * sy * sz - sx * cz),
        (-sy, sx * cy, cx * cy),
    )


def read_spec(folder_or_file) -> SceneSpec:
    """The :class:`SceneSpec` of a frame (its folder or its ``spec.json``); errors name the file
    and key. (frameio, the layer below, knows the file's name and writes it atomically; what a
    spec is belongs here.)"""
    from pathlib import Path

    path = Path(folder_or_file)
    if path.is_dir():
        path = path / SPEC
    if not path.is_file():
        raise FrameError(f"{path}: file not found")
    try:
        return spec_from_json(path.read_text(encoding="utf-8"))
    except (ValueError, KeyError, TypeError) as exc:
        raise FrameError(f"{path}: not a valid spec.json ({exc})") from None


def write_spec(folder, spec: SceneSpec):
    """Write ``<folder>/spec.json`` atomically (sorted JSON) and return its path."""
    from pathlib import Path

    return atomic_write_text(Path(folder) / SPEC, spec_to_json(spec))
