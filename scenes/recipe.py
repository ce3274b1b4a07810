"""Recipes: TOML files that state every distribution a scene is sampled from.

A recipe is validated strictly against :data:`SCHEMAS` before anything is sampled: an unknown
section or key, a wrong type or an out-of-range value raises :class:`RecipeError` whose message
starts with ``<file>: <key.path>:``.

A numeric field takes a constant or a distribution (inline table, exactly one of):

- ``1.5``                                   constant
- ``{uniform = [lo, hi]}``                  uniform on [lo, hi]
- ``{loguniform = [lo, hi]}``               log-uniform on [lo, hi] (lo > 0)
- ``{normal = [mean, std]}``                normal, clipped to the field's range
- ``{choice = [a, b, ...], weights = [..]}`` one of the values (weights optional)
- integer fields: ``3``, ``{int = [lo, hi]}`` (inclusive) or ``{choice = [...]}``

A colour field takes ``[r, g, b]`` (linear, 0..1), ``{uniform = [[r,g,b], [r,g,b]]}`` (per channel)
or ``{choice = [[r,g,b], ...]}``. A material field names a class of ``[materials.<class>]`` or
``{choice = ["class", ...], weights = [...]}``.
"""

from __future__ import annotations

import hashlib
import math
import tomllib
from collections.abc import Mapping
from pathlib import Path

from scenes.assets import AssetError, AssetLibrary, scan_library
from scenes.camera_pose import CAPTURE_MODELS
from scenes.layouts import LAYOUTS
from scenes.materials import PATTERNS
from scenes.objects import OBJECTS
from scenes.palettes import PALETTES, albedo_problem
from scenes.schema import CHOICE, PRIMITIVES, C, Dist, F, Field, I, Layout, M, Recipe, RecipeError

# --------------------------------------------------------------------------- schema

MATERIAL_FIELDS: dict[str, Field] = {
    "base_color": C(doc="linear RGB albedo seen by the RGB camera"),
    "nir_reflectance": F(0.0, 1.0, doc="reflectance at ~905-940 nm seen by the dToF sensor"),
    "roughness": F(0.0, 1.0, 0.5, "principled roughness"),
    "metallic": F(0.0, 1.0, 0.0, "0 dielectric .. 1 metal"),
    "transmission": F(0.0, 1.0, 0.0, "0 opaque .. 1 clear glass"),
    "ior": F(1.0, 3.0, 1.5, "index of refraction"),
    "pattern": Field(
        "pattern",
        default="none",
        doc="procedural texture family (wood, tiles, brick, concrete, plaster, fabric, carpet, leather, "
        "paper, cardboard, print, marble, brushed_metal, painted_metal, plastic, asphalt, pavement, "
        "foliage; none = uniform), or a choice of them",
    ),
    "pattern_scale": F(0.1, 10.0, 1.0, "multiplier of the family's feature size (planks, tiles, weave)"),
    "pattern_contrast": F(0.0, 2.0, 1.0, "multiplier of the family's colour/NIR contrast and variation"),
    "wear": F(-1.0, 1.0, -1.0, "scratches, dust, markings 0..1; -1 = the family's own range"),
    "palette": CHOICE(
        ("", *PALETTES),
        "measured colour distribution the base colour is drawn from (scenes/palettes.py: "
        f"{', '.join(PALETTES)}); replaces base_color, and gives nir_reflectance by the family's "
        "visible->NIR relation unless the class sets it; empty = base_color",
    ),
    "palette_albedo": Field(
        "range",
        0.0,
        1.0,
        [0.0, 1.0],
        "[lo, hi]: luminance albedo (CIE Y, LRV/100) the palette draws are kept within",
    ),
}

