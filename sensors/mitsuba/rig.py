"""Sensor rig on a studio frame: load ``renders/D/<frame>/scene/scene.xml`` and place the receiver
and the laser from ``camera.json`` (``world_from_camera``) and the preset's extrinsics.

Poses (4x4, metres):
  world_from_sensor = world_from_camera @ rgb_from_sensor          (receiver)
  world_from_laser  = world_from_sensor @ T(emitter_offset_m)       (laser aperture; baseline)
Flash/dot sensors use OpenCV axes; spinning LiDARs their Velodyne frame (x forward, y left, z up),
as ``sensors.preset`` defines it.
"""

from __future__ import annotations

import xml.etree.ElementTree as ET
from contextlib import contextmanager
from dataclasses import dataclass, replace
from pathlib import Path

import mitsuba as mi
import numpy as np

from frameio import FrameError, scene_dir
from frameio.errors import ConfigError

from ..preset import SensorPreset
from . import geometry, laser, layout
from .geometry import Footprints, LaserPattern


@dataclass(frozen=True)
class SensorRig:
    """Receiver footprints, laser pattern and their poses in the world."""

    preset_name: str
    """Name of the preset the rig was built from."""
    footprints: Footprints
    """Receiver footprints in the sensor frame."""
    pattern: LaserPattern
    """Directions lit by the laser, laser frame."""
    world_from_sensor: np.ndarray
    """4x4 float64 receiver pose (sensor frame -> world), metres."""
    world_from_laser: np.ndarray
    """4x4 float64 laser aperture pose (laser frame -> world), metres."""
    camera_from_sensor: np.ndarray
    """4x4 float64 receiver frame -> RGB camera frame (OpenCV), metres."""
    laser_radius_m: float
    """Radius of the laser's exit aperture (the emitting disk), metres, > 0."""


def footprints_for_preset(
    preset: SensorPreset,
    azimuth_step_deg: float | None = None,
    azimuth_count: int | None = None,
    azimuth_start_deg: float = 0.0,
    flash_margin: float = 1.1,
    dot_cell_fill: float = 1.0,
    emitter_offset_m=None,
) -> tuple[Footprints, LaserPattern]:
    """Receiver footprints and laser pattern of a preset, in the sensor frame.

    Flash: zones tile fov_x x fov_y; the flash lights ``flash_margin`` (>= 1, tangent units) times
    that so edge zones stay lit despite the emitter-receiver baseline. Dots: the laser lights one
    divergence-sized dot per grid cell; the receiver footprint of a dot is ``dot_cell_fill`` (0, 1]
    of its cell (1 = the whole cell), shifted along the baseline (``emitter_offset_m``, default the
    preset's) by the margin between dot and cell edge: a dot's image moves by b / range, so the
    shifted cell holds the whole dot from range b / (2 margin) to infinity (apple_lidar: 0.29 m).
    Rotating: lasers x azimuth steps (a full turn unless
    ``azimuth_count`` is given).
    """
    g = preset.geometry
    if g.kind == "flash":
        fp = geometry.planar_grid_footprints(
            g.zones_y, g.zones_x, g.fov_x_deg, g.fov_y_deg, 1.0, kind="zones"
        )
        return fp, geometry.flash_pattern(g.fov_x_deg, g.fov_y_deg, margin=flash_margin)
    if g.kind == "dots":
        pitch_u = 2 * np.tan(np.radians(g.fov_x_deg) / 2) / g.zones_x
        pitch_v = 2 * np.tan(np.radians(g.fov_y_deg) / 2) / g.zones_y
        half = np.tan(np.radians(g.beam_divergence_deg) / 2)
        fill_u, fill_v = 2 * half / pitch_u, 2 * half / pitch_v
        if not (0 < fill_u <= 1 and 0 < fill_v <= 1):
            most = np.degrees(2 * np.arctan(min(pitch_u, pitch_v) / 2))
            raise ConfigError(
                f"{preset.name}: geometry.beam_divergence_deg: expected > 0 and at most {most:.3g} deg "
                f"(the pitch of {g.zones_x}x{g.zones_y} dots over {g.fov_x_deg:g}x{g.fov_y_deg:g} deg: wider "
                f"dots would overlap), found {g.beam_divergence_deg:g}; it does not fit the dot pitch"
            )
        # The receiver's macro-pixel for a dot is the dot's whole grid cell: with an emitter
        # baseline b the dot's image moves by b / range along the baseline (1 cm at 0.5 m is
        # 1.1 deg, more than the dot itself), and a real receiver collects it wherever it lands in
        # its cell. Ambient is collected over the same cell.
        fp = geometry.planar_grid_footprints(
            g.zones_y, g.zones_x, g.fov_x_deg, g.fov_y_deg, dot_cell_fill, kind="dots"
        )
        e = np.asarray(
            preset.extrinsics.emitter_offset_m if emitter_offset_m is None else emitter_offset_m, float
        )
        if np.any(e[:2]):
            margin = np.array([fp.half_u[0] - half, fp.half_v[0] - half])
            shift = e[:2] / np.linalg.norm(e[:2]) * margin
            fp = replace(fp, anchor=fp.anchor + np.array([shift[0], shift[1], 0.0]))
        pat = geometry.planar_grid_pattern(g.zones_y, g.zones_x, g.fov_x_deg, g.fov_y_deg)
        return fp, replace(pat, half_col=half, half_row=half)
    if g.kind == "rotating":
        step = g.azimuth_step_deg if azimuth_step_deg is None else azimuth_step_deg
        return geometry.spinning_footprints(
            g.elevation_deg,
            step,
            g.beam_divergence_deg,
            azimuth_offsets_deg=g.azimuth_offset_deg,
            # The VLP-16's +-11 mm per-laser origin offsets are left out: one laser aperture at the
            # sensor origin lights every beam, and an 11 mm offset is 1.3 deg of parallax at 0.5 m.
            vertical_offsets_m=None,
            azimuth_start_deg=azimuth_start_deg,
            azimuth_count=azimuth_count,
        )
    raise ValueError(f"{preset.name}: geometry.kind {g.kind!r} not supported")  # validate() admits no other


