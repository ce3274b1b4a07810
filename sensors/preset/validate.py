"""Validation of a sensor preset: :func:`validate` raises :class:`PresetError` naming the first
non-physical field (``timing.bin_width_s = -1e-10: must be > 0 seconds``).

Holds the error type and the allowed values of the enumerated fields so that it needs nothing of
:mod:`sensors.preset.schema` at run time (the dataclasses call :func:`validate` when built).
"""

from __future__ import annotations

import math
from typing import TYPE_CHECKING

import numpy as np

from frameio.errors import UserError
from sensors.illuminants import ILLUMINANTS

if TYPE_CHECKING:
    from .schema import (
        Datasheet,
        Detector,
        DeviceErrors,
        Estimation,
        Geometry,
        PhotonBudget,
        SensorPreset,
        Timing,
    )

SENSOR_KINDS = ("flash", "dots", "rotating")
"""``geometry.kind``."""
COUNTING_MODES = ("auto", "poisson", "pileup")
"""``estimation.counting``."""
DETECTOR_KINDS = ("spad", "apd")
"""``detector.kind``."""
ZONE_CLASSES = ("inner", "corner")
"""Entries of ``datasheet.zone``."""


class PresetError(UserError):
    """A preset (built-in name, dict, or file) is invalid; the message names the field at fault."""


def _check(cond: bool, field_name: str, value, why: str) -> None:
    if not cond:
        raise PresetError(f"{field_name} = {value!r}: {why}")


def _check_finite(section, name: str, field: str, lo: float, why: str) -> None:
    """``name.field`` (the attribute ``field`` of ``section``) must be a finite number >= ``lo``."""
    v = getattr(section, field)
    _check(v >= lo and math.isfinite(v), f"{name}.{field}", v, why)


def _check_entries(section, name: str, field: str, ok, why: str) -> None:
    """Every entry of ``name.field`` (a sequence attribute of ``section``) must be ``ok``."""
    v = getattr(section, field)
    _check(all(ok(x) for x in v), f"{name}.{field}", v, why)


def _check_count(section, name: str, field: str, counts: tuple[int, ...], why: str) -> None:
    """``name.field`` (a sequence attribute of ``section``) must have one of ``counts`` entries;
    the error reports its length."""
    n = len(getattr(section, field))
    _check(n in counts, f"{name}.{field}", n, why)


def validate(p: SensorPreset) -> None:
    """Raise PresetError naming the first non-physical field of ``p``."""
    _check(
        isinstance(p.name, str) and p.name != "" and all(c.isalnum() or c == "_" for c in p.name),
        "name",
        p.name,
        "must be a non-empty identifier of letters, digits and '_'",
    )
    g, t, b, e = p.geometry, p.timing, p.budget, p.estimation
    _validate_geometry(g)
    _validate_timing(t)
    _validate_budget(b, e)
    _validate_rig(p)
    _validate_device(p.device, p.detector)
    _validate_datasheet(p.datasheet)