COMMON: dict[str, dict[str, Field]] = {
    "recipe": {
        "name": Field("str", doc="recipe name, recorded in spec.json"),
        "layout": Field("str", choices=tuple(LAYOUTS), doc="scene generator"),
        "description": Field("str", default="", doc="free text"),
        "renderer": CHOICE(
            ("cycles", "mitsuba"),
            "who renders rgb.png and the ground truth when `dtof render --renderer` is not given: "
            "Blender's Cycles, or Mitsuba 3 from the exported scene (at equal noise 2.6x faster on "
            "the furnished room, 3.4x slower on the glass tabletop; docs/benchmarks.md)",
        ),
    },
    "camera": {
        "width": I(8, 8192, doc="image width, pixels"),
        "height": I(8, 8192, doc="image height, pixels"),
        "hfov_deg": F(10.0, 150.0, doc="horizontal field of view, degrees"),
        "height_m": F(0.05, 50.0, doc="camera height above the ground/table top, metres"),
        "pitch_deg": F(-89.0, 89.0, doc="elevation of the optical axis, degrees (negative = down)"),
        "roll_deg": F(-45.0, 45.0, 0.0, "roll about the optical axis, degrees"),
        "clip_start_m": F(0.001, 10.0, 0.01, "near clip, metres"),
        "clip_end_m": F(1.0, 10000.0, 200.0, "far clip, metres (beyond = no hit)"),
        "min_clearance_m": F(0.0, 5.0, 0.2, "reject poses closer than this to any object's box"),
        "min_view_distance_m": F(0.0, 10.0, 0.3, "rays hitting closer than this count as blocked"),
        "max_blocked_fraction": F(0.0, 1.0, 0.3, "reject poses with more blocked test rays"),
        "max_attempts": I(1, 10000, 200, "pose attempts before the frame fails"),
        "capture": CHOICE(
            ("custom", *CAPTURE_MODELS),
            "capture model (scenes/camera_pose.py): phone 1.2-1.7 m, pitch mostly -30..+10 deg, "
            "roll within 8 deg; robot 0.3-1.0 m; car 1.4-1.8 m, nearly level. Gives height_m, "
            "pitch_deg and roll_deg when the recipe leaves them out and clips pitch and roll to "
            "the model's limits; custom = the recipe's keys as they are",
        ),
        "max_surface_fraction": F(
            0.0,
            1.0,
            0.6,
            "reject poses whose 16x12 ray grid hits one object with more rays than this; 1 = off",
        ),
        "surface_attempts": I(
            0, 10000, 40, "poses rejected by max_surface_fraction before the best one is taken"
        ),
        "k1": F(-1.0, 1.0, 0.0, "OpenCV radial distortion k1 (negative = barrel); 0 = pinhole"),
        "k2": F(-1.0, 1.0, 0.0, "OpenCV radial distortion k2"),
        "k3": F(-1.0, 1.0, 0.0, "OpenCV radial distortion k3"),
        "p1": F(-0.05, 0.05, 0.0, "OpenCV tangential distortion p1"),
        "p2": F(-0.05, 0.05, 0.0, "OpenCV tangential distortion p2"),
    },
    "world": {
        "sky_color": C([0.6, 0.7, 0.9], "linear RGB of the sky/background"),
        "sky_strength": F(0.0, 10.0, 1.0, "Blender background strength"),
        "nir_sky_radiance": F(0.0, 1.0, 0.0, "sky radiance at the sensor wavelength, W m^-2 sr^-1 nm^-1"),
        "sky": CHOICE(
            ("uniform", "physical"),
            "uniform: sky_color * sky_strength; physical: Blender's Multiple Scattering sky "
            "for the sun's position (sky_color unused; sky_strength multiplies it, 1 = as bright "
            "as the model relative to the sun), nir_sky_radiance follows the sun's elevation",
        ),
    },
    "sun": {
        "probability": F(0.0, 1.0, 1.0, "chance that the scene has a sun"),
        "strength": F(0.0, 20.0, 3.0, "sun irradiance, W/m^2 (Blender units)"),
        "elevation_deg": F(0.0, 90.0, 45.0, "sun elevation above the horizon, degrees"),
        "azimuth_deg": F(-360.0, 360.0, {"uniform": [0.0, 360.0]}, "sun azimuth, degrees"),
        "angle_deg": F(0.0, 10.0, 0.53, "angular diameter, degrees"),
        "color": C([1.0, 0.96, 0.9], "linear RGB tint"),
        "nir_irradiance": F(0.0, 2.0, 0.5, "spectral irradiance at the sensor wavelength, W m^-2 nm^-1"),
        "position": CHOICE(
            ("elevation", "clock"),
            "elevation: elevation_deg / azimuth_deg; clock: from time_of_day_h, day_of_year, "
            "latitude_deg and north_deg (scenes/sun.py)",
        ),
        "time_of_day_h": F(0.0, 24.0, 12.0, "local apparent solar time, hours (12 = solar noon; clock)"),
        "day_of_year": I(1, 366, 172, "day of the year, 1 = 1 January (clock)"),
        "latitude_deg": F(-90.0, 90.0, 45.0, "latitude, degrees, north positive (clock)"),
        "min_elevation_deg": F(
            -90.0, 90.0, -90.0, "clock: redraw day/time/latitude while the sun is lower than this, degrees"
        ),
        "north_deg": F(
            -360.0,
            360.0,
            {"uniform": [0.0, 360.0]},
            "direction of geographic north in the scene, "
            "degrees counter-clockwise from +x (clock; the street runs along +y)",
        ),
        "physical": Field(
            "bool",
            default=False,
            doc="strength, color and nir_irradiance are the sun at air mass 1.5 (elevation 41.8 deg) "
            "and follow the elevation (Beer-Lambert, Kasten-Young air mass): weak and warm when low",
        ),
        "aerosol_optical_depth": F(0.0, 2.0, 0.1, "aerosol optical depth at 550 nm (physical sun/sky)"),
    },
    "photo": {
        "auto_exposure": Field(
            "bool",
            default=False,
            doc="scale the linear render so that the metered luminance hits exposure_target",
        ),
        "exposure_metering": CHOICE(
            ("mean_log", "percentile"),
            "mean_log = geometric mean luminance, percentile = its exposure_percentile",
        ),
        "exposure_percentile": F(1.0, 100.0, 97.0, "luminance percentile metered by percentile metering"),
        "exposure_target": F(0.001, 10.0, 0.18, "metered linear luminance after exposure (0.18 = mid grey)"),
        "exposure_compensation_ev": F(
            -4.0, 4.0, 0.0, "stops added after metering (also without auto_exposure)"
        ),
        "exposure_max_ev": F(0.0, 16.0, 8.0, "largest correction auto exposure may apply, stops"),
        "noise_shot": F(0.0, 0.5, 0.0, "shot noise std at linear value 1 (variance noise_shot^2 * value)"),
        "noise_read": F(0.0, 0.5, 0.0, "read noise std, linear units"),
        "white_balance_kelvin": F(
            2000.0,
            20000.0,
            6504.0,
            "colour temperature the camera balances for; 6504 = neutral, lower = bluer, higher = more orange",
        ),
        "jpeg": Field("bool", default=False, doc="JPEG-compress rgb.png (the file stays a PNG)"),
        "jpeg_quality": I(1, 100, 90, "JPEG quality (IJG scale) when jpeg = true"),
        "vignetting": F(
            0.0, 1.0, 0.0, "share of the cos^4 falloff left after lens-shading correction (0 = none)"
        ),
        "defocus_sigma_frac": F(
            0.0, 0.02, 0.0, "defocus: std of a Gaussian point spread, fraction of the image width"
        ),
        "motion_blur_frac": F(
            0.0, 0.1, 0.0, "camera shake: length of a straight motion streak, fraction of the image width"
        ),
        "motion_blur_angle_deg": F(0.0, 180.0, 0.0, "direction of the streak, degrees from +u towards +v"),
        "sharpen_amount": F(
            0.0,
            4.0,
            0.0,
            "edge enhancement: gain of the unsharp mask on luma after the view transform (0 = none)",
        ),
        "sharpen_sigma_px": F(0.3, 5.0, 1.0, "std of the unsharp mask's Gaussian, pixels of rgb.png"),
    },
}

