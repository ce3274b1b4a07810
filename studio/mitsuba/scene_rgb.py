"""The RGB-faithful Mitsuba 3 scene of a frame: ``scene/scene_rgb.xml`` (same meshes as ``scene.xml``).

``scene.xml`` carries NIR figures for the dToF sensors; this file carries what the RGB camera
sees, so that Mitsuba can render ``rgb.png`` of the very scene Blender built (docs/studio.md,
"Mitsuba renderer"). Plain data in, XML text out: no bpy here, so it is testable anywhere.

Principled BSDF (Blender 5.0) -> Mitsuba BSDF, with ``alpha = roughness^2`` (GGX) throughout:

- dielectric opaque (metallic 0, transmission 0): ``twosided(principled)`` with ``base_color``,
  ``roughness`` and ``eta = ior`` (Mitsuba's Disney-style principled: diffuse + GGX specular
  layer); ``twosided(plastic)`` (``nonlinear = false``, ``int_ior = ior``) when roughness <= 0.02;
  ``twosided(diffuse)`` where the specular layer vanishes (ior == 1). ``roughplastic`` is not used:
  at high roughness its diffuse albedo collapses (see ``_opaque_dielectric``).
- metal (metallic 1): ``roughconductor`` (``conductor`` when roughness <= 0.02), ``material =
  none`` and ``specular_reflectance = base_color`` (Blender's F82-tint Schlick with F0 = base
  colour is approximated by a constant reflectance: Schlick only rises towards 1 at grazing angles).
- glass (transmission 1): ``roughdielectric`` / ``dielectric`` with ``int_ior = ior`` and
  ``specular_transmittance = base_color``; ``thindielectric`` for zero-thickness planes.
- in between (0 < metallic < 1 or 0 < transmission < 1): ``blendbsdf`` of the above with the
  Principled weights (metal over the dielectric base by ``metallic``; glass over the opaque
  dielectric by ``transmission``), as the Principled BSDF mixes them.

Lights (Blender watts -> Mitsuba radiometry, linear Rec.709 = Mitsuba's RGB):
sun -> ``directional`` (irradiance = strength * colour, W m^-2); world background -> ``constant``
(radiance = sky_color * sky_strength), or for a physical sky an ``envmap`` of the sky that Cycles
baked (``scene/sky.exr``, radiance in the same units); point -> ``point`` (intensity =
P * colour / (4 pi), W sr^-1);
area (square, one-sided, 180 deg spread) -> a ``rectangle`` with an ``area`` emitter (radiance =
P * colour / (pi * side^2)) and a black, two-sided BSDF on its back.

Environment map (``[assets] hdris``, ``WorldSpec.hdri_path``): an ``envmap`` emitter (radiance
scale = ``hdri_strength``) on the resampled copy in ``scene/textures/``, replacing the constant
sky; :func:`envmap_to_world` turns Mitsuba's y-up lat-long frame into Blender's z-up one.

Camera: the same ``perspective`` sensor as ``scene.xml`` with a Gaussian pixel filter of standard
deviation 0.4155 px, the standard deviation of Cycles' Blackman-Harris filter of width 1.5 px
(which Cycles evaluates over twice its width, +-1.5 px).
"""

from __future__ import annotations

import math
from xml.sax.saxutils import quoteattr

import numpy as np

from scenes.spec import LightSpec, MaterialSpec, SceneSpec, rotation_matrix_deg

SMOOTH_ROUGHNESS = 0.02
"""At or below this principled roughness the smooth Mitsuba BSDF (no microfacets) is used."""
BLACKMAN_HARRIS_STDDEV_PX = 0.4155
"""Standard deviation of Cycles' Blackman-Harris pixel filter of width 1.5 px (evaluated on +-1.5 px)."""
EXT_IOR = 1.000277
"""Air."""
SKY_TO_WORLD = ((0.0, 0.0, 1.0, 0.0), (1.0, 0.0, 0.0, 0.0), (0.0, 1.0, 0.0, 0.0), (0.0, 0.0, 0.0, 1.0))
"""``envmap`` to_world of the baked sky (row-major): the map's pole (local +y) is world +z, local
+z is world +x (``studio.build.sky_radiance`` renders its image in this convention)."""


def _f(x: float) -> str:
    return repr(float(x))


def _rgb(name: str, c) -> str:
    return f'<rgb name="{name}" value="{_f(c[0])}, {_f(c[1])}, {_f(c[2])}"/>'


def _clip01(c) -> tuple[float, float, float]:
    return tuple(min(max(float(x), 0.0), 1.0) for x in c)