def _validate_geometry(g: Geometry) -> None:
    _check(g.kind in SENSOR_KINDS, "geometry.kind", g.kind, f"must be one of {SENSOR_KINDS}")
    for f in ("zones_x", "zones_y"):
        v = getattr(g, f)
        _check(isinstance(v, int) and 1 <= v <= 4096, f"geometry.{f}", v, "must be an integer in 1..4096")
    for f in ("fov_x_deg", "fov_y_deg"):
        v = getattr(g, f)
        hi = 360.0 if g.kind == "rotating" else 180.0
        _check(
            0.0 < v <= hi if g.kind == "rotating" else 0.0 < v < hi,
            f"geometry.{f}",
            v,
            f"must be in (0, {hi})",
        )
    _check(
        0.0 <= g.beam_divergence_deg <= 10.0,
        "geometry.beam_divergence_deg",
        g.beam_divergence_deg,
        "must be in [0, 10] degrees",
    )
    if g.kind != "flash":
        _check(
            g.beam_divergence_deg > 0.0,
            "geometry.beam_divergence_deg",
            g.beam_divergence_deg,
            "must be > 0 for dot and rotating sensors (it sets the footprint)",
        )
    _check(
        isinstance(g.subpixels, int) and 1 <= g.subpixels <= 256,
        "geometry.subpixels",
        g.subpixels,
        "must be an integer in 1..256",
    )
    _check(
        g.dense_width >= 0 and g.dense_height >= 0,
        "geometry.dense_width",
        (g.dense_width, g.dense_height),
        "must be >= 0",
    )
    if g.kind == "rotating":
        _check(
            len(g.elevation_deg) == g.zones_y and g.zones_x == 1,
            "geometry.elevation_deg",
            len(g.elevation_deg),
            f"needs one entry per laser (zones_y = {g.zones_y}) and zones_x = 1",
        )
        _check(
            all(-90.0 < x < 90.0 for x in g.elevation_deg),
            "geometry.elevation_deg",
            g.elevation_deg,
            "elevations must be in (-90, 90) degrees",
        )
        for f in ("azimuth_offset_deg", "vertical_offset_m"):
            v = getattr(g, f)
            _check(len(v) in (0, g.zones_y), f"geometry.{f}", len(v), f"needs 0 or {g.zones_y} entries")
        _check(
            0.0 < g.azimuth_step_deg <= 10.0,
            "geometry.azimuth_step_deg",
            g.azimuth_step_deg,
            "must be in (0, 10] degrees",
        )
    else:
        _check(
            len(g.elevation_deg) == 0,
            "geometry.elevation_deg",
            g.elevation_deg,
            "only rotating sensors have an elevation table",
        )
    _check(
        0.0 <= g.flash_profile_exponent <= 6.0,
        "geometry.flash_profile_exponent",
        g.flash_profile_exponent,
        "must be in [0, 6]",
    )
    _check(
        0.0 <= g.receiver_cos_power <= 8.0,
        "geometry.receiver_cos_power",
        g.receiver_cos_power,
        "must be in [0, 8]",
    )
    _check(
        0.0 <= g.receiver_fov_deg <= 10.0,
        "geometry.receiver_fov_deg",
        g.receiver_fov_deg,
        "must be in [0, 10] degrees",
    )


def _validate_timing(t: Timing) -> None:
    _check(
        isinstance(t.n_bins, int) and 1 <= t.n_bins <= 65536,
        "timing.n_bins",
        t.n_bins,
        "must be an integer in 1..65536",
    )
    _check(
        t.bin_width_s > 0.0 and math.isfinite(t.bin_width_s),
        "timing.bin_width_s",
        t.bin_width_s,
        "must be > 0 seconds",
    )
    _check(t.start_s >= 0.0, "timing.start_s", t.start_s, "must be >= 0 seconds")
    _check(t.pulse_fwhm_s > 0.0, "timing.pulse_fwhm_s", t.pulse_fwhm_s, "must be > 0 seconds")
    for f in ("spad_jitter_fwhm_s", "tdc_jitter_fwhm_s"):
        _check(getattr(t, f) >= 0.0, f"timing.{f}", getattr(t, f), "must be >= 0 seconds")
    _check(t.repetition_rate_hz > 0.0, "timing.repetition_rate_hz", t.repetition_rate_hz, "must be > 0 Hz")
    _check(
        t.start_s + t.window_s <= 1.0 / t.repetition_rate_hz * (1 + 1e-9),
        "timing.repetition_rate_hz",
        t.repetition_rate_hz,
        "the histogram window must fit in one laser period",
    )
    _check(
        isinstance(t.cycles_per_frame, int) and t.cycles_per_frame >= 1,
        "timing.cycles_per_frame",
        t.cycles_per_frame,
        "must be an integer >= 1",
    )
    _check(t.dead_time_s >= 0.0, "timing.dead_time_s", t.dead_time_s, "must be >= 0 seconds (inf allowed)")
    _check(t.frame_rate_hz > 0.0, "timing.frame_rate_hz", t.frame_rate_hz, "must be > 0 Hz")
    _check(
        0.0 <= t.pulse_tail_fraction < 1.0,
        "timing.pulse_tail_fraction",
        t.pulse_tail_fraction,
        "must be in [0, 1)",
    )
    _check_finite(t, "timing", "pulse_tail_s", 0.0, "must be >= 0 seconds")