def build_rig(
    preset: SensorPreset,
    world_from_camera: np.ndarray,
    baseline_m=None,
    laser_radius_m: float = 1.5e-3,
    **footprint_options,
) -> SensorRig:
    """Place a preset's receiver and laser relative to an RGB camera pose.

    ``baseline_m``: laser position in the receiver frame (3 values, metres), overriding the
    preset's ``extrinsics.emitter_offset_m``.
    """
    # world_from_camera comes from a checked camera.json, laser_radius_m from RenderSettings (checked).
    wfc = np.asarray(world_from_camera, dtype=np.float64)
    if wfc.shape != (4, 4) or not np.all(np.isfinite(wfc)):
        raise ValueError(f"world_from_camera must be a finite 4x4 matrix, got shape {wfc.shape}")
    if not laser_radius_m > 0:
        raise ValueError(f"laser_radius_m must be > 0, got {laser_radius_m}")
    cfs = preset.extrinsics.matrix()
    offset = np.asarray(preset.extrinsics.emitter_offset_m if baseline_m is None else baseline_m, float)
    if offset.shape != (3,) or not np.all(np.isfinite(offset)):
        raise ConfigError(f"baseline_m (--baseline-m) must be 3 finite values (metres), got {baseline_m!r}")
    sfl = np.eye(4)
    sfl[:3, 3] = offset
    wfs = wfc @ cfs
    footprint_options.setdefault("emitter_offset_m", offset)
    fp, pat = footprints_for_preset(preset, **footprint_options)
    return SensorRig(
        preset_name=preset.name,
        footprints=fp,
        pattern=pat,
        world_from_sensor=wfs,
        world_from_laser=wfs @ sfl,
        camera_from_sensor=cfs,
        laser_radius_m=float(laser_radius_m),
    )


# ------------------------------------------------------------------------------------------------
# scenes