ASSETS: dict[str, Field] = {
    "textures": Field(
        "path", default="", doc="folder of texture sets (ambientCG / Poly Haven layout), optional"
    ),
    "texture_probability": F(
        0.0, 1.0, 0.5, "share of opaque, non-metal material instances given a texture set"
    ),
    "texture_scale": F(0.1, 10.0, 1.0, "multiplier of the physical size of one texture image (per family)"),
    "hdris": Field("path", default="", doc="folder of .exr/.hdr environment maps, optional"),
    "hdri_probability": F(0.0, 1.0, 1.0, "chance that a frame is lit by an environment map"),
    "hdri_strength": F(0.0, 100.0, 1.0, "multiplier of the environment map's radiance"),
    "hdri_rotation_deg": F(-360.0, 360.0, {"uniform": [0.0, 360.0]}, "rotation about world z, degrees"),
    "models": Field("path", default="", doc="folder of OBJ/glTF/GLB/FBX/PLY/.blend models, optional"),
    "models_per_frame": I(0, 100, {"int": [1, 3]}, "user models placed in each frame"),
    "model_material": M("", "class of the models (required with models)"),
}
"""``[assets]``: optional user asset libraries (``scenes/assets.py``); folders relative to the recipe."""


def _schema(layout: Layout) -> dict[str, dict[str, Field]]:
    """The sections of a recipe of ``layout``: the common ones, ``[assets]``, then the layout's own
    tables (those of one section merged in order); its camera keys replace those it names."""
    schema = {**COMMON, "assets": ASSETS}
    common_camera = {k: f for k, f in COMMON["camera"].items() if k not in layout.camera_replaces}
    schema["camera"] = {**common_camera, **layout.camera}
    for table in layout.tables:
        schema[table.section] = {**schema.get(table.section, {}), **table.fields}
    return schema