def _validate_budget(b: PhotonBudget, e: Estimation) -> None:
    _check(
        200e-9 < b.wavelength_m < 2e-6, "budget.wavelength_m", b.wavelength_m, "must be in (200e-9, 2e-6) m"
    )
    _check(b.pulse_energy_j > 0.0, "budget.pulse_energy_j", b.pulse_energy_j, "must be > 0 J")
    _check(b.aperture_diameter_m > 0.0, "budget.aperture_diameter_m", b.aperture_diameter_m, "must be > 0 m")
    for f in ("optics_efficiency", "pde"):
        _check(0.0 < getattr(b, f) <= 1.0, f"budget.{f}", getattr(b, f), "must be in (0, 1]")
    _check(b.dark_count_rate_hz >= 0.0, "budget.dark_count_rate_hz", b.dark_count_rate_hz, "must be >= 0 Hz")
    _check(
        isinstance(b.spads_per_zone, int) and b.spads_per_zone >= 1,
        "budget.spads_per_zone",
        b.spads_per_zone,
        "must be an integer >= 1",
    )
    _check(b.filter_bandwidth_m > 0.0, "budget.filter_bandwidth_m", b.filter_bandwidth_m, "must be > 0 m")
    _check(
        isinstance(e.max_targets, int) and 1 <= e.max_targets <= 8,
        "estimation.max_targets",
        e.max_targets,
        "must be an integer in 1..8",
    )
    _check(e.detection_k > 0.0, "estimation.detection_k", e.detection_k, "must be > 0")
    _check(e.min_signal_counts >= 0.0, "estimation.min_signal_counts", e.min_signal_counts, "must be >= 0")
    _check(e.min_separation_s >= 0.0, "estimation.min_separation_s", e.min_separation_s, "must be >= 0 s")
    _check(
        e.counting in COUNTING_MODES, "estimation.counting", e.counting, f"must be one of {COUNTING_MODES}"
    )
    _check(
        0.0 < e.pileup_threshold < 1.0, "estimation.pileup_threshold", e.pileup_threshold, "must be in (0, 1)"
    )
    _check(e.merge_width_ratio > 1.0, "estimation.merge_width_ratio", e.merge_width_ratio, "must be > 1")
    _check(e.max_sigma_m >= 0.0, "estimation.max_sigma_m", e.max_sigma_m, "must be >= 0 m")
    _check(abs(e.range_offset_m) < 1.0, "estimation.range_offset_m", e.range_offset_m, "must be in (-1, 1) m")
    _check_finite(e, "estimation", "min_signal_rate_mcps", 0.0, "must be >= 0 Mcps")


def _validate_rig(p: SensorPreset) -> None:
    M = np.asarray(p.extrinsics.rgb_from_sensor, dtype=float)
    _check(M.shape == (4, 4), "extrinsics.rgb_from_sensor", M.shape, "must be 4x4")
    _check(
        np.allclose(M[3], [0, 0, 0, 1])
        and np.allclose(M[:3, :3] @ M[:3, :3].T, np.eye(3), atol=1e-6)
        and np.linalg.det(M[:3, :3]) > 0,
        "extrinsics.rgb_from_sensor",
        M.tolist(),
        "must be a rigid transform (orthonormal rotation, last row 0 0 0 1)",
    )
    _check(
        len(p.extrinsics.emitter_offset_m) == 3,
        "extrinsics.emitter_offset_m",
        p.extrinsics.emitter_offset_m,
        "must have 3 entries (metres)",
    )
    _check(p.range_max_m > 0.0, "range_max_m", p.range_max_m, "must be > 0 m")
    _check(0.0 <= p.range_min_m < p.range_max_m, "range_min_m", p.range_min_m, "must be in [0, range_max_m)")


