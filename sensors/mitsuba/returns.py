"""Rendered returns of a preset's rig in a scene: the one call the simulator and the experiments
make into Mitsuba. Output is plain numpy (:class:`SensorReturns`); the SPAD physics runs after.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass

import numpy as np

from ..preset import SensorPreset
from . import laser, raycast, transient
from .rig import SensorRig, build_rig, build_scene
from .settings import MODES, RenderSettings  # noqa: F401 - re-exported
from .transient import TimeBins


@dataclass(frozen=True)
class SensorReturns:
    """What the renderer hands to the SPAD model, per footprint (rows x cols grid)."""

    rig: SensorRig
    """Receiver/laser geometry and poses."""
    transient: np.ndarray
    """(rows, cols, T) float64 returned energy per transient bin, m^-2 of aperture per J emitted."""
    bins: TimeBins
    """Time axis of ``transient``."""
    reflectance: np.ndarray
    """(rows, cols) float64 mean diffuse reflectance seen by the footprint's sub-rays (misses
    count 0): scales the ambient light the footprint collects."""
    hit_fraction: np.ndarray
    """(rows, cols) float64 fraction of sub-rays that hit geometry."""
    first_range_m: np.ndarray
    """(rows, cols) float64 mean receiver-to-first-hit distance of the sub-rays that hit (0 = none):
    a geometric reference, not a measurement."""
    settings: RenderSettings
    """How it was rendered."""
    ray_opl_m: np.ndarray | None = None
    """Ray mode: (rows*cols, S) optical path of every sub-ray, metres (0 = no return)."""
    ambient_radiance: np.ndarray | None = None
    """(rows, cols) mean radiance from the scene's own emitters seen by each footprint, in the
    ambient scene's units (``rig.load_ambient_scene``: W m^-2 sr^-1 inside the receiver's filter
    band); None when not rendered."""
    ray_energy: np.ndarray | None = None
    """Ray mode: (rows*cols, S) returned energy of every sub-ray, m^-2 per J (the transient is
    their tent-binned sum; the SPAD model uses these exact arrival times instead)."""


def render_returns(
    shapes: list,
    preset: SensorPreset,
    world_from_camera: np.ndarray,
    settings: RenderSettings | None = None,
    ambient_scene=None,
    **footprint_options,
) -> SensorReturns:
    """Render a preset's returns in a scene made of ``shapes`` (Mitsuba shape objects or dicts).

    The Mitsuba variant must have been set with :func:`sensors.mitsuba.backend.use_variant`.
    ``ambient_scene`` (the scene with its own emitters, :func:`rig.load_ambient_scene`: the same
    geometry as ``shapes``) adds the ambient radiance each footprint sees; in transient mode it is
    also the scene the surface probe intersects.
    """
    settings = RenderSettings() if settings is None else settings
    if settings.azimuth_step_deg is not None:
        footprint_options.setdefault("azimuth_step_deg", settings.azimuth_step_deg)
    rig = build_rig(
        preset,
        world_from_camera,
        baseline_m=settings.baseline_m,
        laser_radius_m=settings.laser_radius_m,
        **footprint_options,
    )
    t = preset.timing
    ov = settings.oversample_for(t.bin_width_s)
    bins = TimeBins(t.n_bins * ov, t.bin_width_s / ov, t.start_s)
    sub = int(settings.subpixels or preset.geometry.subpixels)
    settings = dataclasses.replace(settings, spp=settings.spp_for(sub))  # recorded as rendered
    fp = rig.footprints
    rows, cols = fp.grid_shape
    # the probe only intersects and reads reflectances: the ambient scene, holding the same shapes,
    # serves (one acceleration structure less to build per frame)
    probe_scene = ambient_scene if ambient_scene is not None and settings.mode == "transient" else None
    scene_plain = build_scene(shapes) if probe_scene is None else probe_scene
    probe_sub = sub if settings.mode == "ray" else max(1, min(sub, 4))
    if settings.mode == "ray":
        rr = raycast.ray_returns(
            scene_plain,
            fp,
            rig.world_from_sensor,
            rig.world_from_laser,
            rig.pattern,
            sub=probe_sub,
            spp=settings.ray_spp,
            specular_bounce=settings.specular_bounce,
            seed=settings.seed,
            laser_radius_m=settings.laser_radius_m,
        )
        range_m, reflectance = rr.range_m, rr.reflectance
    else:  # the transient carries the returns: only the surfaces' geometry and reflectance here
        range_m, reflectance = raycast.first_hits(
            scene_plain, fp, rig.world_from_sensor, sub=probe_sub, spp=settings.ray_spp, seed=settings.seed
        )
    per = probe_sub * probe_sub * settings.ray_spp
    hit = (range_m > 0).reshape(fp.count, per)
    refl = reflectance.reshape(fp.count, per).mean(axis=1)
    hits = hit.sum(axis=1)
    first = np.where(hits > 0, (range_m.reshape(fp.count, per) * hit).sum(axis=1) / np.maximum(hits, 1), 0.0)
    ray_opl = ray_energy = None
    if settings.mode == "ray":
        bins = TimeBins(t.n_bins, t.bin_width_s, t.start_s)  # tent binning keeps arrival times exact
        hist = raycast.bin_returns(rr, bins, fp.grid_shape)
        ray_opl, ray_energy = rr.opl_m.reshape(fp.count, per), rr.energy.reshape(fp.count, per)
    else:
        scene = build_scene(shapes, rig)
        hist = transient.render_transient(
            scene,
            fp,
            rig.world_from_sensor,
            bins,
            sub=sub,
            spp=settings.spp,
            max_depth=settings.max_depth,
            seed=settings.seed,
            pass_through_vertices=int(
                laser.receiver_inside_aperture(
                    rig.world_from_sensor, rig.world_from_laser, rig.pattern, rig.laser_radius_m
                )
            ),
        ).histogram
    amb = None
    if ambient_scene is not None:
        amb = raycast.footprint_radiance(
            ambient_scene,
            fp,
            rig.world_from_sensor,
            sub=probe_sub,
            spp=max(1, settings.ray_spp),
            seed=settings.seed,
        ).reshape(rows, cols)
    return SensorReturns(
        rig=rig,
        transient=hist,
        bins=bins,
        reflectance=refl.reshape(rows, cols),
        hit_fraction=(hits / per).reshape(rows, cols),
        first_range_m=first.reshape(rows, cols),
        settings=settings,
        ray_opl_m=ray_opl,
        ambient_radiance=amb,
        ray_energy=ray_energy,
    )