SCHEMAS: dict[str, dict[str, dict[str, Field]]] = {name: _schema(lay) for name, lay in LAYOUTS.items()}
"""layout -> section -> key -> schema entry: what a recipe of each layout is validated against."""


# --------------------------------------------------------------------------- recipe


def load_recipe(path: str | Path) -> Recipe:
    """Read and validate a recipe TOML file; raises :class:`RecipeError` naming file and key."""
    path = Path(path)
    try:
        raw = path.read_bytes()
    except FileNotFoundError:
        raise RecipeError(f"{path}: recipe file not found") from None
    try:
        data = tomllib.loads(raw.decode("utf-8"))
    except (tomllib.TOMLDecodeError, UnicodeDecodeError) as exc:
        raise RecipeError(f"{path}: not valid TOML ({exc})") from None
    return parse_recipe(data, path, hashlib.sha256(raw).hexdigest())


def parse_recipe(data: dict, path: str | Path, sha256: str = "") -> Recipe:
    """Validate an already-parsed TOML dict (``path`` is used in messages only)."""
    where = str(path)

    def fail(key: str, msg: str):
        raise RecipeError(f"{where}: {key}: {msg}")

    recipe_table = data.get("recipe")
    if not isinstance(recipe_table, dict):
        fail("recipe", "missing [recipe] table")
    layout = recipe_table.get("layout")
    if layout not in SCHEMAS:
        fail("recipe.layout", f"must be one of {sorted(SCHEMAS)}, got {layout!r}")
    schema = SCHEMAS[layout]

    for section in data:
        if section not in schema and section != "materials":
            fail(section, f"unknown section (valid: {', '.join(sorted([*schema, 'materials']))})")

    materials: dict[str, dict[str, Dist]] = {}
    mats = data.get("materials")
    if not isinstance(mats, dict) or not mats:
        fail("materials", "needs at least one [materials.<class>] table")
    for cls, table in mats.items():
        key = f"materials.{cls}"
        if not isinstance(table, dict):
            fail(key, "must be a table")
        materials[cls] = _validate_material(table, key, fail)

    sections = {}
    for section, fields in schema.items():
        table = data.get(section, {})
        if not isinstance(table, dict):
            fail(section, "must be a table")
        if section == "camera":
            table = _with_capture(table, fields, fail)
        sections[section] = _validate_table(table, fields, section, fail, materials)
    path_str = str(path)
    base = Path(path).parent
    for section, fields in schema.items():
        for key, field in fields.items():
            if field.kind == "path" and sections[section][key]:
                p = Path(sections[section][key])
                p = (p if p.is_absolute() else base / p).resolve()
                if not p.is_dir():
                    what = "mesh folder" if key == "mesh_dir" else "folder"
                    fail(f"{section}.{key}", f"{what} {p} not found")
                sections[section][key] = str(p)
    library = _scan_assets(sections["assets"], fail)
    cam = sections["camera"]
    if cam["clip_start_m"].support()[1] >= cam["clip_end_m"].support()[0]:
        fail("camera.clip_end_m", "must exceed camera.clip_start_m")
    _check_lens(cam, fail)
    return Recipe(
        name=sections["recipe"]["name"],
        layout=layout,
        path=path_str,
        sha256=sha256,
        sections=sections,
        materials=materials,
        assets=library,
    )