_DROP = {"sensor", "integrator", "emitter"}


def _parse_xml(xml_text: str | bytes, where: str) -> ET.Element:
    try:
        root = ET.fromstring(xml_text)
    except ET.ParseError as exc:
        raise FrameError(f"{where}: not valid XML ({exc})") from exc
    if root.tag != "scene":
        raise FrameError(f"{where}: root element is <{root.tag}>, expected <scene>")
    return root


def _strip_xml(xml_text: str | bytes | ET.Element, where: str, drop=frozenset(_DROP)) -> str:
    root = xml_text if isinstance(xml_text, ET.Element) else _parse_xml(xml_text, where)

    def strip(node):
        for child in list(node):
            if child.tag in drop:
                node.remove(child)
            else:
                strip(child)

    strip(root)
    return ET.tostring(root, encoding="unicode")


def _load_stripped(scene_xml: str | Path, drop, root: ET.Element | None = None) -> mi.Scene:
    """The scene file without the elements ``drop``; ``root``: its parsed XML, when the caller
    has it (stripped in place)."""
    path = Path(scene_xml)
    if not path.is_file():
        raise FrameError(f"{path}: Mitsuba scene file not found")
    if root is None:
        root = _parse_xml(path.read_bytes(), str(path))  # bytes: the XML parser decodes
    text = _strip_xml(root, str(path), frozenset(drop))
    with on_resolver(path.parent):
        try:
            return mi.load_string(text)
        except Exception as exc:  # Mitsuba raises RuntimeError with its own message
            # ... or UnicodeDecodeError when that message quotes bytes of a corrupt file it read (a
            # PLY header of garbage): the message, naming the file, is the exception's undecodable object
            message = str(exc)
            if isinstance(exc, UnicodeDecodeError) and isinstance(exc.object, bytes):
                message = exc.object.decode("utf-8", "backslashreplace")
            raise FrameError(f"{path}: Mitsuba could not load the scene: {message}") from exc


@contextmanager
def on_resolver(folder: str | Path):
    """Mitsuba's file resolver with ``folder`` first while the block runs (a scene's relative
    file names, its meshes and textures, resolve there), as it was afterwards."""
    resolver = mi.file_resolver()
    saved = [str(p) for p in resolver]
    resolver.prepend(str(Path(folder).resolve()))
    try:
        yield
    finally:
        resolver.clear()  # it has no remove: put back what it held
        for p in saved:
            resolver.append(p)


def load_scene_shapes(scene_xml: str | Path) -> list:
    """Shapes of a Mitsuba scene file with its sensors, integrator and emitters removed (the dToF
    rig brings its own laser; the scene's light is the ambient, see :func:`load_ambient_scene`)."""
    shapes = list(_load_stripped(scene_xml, _DROP).shapes())
    if not shapes:
        raise FrameError(f"{scene_xml}: scene has no shapes")
    return shapes


def emitter_spectrum(param_key: str) -> str | None:
    """Spectrum of the studio NIR emitter whose strength is the Mitsuba parameter ``param_key``
    (``mi.traverse`` name), or None when the key is not an emitter's strength: the sun
    (``directional``: ``irradiance``) and the sky (``constant``: ``radiance``) follow ASTM G173
    (``"sunlight"``); lamps (``point``: ``intensity``; an ``area`` emitter on a shape) are
    incandescent (``"cie_a"``)."""
    if param_key.endswith((".intensity.value", ".emitter.radiance.value")):
        return "cie_a"
    if param_key.endswith((".irradiance.value", ".radiance.value")):
        return "sunlight"
    return None