def _rough(m: MaterialSpec) -> str:
    return (
        f'<string name="distribution" value="ggx"/><float name="alpha" value="{_f(m.roughness**2)}"/>'
        if m.roughness > SMOOTH_ROUGHNESS
        else ""
    )


def bitmap(name: str, filename: str, raw: bool) -> str:
    """A repeating, bilinear Mitsuba ``bitmap`` texture element bound to parameter ``name``."""
    return (
        f'<texture type="bitmap" name="{name}"><string name="filename" value={quoteattr(filename)}/>'
        f'<boolean name="raw" value="{"true" if raw else "false"}"/>'
        '<string name="wrap_mode" value="repeat"/></texture>'
    )


def _colour(name: str, color, tex: dict | None) -> str:
    return bitmap(name, tex["rgb"], raw=False) if tex else _rgb(name, color)


def _opaque_dielectric(m: MaterialSpec, tex: dict | None = None) -> str:
    color = _clip01(m.base_color)
    if m.ior <= 1.0 + 1e-6:
        diffuse = _colour("reflectance", color, tex)
        return f'<bsdf type="twosided"><bsdf type="diffuse">{diffuse}</bsdf></bsdf>'
    if m.roughness <= SMOOTH_ROUGHNESS:
        return (
            f'<bsdf type="twosided"><bsdf type="plastic">{_colour("diffuse_reflectance", color, tex)}'
            f'<float name="int_ior" value="{_f(m.ior)}"/><float name="ext_ior" value="{_f(EXT_IOR)}"/>'
            '<boolean name="nonlinear" value="false"/></bsdf></bsdf>'
        )
    # Not roughplastic: its diffuse term goes through a rough dielectric interface whose GGX
    # transmittance collapses at high alpha (white furnace, rho 0.5: 0.47 at alpha 0.1, 0.17 at
    # alpha 1), where Blender's Principled stays near rho. Mitsuba's principled keeps it (0.53).
    rough = f'<float name="roughness" value="{_f(m.roughness)}"/>'
    if tex:
        rough = bitmap("roughness", tex["rough"], raw=True)
    return (
        f'<bsdf type="twosided"><bsdf type="principled">{_colour("base_color", color, tex)}'
        f'{rough}<float name="metallic" value="0"/>'
        f'<float name="spec_trans" value="0"/><float name="eta" value="{_f(m.ior)}"/></bsdf></bsdf>'
    )


def _metal(m: MaterialSpec, tex: dict | None = None) -> str:
    kind = "roughconductor" if m.roughness > SMOOTH_ROUGHNESS else "conductor"
    return (
        f'<bsdf type="twosided"><bsdf type="{kind}"><string name="material" value="none"/>'
        f"{_colour('specular_reflectance', _clip01(m.base_color), tex)}{_rough(m)}</bsdf></bsdf>"
    )


def _glass(m: MaterialSpec, thin: bool) -> str:
    color = _clip01(m.base_color)
    ior = max(m.ior, 1.0 + 1e-4)
    if thin:
        return (
            f'<bsdf type="thindielectric"><float name="int_ior" value="{_f(ior)}"/>'
            f'<float name="ext_ior" value="{_f(EXT_IOR)}"/>{_rgb("specular_transmittance", color)}</bsdf>'
        )
    kind = "roughdielectric" if m.roughness > SMOOTH_ROUGHNESS else "dielectric"
    return (
        f'<bsdf type="{kind}"><float name="int_ior" value="{_f(ior)}"/>'
        f'<float name="ext_ior" value="{_f(EXT_IOR)}"/>{_rgb("specular_transmittance", color)}'
        f"{_rough(m)}</bsdf>"
    )


def _blend(weight: float, a: str, b: str) -> str:
    """``(1 - weight) * a + weight * b``; one of them alone at weight 0 or 1."""
    if weight <= 0.0:
        return a
    if weight >= 1.0:
        return b
    return f'<bsdf type="blendbsdf"><float name="weight" value="{_f(weight)}"/>{a}{b}</bsdf>'


def bsdf_family(m: MaterialSpec) -> str:
    """The material's Mitsuba family, for statistics and tests: ``principled`` (``plastic`` when
    smooth), ``diffuse``, ``conductor``, ``dielectric`` or ``blend``."""
    if 0.0 < m.metallic < 1.0 or (m.metallic < 1.0 and 0.0 < m.transmission < 1.0):
        return "blend"
    if m.metallic >= 1.0:
        return "conductor"
    if m.transmission >= 1.0:
        return "dielectric"
    if m.ior <= 1.0 + 1e-6:
        return "diffuse"
    return "plastic" if m.roughness <= SMOOTH_ROUGHNESS else "principled"