def _with_capture(table: dict, fields: Mapping[str, Field], fail) -> dict:
    """The ``[camera]`` table with its capture model's defaults for the keys it leaves out; a
    height the recipe sets must stay inside the model's range (and above the floor)."""
    capture = _validate_plain(table.get("capture", "custom"), fields["capture"], "camera.capture", fail)
    model = CAPTURE_MODELS.get(capture)
    if model is None:
        return table
    out = {k: v for k, v in model["defaults"].items() if k in fields} | table
    if "height_m" in table and "height_m" in fields:
        dist = _validate_number(table["height_m"], fields["height_m"], "camera.height_m", fail)
        (lo, hi), (mlo, mhi) = dist.support(), model["height_m"]
        if lo < mlo or hi > mhi:
            fail(
                "camera.height_m",
                f"{lo:g}..{hi:g} m is outside the {capture} capture model's {mlo:g}..{mhi:g} m "
                '(capture = "custom" takes any height)',
            )
    return out


def _check_lens(cam: Mapping[str, Dist], fail) -> None:
    """Refuse radial distortion that can fold the image for some draw: ``d r_d / d r`` is linear in
    (k1, k2, k3), so its minimum over the recipe's ranges is at a corner of their box; checked out to
    the widest image corner the camera ranges allow (largest hfov, tallest aspect)."""
    import itertools

    from frameio.lens import radial_fold

    supports = [cam[k].support() for k in ("k1", "k2", "k3")]
    if all(lo == hi == 0 for lo, hi in supports):
        return
    tan_half = math.tan(math.radians(cam["hfov_deg"].support()[1]) / 2.0)
    aspect = cam["height"].support()[1] / cam["width"].support()[0]
    r_corner = tan_half * math.hypot(1.0, aspect)
    for k1, k2, k3 in itertools.product(*supports):
        problem = radial_fold(k1, k2, k3, r_corner)
        if problem:
            fail("camera.k1", f"with k1={k1:g}, k2={k2:g}, k3={k3:g}: {problem}")


def _scan_assets(table: dict, fail) -> AssetLibrary:
    """Scan the ``[assets]`` folders (already resolved); bad files fail naming them."""
    if table["models"] and not table["model_material"]:
        fail("assets.model_material", "required when assets.models is set (a material class)")
    try:
        return scan_library(table["textures"], table["hdris"], table["models"])
    except AssetError as exc:
        key = next(
            (k for k in ("textures", "hdris", "models") if table[k] and table[k] in str(exc)), "assets"
        )
        fail(f"assets.{key}" if key != "assets" else key, str(exc))