def load_ambient_scene(scene_xml: str | Path, wavelength_m: float, bandwidth_m: float) -> mi.Scene | None:
    """The scene with its own emitters and without sensors/integrator: what the receiver sees as
    ambient light, in W m^-2 sr^-1 inside the filter band of ``bandwidth_m`` around
    ``wavelength_m``. The studio exports NIR sun, sky and lamps per nm at the laser wavelength;
    each is scaled here by its own spectrum's band factor (:func:`emitter_spectrum`,
    ``sensors.illuminants.band_factor_nm``: 12.9 nm of sunlight but 20 nm of lamp light in a 20 nm
    band at 940 nm). None when the scene has no emitters."""
    scene = _load_stripped(scene_xml, {"sensor", "integrator"})
    if not len(scene.emitters()):
        return None
    _to_band(scene, wavelength_m, bandwidth_m)
    return scene


def _to_band(scene: mi.Scene, wavelength_m: float, bandwidth_m: float) -> None:
    """Scale every emitter strength of ``scene`` (per nm) to its in-band figure, in place."""
    from ..illuminants import band_factor_nm

    params = mi.traverse(scene)
    for key in list(params.keys()):
        spectrum = emitter_spectrum(key)
        if spectrum is not None:
            params[key] = params[key] * band_factor_nm(spectrum, wavelength_m, bandwidth_m)
    params.update()


def load_frame_scene(
    scene_xml: str | Path, wavelength_m: float, bandwidth_m: float, ambient: bool = True
) -> tuple[list, mi.Scene | None]:
    """``(shapes, ambient scene)`` of a frame's ``scene.xml`` from one parse and one mesh load,
    rebuilt in the layout that the other frames of a dataset share (:mod:`.layout`: the frames
    then run the kernels the first ones compiled): the shapes without the scene's emitters and,
    when ``ambient``, the same shapes with them (:func:`load_ambient_scene`'s scene; None without
    emitters). A scene with an emitting shape (an area light is also a surface the laser hits,
    without its emission) is loaded twice, as it stands."""
    path = Path(scene_xml)
    if not path.is_file():
        raise FrameError(f"{path}: Mitsuba scene file not found")
    root = _parse_xml(path.read_bytes(), str(path))
    elements = {e.get("id"): e for e in root if e.tag == "bsdf" and e.get("id")}
    layout.begin_frame()  # before the load: the frame's objects are to take the lowest free ids
    drop = {"sensor", "integrator"} | (set() if ambient else {"emitter"})
    with on_resolver(path.parent):  # spare BSDF slots load their textures from the frame
        shapes, emitters = layout.shared_layout(_load_stripped(path, drop, root), elements)
    if not shapes:
        raise FrameError(f"{scene_xml}: scene has no shapes")
    if any(s.is_emitter() for s in shapes):
        del shapes, emitters
        return load_scene_shapes(scene_xml), load_ambient_scene(scene_xml, wavelength_m, bandwidth_m)
    if not ambient or not emitters:
        return shapes, None
    scene = build_scene(shapes, emitters=emitters)
    _to_band(scene, wavelength_m, bandwidth_m)
    return shapes, scene


def build_scene(shapes: list, rig: SensorRig | None = None, emitters: list = ()) -> mi.Scene:
    """A scene of ``shapes`` plus, when ``rig`` is given, its laser aperture (transient mode), and
    the given ``emitters`` (the ambient scene). Shapes of :func:`load_frame_scene` must come from
    its latest call (:func:`layout.check_current`)."""
    layout.check_current(shapes)
    d: dict = {"type": "scene"}
    for i, s in enumerate(shapes):
        d[f"shape_{i:05d}"] = s
    for i, e in enumerate(emitters):
        d[f"emitter_{i:03d}"] = e
    if rig is not None:
        d["dtof_laser"] = laser.laser_aperture(rig.world_from_laser, rig.pattern, rig.laser_radius_m)
    return mi.load_dict(d)


def frame_scene_path(frame_dir: str | Path) -> Path:
    """``<frame>/scene/scene.xml``; a frame without it raises FrameError naming the frame."""
    frame_dir = Path(frame_dir)
    p = scene_dir(frame_dir) / "scene.xml"
    if not p.is_file():
        raise FrameError(
            f"{frame_dir}: frame has no Mitsuba export (expected {p}); re-render it with the "
            "studio's Mitsuba export enabled"
        )
    return p
