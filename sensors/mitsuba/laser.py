"""The dToF laser as a Mitsuba emitter: a small disk (the finite exit aperture) whose radiance
reproduces a :class:`~sensors.mitsuba.geometry.LaserPattern` (flash, dots or spinning beams).

A point light cannot be connected through delta BSDFs, so glass and mirrors would return exactly
nothing; a disk of a few millimetres can be hit by specular paths, as the real aperture is.
The disk's radiance is L(w) = I(w) / (A cos theta_d), so that the radiant intensity of the whole
aperture is the pattern's I(w) (W/sr per W emitted): the total emitted power is 1 W.
"""

from __future__ import annotations

import itertools
from collections import OrderedDict

import drjit as dr
import mitsuba as mi
import numpy as np

from .geometry import LaserPattern

PLUGIN = "dtof_laser"

# Each registered pattern gets an id; the plugin reads it from its properties. Patterns hold
# arrays that Mitsuba properties cannot carry. A scene dict is loaded right after it is built, so
# only the most recent registrations are kept: a long simulation must not grow this for ever.
_PATTERNS: OrderedDict[int, LaserPattern] = OrderedDict()
_MAX_PATTERNS = 64
_next_id = itertools.count(1)


def pattern_id(pattern: LaserPattern) -> int:
    """Register ``pattern`` for the plugin and return its id (the last ``_MAX_PATTERNS`` are kept)."""
    key = next(_next_id)
    _PATTERNS[key] = pattern
    while len(_PATTERNS) > _MAX_PATTERNS:
        _PATTERNS.popitem(last=False)
    return key


def _registered_pattern(key: int) -> LaserPattern:
    try:
        return _PATTERNS[key]
    except KeyError:
        raise KeyError(
            f"laser pattern id {key} is no longer registered (only the last {_MAX_PATTERNS} are kept): "
            "load a laser dict soon after building it with laser_disk / laser_sphere"
        ) from None


def intensity(pattern: LaserPattern, d_local: mi.Vector3f) -> mi.Float:
    """Radiant intensity (W/sr per W emitted) of ``pattern`` in laser-frame directions (Dr.Jit);
    the twin of ``LaserPattern.intensity_w_per_sr``."""
    d = dr.normalize(d_local)
    front = mi.Bool(True)
    if pattern.coords == "planar":
        front = d.z > 1e-9
        z = dr.select(front, d.z, 1.0)
        a, b = d.x / z, d.y / z
    else:
        a = dr.atan2(-d.y, d.x)
        b = dr.asin(dr.clip(d.z, -1.0, 1.0))
    # plain Python floats: numpy scalars would turn Dr.Jit arrays into numpy arrays
    step = float(pattern.col_step) if pattern.cols > 1 else 1.0
    col_start, half_col, half_row = float(pattern.col_start), float(pattern.half_col), float(pattern.half_row)
    value = mi.Float(0.0)
    for r, (rc, off) in enumerate(zip(pattern.row_centres, pattern.col_offsets())):
        # unrolled over rows: at most a few dozen (lasers or dot rows)
        rc, off = float(rc), float(off)
        k = dr.round((a - col_start - off) / step)
        if pattern.coords == "spherical" and pattern.cols > 1:
            k = k - pattern.cols * dr.floor(k / pattern.cols)
        else:
            k = dr.clip(k, 0, pattern.cols - 1)
        cc = col_start + off + step * k
        dc = a - cc
        if pattern.coords == "spherical":
            dc = dc - 2 * dr.pi * dr.round(dc / (2 * dr.pi))
        inside = front & (dr.abs(dc) <= half_col) & (dr.abs(b - rc) <= half_row)
        if pattern.coords == "spherical":
            omega = mi.Float(float(pattern.cell_solid_angle_sr(np.array([r]), np.array([0]))[0]))
        else:

            def f(x, y):
                return dr.atan(x * y / dr.sqrt(1.0 + x * x + y * y))

            x0, x1 = cc - half_col, cc + half_col
            y0, y1 = rc - half_row, rc + half_row
            omega = f(x1, y1) - f(x0, y1) - f(x1, y0) + f(x0, y0)
        cell = dr.rcp(pattern.cell_count * dr.maximum(omega, 1e-30))
        value = dr.select(inside & (value == 0.0), cell, value)
    return value