def _validate_material(table: dict, key: str, fail) -> dict:
    """One ``[materials.<class>]`` table. With a ``palette`` the class gives no ``base_color``
    (the palette draws it) and may leave out ``nir_reflectance`` (the palette's relation gives it);
    those fields are then ``None``."""
    palette = _validate_plain(table.get("palette", ""), MATERIAL_FIELDS["palette"], f"{key}.palette", fail)
    if not palette:
        if "palette_albedo" in table:
            fail(f"{key}.palette_albedo", "only goes with a palette (materials.<class>.palette)")
        return _validate_table(table, MATERIAL_FIELDS, key, fail, None)
    if "base_color" in table:
        fail(f"{key}.base_color", f"give base_color or palette ({palette!r}), not both")
    nir_from_palette = "nir_reflectance" not in table
    filled = {"base_color": [0.0, 0.0, 0.0], "nir_reflectance": 0.0, **table}
    out = _validate_table(filled, MATERIAL_FIELDS, key, fail, None)
    lo, hi = out["palette_albedo"]
    problem = albedo_problem(palette, lo, hi)
    if problem:
        fail(f"{key}.palette_albedo", problem)
    out["base_color"] = None
    if nir_from_palette:
        out["nir_reflectance"] = None
    return out


def _validate_range(value, field: Field, kp: str, fail) -> tuple[float, float]:
    """A ``[lo, hi]`` pair of numbers inside the field's bounds, not inverted."""
    if not (isinstance(value, list) and len(value) == 2 and all(_is_num(x) for x in value)):
        fail(kp, f"expected [lo, hi] numbers, got {value!r}")
    lo, hi = (float(x) for x in value)
    if not all(math.isfinite(x) and field.lo <= x <= field.hi for x in (lo, hi)):
        fail(kp, f"[{lo:g}, {hi:g}] must lie within [{field.lo:g}, {field.hi:g}]")
    if lo > hi:
        fail(kp, f"lower bound {lo:g} exceeds upper bound {hi:g} (an empty range)")
    return lo, hi


def _validate_table(table, fields, prefix, fail, materials):
    out = {}
    for key in table:
        if key not in fields:
            fail(f"{prefix}.{key}", f"unknown key (valid: {', '.join(sorted(fields))})")
    for key, field in fields.items():
        kp = f"{prefix}.{key}"
        if key in table:
            value = table[key]
        elif isinstance(field.default, str) and field.default.startswith("@"):
            value = _fallback(table, fields, field.default[1:])  # another key's value
        elif field.default is not None:
            value = field.default
        else:
            fail(kp, "required key missing")
        out[key] = _validate_value(value, field, kp, fail, materials)
    return out


def _fallback(table, fields, key):
    """The value of ``key`` in ``table`` (following its own ``@other`` default), for keys whose
    default is another key's value (``M("@pole_material")``)."""
    if key in table:
        return table[key]
    default = fields[key].default
    if isinstance(default, str) and default.startswith("@"):
        return _fallback(table, fields, default[1:])
    return default


def _is_num(v) -> bool:
    return isinstance(v, int | float) and not isinstance(v, bool)


def _validate_value(value, field: Field, kp: str, fail, materials):
    """One recipe value against its schema field: a plain value, a name (shape, material class,
    pattern family) or a distribution of one; see the module docstring."""
    kind = field.kind
    if kind in ("str", "path", "bool"):
        return _validate_plain(value, field, kp, fail)
    if kind == "range":
        return _validate_range(value, field, kp, fail)
    if kind == "material" and value == "" and field.default == "":
        return ""  # an optional material class left out
    if kind in ("shape", "material", "pattern"):
        return _validate_name(value, kind, kp, fail, materials)
    if kind == "color":
        return _validate_color(value, kp, fail)
    return _validate_number(value, field, kp, fail)