def rgb_bsdf_xml(m: MaterialSpec, thin: bool = False, tex: dict | None = None) -> str:
    """Mitsuba BSDF XML (one element, no id) for a Principled material as the RGB camera sees it.

    ``thin``: the material sits on zero-thickness geometry (planes): glass becomes ``thindielectric``.
    ``tex``: the material's baked textures (``studio/bake.py``: paths of ``rgb``, ``rough``,
    ``normal``): base colour and roughness come from them and the whole BSDF sits in a
    ``normalmap`` (the relief of the procedural pattern); metals take the colour map as their
    specular reflectance (their roughness stays the constant ``alpha``).
    """
    base = _blend(m.transmission, _opaque_dielectric(m, tex), _glass(m, thin))
    xml = _blend(m.metallic, base, _metal(m, tex))
    if tex and tex.get("normal") and m.bump > 0:
        xml = f'<bsdf type="normalmap">{bitmap("normalmap", tex["normal"], raw=True)}{xml}</bsdf>'
    return xml


def _with_id(xml: str, bsdf_id: str) -> str:
    head, rest = xml.split(">", 1)
    return f"{head} id={quoteattr(bsdf_id)}>{rest}"


def _light_xml(light: LightSpec) -> str:
    color = np.asarray(light.color, dtype=np.float64)
    R = np.array(rotation_matrix_deg(light.rotation_deg), dtype=np.float64)
    lid = quoteattr(light.name)
    if light.kind == "sun":
        d = -R[:, 2]
        return (
            f'  <emitter type="directional" id={lid}>\n'
            f'    <vector name="direction" x="{_f(d[0])}" y="{_f(d[1])}" z="{_f(d[2])}"/>\n'
            f"    {_rgb('irradiance', color * light.strength)}\n  </emitter>\n"
        )
    p = np.asarray(light.location_m, dtype=np.float64)
    if light.kind == "point":
        return (
            f'  <emitter type="point" id={lid}>\n'
            f'    <point name="position" x="{_f(p[0])}" y="{_f(p[1])}" z="{_f(p[2])}"/>\n'
            f"    {_rgb('intensity', color * light.strength / (4.0 * math.pi))}\n  </emitter>\n"
        )
    if light.kind == "area":
        side = max(light.size_m, 1e-6)
        radiance = color * light.strength / (math.pi * side * side)
        # Mitsuba's rectangle spans [-1, 1]^2 facing +z; Blender's area light faces its local -z.
        M = np.eye(4)
        M[:3, :3] = R @ np.diag([side / 2.0, -side / 2.0, -1.0])
        M[:3, 3] = p
        matrix = " ".join(_f(x) for x in M.ravel())
        return (
            f'  <shape type="rectangle" id={quoteattr("light_" + light.name)}>\n'
            f'    <transform name="to_world"><matrix value="{matrix}"/></transform>\n'
            '    <bsdf type="twosided"><bsdf type="diffuse"><rgb name="reflectance" value="0, 0, 0"/>'
            "</bsdf></bsdf>\n"
            f'    <emitter type="area">{_rgb("radiance", radiance)}</emitter>\n  </shape>\n'
        )
    # spec validation admits only LIGHT_KINDS, each mapped above: reaching this is a bug
    raise ValueError(f"light {light.name}: kind {light.kind!r} has no Mitsuba mapping")


def envmap_to_world(rotation_deg: float) -> np.ndarray:
    """Mitsuba ``envmap`` to_world (4x4) that shows an equirectangular image as Blender's World
    Environment Texture does behind a Mapping node rotating the view direction by
    ``rotation_deg`` about +z.

    Blender looks up direction d (world, z up) at u = 0.5 - atan2(d_y, d_x) / 2pi, row-from-top
    acos(d_z) / pi; Mitsuba looks up local l at u = 0.5 - atan2(l_x, l_z) / 2pi, row-from-top
    acos(l_y) / pi (checked on Mitsuba 3 by evaluating an envmap whose pixels hold their own u,
    v). So l = C Rz(theta) d with C = [[0,1,0],[0,0,1],[1,0,0]], and to_world = (C Rz)^T."""
    t = math.radians(rotation_deg)
    rz = np.array([[math.cos(t), -math.sin(t), 0.0], [math.sin(t), math.cos(t), 0.0], [0.0, 0.0, 1.0]])
    c = np.array([[0.0, 1.0, 0.0], [0.0, 0.0, 1.0], [1.0, 0.0, 0.0]])
    M = np.eye(4)
    M[:3, :3] = (c @ rz).T
    return M