def _emitter_class():
    """The plugin class, defined on the active variant's ``mi.Emitter`` (each variant has its own
    base class, so the class is built when the variant is registered, not at import)."""

    class DtofLaser(mi.Emitter):
        """Disk-shaped laser aperture with a patterned radiant intensity (see module docstring)."""

        def __init__(self, props: mi.Properties):
            super().__init__(props)
            self.pattern = _registered_pattern(int(props.get("pattern_id")))
            # laser_from_world rotation rows (the laser frame's x, y, z axes in world coordinates),
            # kept in one array that the kernels read: as literals they would make every pose of the
            # laser compile its own kernels (Dr.Jit's cache is keyed by the code)
            axes = [mi.ScalarVector3f(props.get(k)) for k in ("axis_x", "axis_y", "axis_z")]
            self.axes = mi.Float([float(a[i]) for a in axes for i in range(3)])
            self.area_m2 = float(props.get("area_m2"))
            self.scale = float(props.get("power_w", 1.0))
            # disk: projected area A cos(theta_d); sphere: pi r^2 in every direction
            self.sphere = bool(props.get("sphere", False))
            self.radius_m = float(props.get("radius_m", 0.0))
            self.m_flags = mi.EmitterFlags.Surface

        def _radiance(self, w_world: mi.Vector3f, n_world: mi.Vector3f, active: mi.Bool) -> mi.Float:
            axis = [
                mi.Vector3f(*(dr.gather(mi.Float, self.axes, 3 * row + i) for i in range(3)))
                for row in range(3)
            ]
            local = mi.Vector3f(*(dr.dot(w_world, a) for a in axis))
            active &= dr.dot(w_world, n_world) > 0.0  # leaving the aperture's outer side
            if self.sphere:
                projected = mi.Float(self.area_m2)
            else:
                active &= local.z > 1e-6
                projected = self.area_m2 * dr.maximum(local.z, 1e-6)
            value = self.scale * intensity(self.pattern, local) / projected
            return dr.select(active, value, 0.0)

        def eval(self, si: mi.SurfaceInteraction3f, active: mi.Bool = True) -> mi.Spectrum:
            w = si.to_world(si.wi)
            return mi.Spectrum(self._radiance(w, si.n, mi.Bool(active)))

        def sample_direction(self, ref: mi.Interaction3f, sample: mi.Point2f, active: mi.Bool = True):
            if self.sphere:
                # Uniform area sampling: Mitsuba's cone sampling of a sphere loses the solid angle
                # of a millimetre aperture seen from metres (1 - cos(theta_max) ~ 1e-7) in float32.
                ps = self.get_shape().sample_position(ref.time, sample, active)
                d = ps.p - ref.p
                dist2 = dr.squared_norm(d)
                dist = dr.sqrt(dist2)
                d = d / dist
                cos_e = -dr.dot(d, ps.n)
                pdf = ps.pdf * dist2 / dr.maximum(dr.abs(cos_e), 1e-12)
                ds = mi.DirectionSample3f(
                    ps.p, ps.n, ps.uv, ps.time, pdf, mi.Bool(False), d, dist, mi.EmitterPtr(self)
                )
            else:
                ds = self.get_shape().sample_direction(ref, sample, active)
            active = mi.Bool(active) & (dr.dot(ds.d, ds.n) < 0.0) & (ds.pdf != 0.0)
            value = self._radiance(-ds.d, ds.n, active) / dr.select(active, ds.pdf, 1.0)
            ds.emitter = mi.EmitterPtr(self)
            return ds, mi.Spectrum(dr.select(active, value, 0.0))

        def pdf_direction(self, ref: mi.Interaction3f, ds: mi.DirectionSample3f, active: mi.Bool = True):
            active = mi.Bool(active) & (dr.dot(ds.d, ds.n) < 0.0)
            if self.sphere:
                cos_e = dr.abs(dr.dot(ds.d, ds.n))
                pdf = ds.dist * ds.dist / (4.0 * dr.pi * self.radius_m**2 * dr.maximum(cos_e, 1e-12))
                return dr.select(active, pdf, 0.0)
            return dr.select(active, self.get_shape().pdf_direction(ref, ds, active), 0.0)

        def eval_direction(self, ref: mi.Interaction3f, ds: mi.DirectionSample3f, active: mi.Bool = True):
            active = mi.Bool(active) & (dr.dot(ds.d, ds.n) < 0.0)
            return mi.Spectrum(self._radiance(-ds.d, ds.n, active))

        def sample_ray(self, time, sample1, sample2, sample3, active=True):
            raise NotImplementedError("dtof_laser is used for path tracing from the receiver only")

        def sample_position(self, time, sample, active=True):
            raise NotImplementedError("dtof_laser is used for path tracing from the receiver only")

        def traverse(self, callback):
            pass

        def to_string(self):
            kind = "sphere" if self.sphere else "disk"
            return f"DtofLaser[{kind}, cells={self.pattern.cell_count}, area_m2={self.area_m2:.3g}]"

    return DtofLaser