def _validate_plain(value, field: Field, kp: str, fail):
    kind = field.kind
    if kind == "str":
        if not isinstance(value, str):
            fail(kp, f"expected a string, got {type(value).__name__} {value!r}")
        if field.choices and value not in field.choices:
            fail(kp, f"must be one of {list(field.choices)}, got {value!r}")
        return value
    if kind == "path":
        if not isinstance(value, str):
            fail(kp, f"expected a path string, got {type(value).__name__}")
        return value
    if not isinstance(value, bool):
        fail(kp, f"expected true/false, got {type(value).__name__} {value!r}")
    return value


def _validate_name(value, kind: str, kp: str, fail, materials):
    """A shape / material class / pattern family name, or ``{choice = [...]}`` of them."""
    if kind == "shape":
        valid, what = PRIMITIVES + OBJECTS, "shape"
    elif kind == "pattern":
        valid, what = PATTERNS, "pattern"
    else:
        valid, what = tuple(sorted(materials or {})), "material class"

    def check(name, k):
        if not isinstance(name, str):
            fail(k, f"expected a {what} name, got {name!r}")
        if name not in valid:
            label = "defined" if kind == "material" else "valid"
            fail(k, f"unknown {what} {name!r} ({label}: {', '.join(valid)})")
        return name

    if isinstance(value, str):
        return Dist("const", (check(value, kp),), 0, 0)
    return _validate_choice(value, kp, fail, check)


def _validate_color(value, kp: str, fail):
    def check_color(c, k):
        if not (isinstance(c, list) and len(c) == 3 and all(_is_num(x) for x in c)):
            fail(k, f"expected [r, g, b] numbers, got {c!r}")
        for i, x in enumerate(c):
            if not 0.0 <= x <= 1.0:
                fail(f"{k}[{i}]", f"must be in [0, 1], got {x}")
        return tuple(float(x) for x in c)

    if isinstance(value, list):
        return Dist("const", (check_color(value, kp),), 0, 1)
    if isinstance(value, dict) and set(value) == {"uniform"}:
        pair = value["uniform"]
        if not (isinstance(pair, list) and len(pair) == 2):
            fail(f"{kp}.uniform", "expected [[r,g,b], [r,g,b]]")
        a, b = (check_color(c, f"{kp}.uniform[{i}]") for i, c in enumerate(pair))
        if any(x > y for x, y in zip(a, b)):
            fail(f"{kp}.uniform", "lower colour exceeds upper colour")
        return Dist("uniform", (a, b), 0, 1)
    return _validate_choice(value, kp, fail, check_color)


def _validate_number(value, field: Field, kp: str, fail):
    integer = field.kind == "int"
    lo, hi = field.lo, field.hi

    def check_num(v, k):
        if integer:
            if not isinstance(v, int) or isinstance(v, bool):
                fail(k, f"expected an integer, got {type(v).__name__} {v!r}")
        elif not _is_num(v):
            fail(k, f"expected a number, got {type(v).__name__} {v!r}")
        if not (lo <= v <= hi) or (isinstance(v, float) and not math.isfinite(v)):
            fail(k, f"value {v} out of range [{lo:g}, {hi:g}]")
        return int(v) if integer else float(v)

    if _is_num(value) or isinstance(value, bool):
        return Dist("const", (check_num(value, kp),), lo, hi, integer=integer)
    if not isinstance(value, dict):
        what = "an integer" if integer else "a number"
        fail(kp, f"expected {what} or a distribution table, got {type(value).__name__} {value!r}")
    dist_keys = set(value) - {"weights"}
    if len(dist_keys) != 1:
        fail(
            kp,
            f"a distribution needs exactly one of uniform/loguniform/normal/choice/int, got {sorted(value)}",
        )
    (dk,) = dist_keys
    if dk == "choice":
        return _validate_choice(value, kp, fail, check_num, lo, hi, integer)
    if "weights" in value:
        fail(f"{kp}.weights", "weights only go with choice")
    allowed = ("int", "choice") if integer else ("uniform", "loguniform", "normal", "choice")
    if dk not in allowed:
        fail(
            f"{kp}.{dk}",
            f"unknown distribution for a{'n integer' if integer else ' number'} field "
            f"(valid: {', '.join(allowed)})",
        )
    pair = value[dk]
    if not (isinstance(pair, list) and len(pair) == 2):
        fail(f"{kp}.{dk}", f"expected [a, b], got {pair!r}")
    if dk == "normal":
        mean = check_num(pair[0], f"{kp}.normal[0]")
        if not _is_num(pair[1]) or pair[1] < 0:
            fail(f"{kp}.normal[1]", f"std must be a number >= 0, got {pair[1]!r}")
        return Dist("normal", (mean, float(pair[1])), lo, hi)
    a, b = (check_num(x, f"{kp}.{dk}[{i}]") for i, x in enumerate(pair))
    if a > b:
        fail(f"{kp}.{dk}", f"lower bound {a} exceeds upper bound {b}")
    if dk == "loguniform" and a <= 0:
        fail(f"{kp}.loguniform[0]", "must be > 0")
    return Dist(dk, (a, b), lo, hi, integer=integer)