def _envmap_xml(spec: SceneSpec, filename: str) -> str:
    matrix = " ".join(_f(x) for x in envmap_to_world(spec.world.hdri_rotation_deg).ravel())
    return (
        f'  <emitter type="envmap" id="world"><string name="filename" value={quoteattr(filename)}/>'
        f'<float name="scale" value="{_f(spec.world.hdri_strength)}"/>'
        f'<transform name="to_world"><matrix value="{matrix}"/></transform></emitter>\n'
    )


def rgb_sensor_xml(sensor_xml: str) -> str:
    """The RGB scene's ``<sensor>``: scene.xml's (``studio.mitsuba.export.sensor_xml``) with the
    Gaussian pixel filter that matches Cycles' Blackman-Harris instead of the box filter."""
    return sensor_xml.replace(
        '<rfilter type="box"/>',
        f'<rfilter type="gaussian"><float name="stddev" value="{_f(BLACKMAN_HARRIS_STDDEV_PX)}"/></rfilter>',
    )


def rgb_scene_xml(
    spec: SceneSpec,
    shapes: list[tuple[str, int, bool, bool]],
    sensor_xml: str,
    textures: dict[int, dict] | None = None,
    envmap: str = "",
    sky_map: str | None = None,
) -> str:
    """Text of ``scene_rgb.xml``.

    ``shapes``: (object name, material id, face_normals, thin) for each exported mesh
    ``meshes/<name>.ply``; ``sensor_xml``: the ``<sensor>`` element (shared with scene.xml, with
    the Gaussian filter substituted for the box filter); ``textures``: material id -> baked
    texture paths (``studio/bake.py``); ``envmap``: the environment map's path in ``scene/``
    (``studio/assets.py``), when the frame has one; ``sky_map``: otherwise the baked physical sky
    (``sky.exr``, relative to the scene folder), an ``envmap`` in place of the constant background.
    """
    textures = textures or {}
    used = {(mid, thin) for _, mid, _, thin in shapes}
    parts = [
        '<?xml version="1.0" encoding="utf-8"?>\n',
        f"<!-- dtof-studio RGB scene: recipe {spec.recipe}, seed {spec.dataset_seed}, frame {spec.index}. "
        "World = Blender world (z up), metres; linear Rec.709 RGB; Blender's Principled BSDFs and "
        "lights mapped as in studio/mitsuba/scene_rgb.py. -->\n",
        '<scene version="3.0.0">\n',
        '  <default name="spp" value="64"/>\n  <default name="max_depth" value="8"/>\n',
        rgb_sensor_xml(sensor_xml),
        '  <integrator type="path"><integer name="max_depth" value="$max_depth"/></integrator>\n',
    ]
    for mid, thin in sorted(used):
        m = spec.material(mid)
        xml = rgb_bsdf_xml(m, thin, textures.get(mid))
        parts.append("  " + _with_id(xml, _bsdf_id(m, thin)) + "\n")
    for name, mid, face_normals, thin in shapes:
        parts.append(
            f'  <shape type="ply" id={quoteattr(name)}>\n'
            f'    <string name="filename" value="meshes/{name}.ply"/>\n'
            f'    <boolean name="face_normals" value="{"true" if face_normals else "false"}"/>\n'
            f"    <ref id={quoteattr(_bsdf_id(spec.material(mid), thin))}/>\n  </shape>\n"
        )
    for light in spec.lights:
        if light.strength > 0:
            parts.append(_light_xml(light))
    sky = np.asarray(spec.world.sky_color, dtype=np.float64) * spec.world.sky_strength
    if envmap:
        parts.append(_envmap_xml(spec, envmap))
    elif sky_map:
        matrix = " ".join(_f(x) for row in SKY_TO_WORLD for x in row)
        parts.append(
            f'  <emitter type="envmap" id="world"><string name="filename" value={quoteattr(sky_map)}/>'
            f'<transform name="to_world"><matrix value="{matrix}"/></transform></emitter>\n'
        )
    elif sky.max() > 0:
        parts.append(f'  <emitter type="constant" id="world">{_rgb("radiance", sky)}</emitter>\n')
    parts.append("</scene>\n")
    return "".join(parts)


def _bsdf_id(m: MaterialSpec, thin: bool) -> str:
    return f"rgb_{m.name}" + ("_thin" if thin else "")