def register() -> None:
    """Register the plugin for the active variant (called by ``backend.use_variant``)."""
    cls = _emitter_class()
    mi.register_emitter(PLUGIN, lambda props: cls(props))


def _emitter(pattern: LaserPattern, rot: np.ndarray, aperture_radius_m: float, **extra) -> dict:
    """The plugin's properties: the registered pattern, the laser axes (columns of ``rot``) and the
    area of an aperture of radius ``aperture_radius_m``; ``extra`` adds shape-specific keys."""
    return {
        "type": PLUGIN,
        "pattern_id": pattern_id(pattern),
        "axis_x": mi.ScalarVector3f(*rot[:, 0]),
        "axis_y": mi.ScalarVector3f(*rot[:, 1]),
        "axis_z": mi.ScalarVector3f(*rot[:, 2]),
        "area_m2": float(np.pi * aperture_radius_m**2),
        **extra,
    }


def laser_disk(
    world_from_laser: np.ndarray, pattern: LaserPattern, radius_m: float = 1.5e-3, setback_m: float = 1e-4
) -> dict:
    """Mitsuba dict of the laser aperture: a disk of ``radius_m`` at the laser origin facing the
    laser's +z, set back by ``setback_m`` so the receiver's own rays never start on it."""
    if not radius_m > 0:
        raise ValueError(f"laser aperture radius_m must be > 0, got {radius_m}")
    m = np.asarray(world_from_laser, dtype=np.float64)
    rot, origin = m[:3, :3], m[:3, 3] - setback_m * m[:3, 2]
    to_world = np.eye(4)
    to_world[:3, :3] = rot * radius_m  # disk lies in local xy with normal +z
    to_world[:3, 3] = origin
    return {
        "type": "disk",
        "to_world": mi.ScalarTransform4f(to_world.tolist()),
        "emitter": _emitter(pattern, rot, radius_m),
    }


def laser_sphere(world_from_laser: np.ndarray, pattern: LaserPattern, radius_m: float = 1.5e-3) -> dict:
    """Mitsuba dict of an omnidirectional laser aperture (spinning LiDARs, whose beams leave in
    every azimuth): a sphere of ``radius_m`` at the laser origin radiating the pattern's intensity
    I(w) through its projected area pi r^2. Its BSDF is ``null``: receiver rays that start inside
    it (a co-located receiver) pass through without scattering."""
    if not radius_m > 0:
        raise ValueError(f"laser aperture radius_m must be > 0, got {radius_m}")
    m = np.asarray(world_from_laser, dtype=np.float64)
    rot = m[:3, :3]
    return {
        "type": "sphere",
        "center": mi.ScalarPoint3f(*m[:3, 3]),
        "radius": float(radius_m),
        "bsdf": {"type": "null"},
        "emitter": _emitter(pattern, rot, radius_m, sphere=True, radius_m=float(radius_m)),
    }


def laser_aperture(world_from_laser: np.ndarray, pattern: LaserPattern, radius_m: float = 1.5e-3) -> dict:
    """The aperture for a pattern: a forward-facing disk for planar (flash, dot) patterns, a
    sphere for spherical (spinning) ones."""
    if pattern.coords == "spherical":
        return laser_sphere(world_from_laser, pattern, radius_m)
    return laser_disk(world_from_laser, pattern, radius_m)


def receiver_inside_aperture(
    world_from_sensor: np.ndarray, world_from_laser: np.ndarray, pattern: LaserPattern, radius_m: float
) -> bool:
    """True when the receiver's rays start inside a spherical aperture (co-located spinning LiDAR):
    each of its paths then crosses the null-BSDF sphere once, which costs one path vertex."""
    if pattern.coords != "spherical":
        return False
    d = np.asarray(world_from_sensor, float)[:3, 3] - np.asarray(world_from_laser, float)[:3, 3]
    return bool(np.linalg.norm(d) < radius_m)