def _validate_device(d: DeviceErrors, det: Detector) -> None:
    for f in (
        "zone_offset_sigma_m",
        "corner_offset_gain",
        "range_walk_m_per_decade",
        "crosstalk_kcps_per_spad",
    ):
        _check_finite(d, "device", f, 0.0, "must be finite and >= 0")
    _check(
        isinstance(d.offset_seed, int) and d.offset_seed >= 0,
        "device.offset_seed",
        d.offset_seed,
        "must be an integer >= 0",
    )
    _check(
        d.range_walk_ref_kcps > 0.0,
        "device.range_walk_ref_kcps",
        d.range_walk_ref_kcps,
        "must be > 0 kcps",
    )
    _check(
        0.0 <= d.cover_glass_distance_m <= 0.1,
        "device.cover_glass_distance_m",
        d.cover_glass_distance_m,
        "must be in [0, 0.1] m",
    )
    _check(det.kind in DETECTOR_KINDS, "detector.kind", det.kind, f"must be one of {DETECTOR_KINDS}")
    _check_finite(det, "detector", "excess_noise_factor", 1.0, "must be >= 1")
    _check_finite(det, "detector", "amplifier_noise_pe", 0.0, "must be >= 0 photoelectrons")
    _check_finite(det, "detector", "dss_target_rate_mcps", 0.0, "must be finite and >= 0 Mcps (0 = off)")


def _validate_datasheet(ds: Datasheet) -> None:
    n = len(ds.max_range_m)
    for f in ("ambient_w_m2", "reflectance", "zone"):
        _check_count(ds, "datasheet", f, (n,), f"needs {n} entries (max_range_m)")
    _check_count(ds, "datasheet", "range_capped", (0, n), f"needs 0 or {n} entries")
    _check(
        ds.ambient_illuminant in ILLUMINANTS,
        "datasheet.ambient_illuminant",
        ds.ambient_illuminant,
        f"must be one of {ILLUMINANTS}",
    )
    _check_entries(ds, "datasheet", "ambient_w_m2", lambda x: x >= 0, "must be >= 0 W/m^2")
    _check_entries(ds, "datasheet", "reflectance", lambda x: 0 < x <= 1, "must be in (0, 1]")
    _check_entries(ds, "datasheet", "zone", lambda z: z in ZONE_CLASSES, f"entries must be in {ZONE_CLASSES}")
    _check_entries(ds, "datasheet", "max_range_m", lambda x: x > 0, "must be > 0 m")
    m = len(ds.accuracy_from_m)
    for f in ("accuracy_ambient_w_m2", "accuracy_reflectance", "accuracy_to_m", "accuracy_abs_m"):
        _check_count(ds, "datasheet", f, (m,), f"needs {m} entries")
    _check_count(ds, "datasheet", "accuracy_rel", (m,), f"needs {m} entries (accuracy_from_m)")
    _check(
        all(0 <= a < b for a, b in zip(ds.accuracy_from_m, ds.accuracy_to_m, strict=True)),
        "datasheet.accuracy_to_m",
        ds.accuracy_to_m,
        "each interval needs 0 <= accuracy_from_m < accuracy_to_m",
    )
    _check_entries(ds, "datasheet", "accuracy_abs_m", lambda x: x >= 0, "must be >= 0 m")
    _check_entries(ds, "datasheet", "accuracy_rel", lambda x: 0 <= x < 1, "must be in [0, 1)")
    keys = list(zip(ds.accuracy_ambient_w_m2, ds.accuracy_reflectance, strict=True))
    for cond in sorted(set(keys)):
        starts = [a for a, c in zip(ds.accuracy_from_m, keys, strict=True) if c == cond]
        _check(
            all(x < y for x, y in zip(starts, starts[1:])),
            "datasheet.accuracy_from_m",
            starts,
            f"distances must be sorted (increasing) within a condition (ambient, reflectance) = {cond}",
        )
    d = ds.distances_m
    _check(
        all(x > 0 for x in d) and all(x < y for x, y in zip(d, d[1:])),
        "datasheet.distances_m",
        d,
        "must be > 0 m and sorted (strictly increasing)",
    )
    _check(0 < ds.detection_rate < 1, "datasheet.detection_rate", ds.detection_rate, "must be in (0, 1)")