def _validate_choice(value, kp, fail, check, lo=0.0, hi=0.0, integer=False):
    if not isinstance(value, dict) or "choice" not in value or set(value) - {"choice", "weights"}:
        fail(kp, f"expected a value or {{choice = [...]}}, got {value!r}")
    items = value["choice"]
    if not isinstance(items, list) or not items:
        fail(f"{kp}.choice", "expected a non-empty list")
    params = tuple(check(v, f"{kp}.choice[{i}]") for i, v in enumerate(items))
    weights: tuple[float, ...] = ()
    if "weights" in value:
        w = value["weights"]
        if not (isinstance(w, list) and len(w) == len(items) and all(_is_num(x) and x >= 0 for x in w)):
            fail(f"{kp}.weights", f"expected {len(items)} non-negative numbers, got {w!r}")
        total = float(sum(w))
        if total <= 0:
            fail(f"{kp}.weights", "weights sum to 0")
        weights = tuple(float(x) / total for x in w)
    return Dist("choice", params, lo, hi, weights, integer)


def schema_markdown() -> str:
    """The recipe schema as Markdown tables (pasted into docs/studio.md)."""

    def fmt_default(f: Field) -> str:
        if f.default is None:
            return "required"
        if isinstance(f.default, str) and f.default.startswith("@"):
            return f"as `{f.default[1:]}`"
        return f"`{f.default!r}`".replace("'", '"')

    def fmt_range(f: Field) -> str:
        if f.kind in ("float", "int"):
            return f"{f.lo:g} .. {f.hi:g}"
        if f.choices:
            return " / ".join(f.choices)
        return ""

    lines = []
    sections = {"materials.<class>": MATERIAL_FIELDS, **COMMON}
    camera = dict(COMMON["camera"])
    for name, layout in LAYOUTS.items():
        for key, f in layout.camera.items():
            camera[f"{key} ({name} only, replaces {', '.join(layout.camera_replaces)})"] = f
    sections["camera"] = camera
    sections["assets"] = ASSETS
    tables = list(dict.fromkeys(t for layout in LAYOUTS.values() for t in layout.tables))
    for t in tables:  # a table the layouts share (the room shell) once, naming them all
        users = [name for name, layout in LAYOUTS.items() if t in layout.tables]
        part = f": {t.part}" if t.part else ""
        sections[f"{t.section} (layout{'s' if len(users) > 1 else ''} {', '.join(users)}{part})"] = t.fields
    for name, fields in sections.items():
        lines += [f"#### `[{name}]`", "", "| key | type | range | default | meaning |"]
        lines += ["|---|---|---|---|---|"]
        for key, f in fields.items():
            lines.append(f"| `{key}` | {f.kind} | {fmt_range(f)} | {fmt_default(f)} | {f.doc} |")
        lines.append("")
    return "\n".join(lines)
