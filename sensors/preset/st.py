"""The ST FlightSense multizone presets (VL53L5CX, VL53L7CX, VL53L8CX, each in its 4x4 and 8x8
mode): the family's architecture here, each part's datasheet tables and fitted numbers in
``sensors/preset/data/<part>.toml`` (:func:`st_part` reads one).

Numbers marked "assumed" are not published by ST; they were chosen (or fitted, see
``StCalibration``) so that the simulated part reproduces its datasheet's range table to
first order (docs/sensors.md "Calibration against the datasheets").
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from sensors.illuminants import in_band_irradiance_per_lux

from . import schema
from .tables import Table, read_table
from .validate import PresetError

ST_FAMILY_SOURCES = (
    "ST UM2884 (VL53L5CX ULD API): per zone/target distance_mm, range_sigma_mm, signal_per_spad and "
    "ambient_per_spad (kcps/SPAD), nb_target_detected, target_status (5 valid, 9 valid with large "
    "pulse / merged, 255 no target); default integration time 5 ms; up to 4 targets per zone",
    "assumed (not published): pulse energy, SPADs per zone, repetition rate, bin width, pulse FWHM",
)
"""The sources every ST preset lists after its part's own (``sources`` of ``data/<part>.toml``): the
driver's outputs, and what :func:`_st_multizone` assumes."""


def _st_table(source, rows, accuracy, top_m):
    """A Datasheet from (ambient W/m^2, reflectance, zone, typical max range mm) rows and
    accuracy rows (ambient, reflectance, from mm, to mm, abs mm, rel); entries at the device's
    range limit (``top_m``) are marked capped."""
    acc = list(accuracy)
    return schema.Datasheet(
        source=source,
        ambient_w_m2=tuple(float(r[0]) for r in rows),
        reflectance=tuple(float(r[1]) for r in rows),
        zone=tuple(r[2] for r in rows),
        max_range_m=tuple(r[3] / 1000.0 for r in rows),
        range_capped=tuple(1.0 if r[3] / 1000.0 >= top_m - 1e-9 else 0.0 for r in rows),
        accuracy_ambient_w_m2=tuple(float(a[0]) for a in acc),
        accuracy_reflectance=tuple(float(a[1]) for a in acc),
        accuracy_from_m=tuple(a[2] / 1000.0 for a in acc),
        accuracy_to_m=tuple(a[3] / 1000.0 for a in acc),
        accuracy_abs_m=tuple(a[4] / 1000.0 for a in acc),
        accuracy_rel=tuple(float(a[5]) for a in acc),
        # 2.5 cm steps to 1 m, then 10 cm: short lit ranges (VL53L7CX: 25-65 cm) need the finer grid
        distances_m=tuple(round(0.025 * k, 3) for k in range(2, 40))
        + tuple(round(0.1 * k, 3) for k in range(10, int(round(10 * 1.2 * top_m)) + 1)),
        detection_rate=0.9,
    )


def _st_accuracy(rel):
    """ST's accuracy table: +-15 mm from 20 to 200 mm, then +-rel[(ambient, reflectance)] of the
    distance from 201 mm to 4 m."""
    rows = []
    for (amb, rho), r in rel.items():
        rows.append((amb, rho, 20, 200, 15, 0.0))
        rows.append((amb, rho, 201, 4000, 0, r))
    return rows


@dataclass(frozen=True)
class _StAmbient:
    """The lit condition of ST's multizone range tables, in one place.

    ST's tables (DS13754 / DS13865 / DS14161, test conditions) label it "5 kLux" and realise it as
    "2 W/m^2 target irradiance at 940 nm"; the spectrum is not named for these parts. ST's
    single-zone VL6180X ambient tests (DocID026171) use a diffuse halogen source in an integrating
    sphere, so the lamp is taken as CIE illuminant A (``sensors.illuminants``). 5 klux of it is
    0.194 W m^-2 nm^-1 at 940 nm; ST's 2 W/m^2 then fixes the receiver's effective filter band at
    10.3 nm (ST publishes no filter width). Sunlight of the same illuminance puts 13x less into that
    band, which is why a datasheet "5 kLux" is a bright NIR condition: a sunlit target reaches
    2 W/m^2 in this band at about 70 klux."""

    illuminance_lux: float = 5000.0
    illuminant: str = "cie_a"
    in_band_w_m2: float = 2.0

    @property
    def filter_bandwidth_m(self) -> float:
        """The filter width at which ``illuminance_lux`` of ``illuminant`` is ``in_band_w_m2``, m."""
        bw = 20e-9
        for _ in range(6):  # the lamp's spectrum is smooth: in-band ~ linear in the width
            per_lux = in_band_irradiance_per_lux(self.illuminant, 940e-9, bw)
            bw *= self.in_band_w_m2 / (self.illuminance_lux * per_lux)
        return bw


ST_AMBIENT = _StAmbient()
"""ST's "5 kLux" lit condition (halogen lamp, 2 W/m^2 in band)."""


@dataclass(frozen=True)
class StCalibration:
    """The unpublished numbers of an ST multizone part in one mode (``[mode.NxN.calibration]`` of
    its data file), fitted so that the simulated part reproduces its datasheet's range table
    (tests/sensors/test_sensors_datasheet.py checks it)."""

    pulse_energy_j: float
    """Flash energy per laser cycle, J (sets the lit ranges against the 2 W/m^2 background)."""
    min_signal_rate_mcps: float
    """Firmware signal-rate threshold of a zone, Mcps (sets the dark ranges)."""
    frame_rate_hz: float
    """The datasheet table's frame rate; integration = 90 % of the frame (continuous mode)."""
    flash_profile_exponent: float
    """geometry.flash_profile_exponent of the part (sets its corner zones' share of the range)."""


ST_DSS_TARGET_MCPS = 3000.0
"""Dynamic SPAD selection target of the ST multizone parts: a zone's total detection rate, Mcps.
ST's histogram-ranging drivers (VL53L1 / VL53LX: ``dss_config__target_total_rate_mcps``, default
40 Mcps in histogram mode for their own SPAD array) cut the enabled SPADs to hold a zone's total
rate at a target; the multizone parts' target is not published. Assumed and fitted once for the
family (VL53L7CX 4x4 lit grey vs white): with this model's assumed receiver (1024 SPADs per 4x4
zone) 5 kLux on a white target gives 5-9 Gcps per 4x4 zone, so DSS engages under 5 kLux in the
4x4 modes on bright targets and stays off in the dark and in the 8x8 modes (a quarter of the
SPADs per zone)."""


def _inner_flash_share(res: int, fov_deg: float, exponent: float) -> float:
    """The central 2x2 zones' flash intensity relative to a uniform-per-sr flash of the same
    energy (``sensors.spad.flash_profile`` there) for a cos^-exponent profile."""
    g = schema.Geometry(kind="flash", zones_x=res, zones_y=res, fov_x_deg=fov_deg, fov_y_deg=fov_deg)
    w = g.zone_directions()[..., 2] ** (-exponent)
    omega = g.zone_solid_angle_sr()
    c = res // 2
    return float(np.mean(w[c - 1 : c + 1, c - 1 : c + 1]) * omega.sum() / (w * omega).sum())


def _st_multizone(
    part: str, res: int, fov_deg: float, cal: StCalibration, table, sources
) -> schema.SensorPreset:
    """An ST FlightSense multizone sensor (VL53L5CX / VL53L7CX / VL53L8CX) in its 4x4 or 8x8
    mode, with its datasheet table; ``cal`` holds the fitted unpublished numbers."""
    rep_hz = 2.0e6  # assumed; 500 ns period > the 32 ns window
    cycles = int(round(0.9 * rep_hz / cal.frame_rate_hz))
    return schema.SensorPreset(
        name=f"{part}_{res}x{res}",
        description=f"ST {part.upper()} multizone dToF, {res}x{res} zones over {fov_deg:g}x{fov_deg:g} deg, "
        "940 nm flash",
        geometry=schema.Geometry(
            kind="flash",
            zones_x=res,
            zones_y=res,
            fov_x_deg=fov_deg,
            fov_y_deg=fov_deg,
            # Assumed (ST publishes neither): a receiver lens with flat relative illumination, so
            # every zone (an equal block of SPADs) collects the same etendue and a lit target's
            # ambient is the same in every zone; and a flash diffuser that brightens the field
            # edge as cos^-p, short of flat-field (p = 3; fitted per part, data/<part>.toml: 1-2).
            # Together they give the tables' corner zones 85-90 % of the inner range in the dark
            # AND under ambient. A cos^4 pinhole receiver cannot: its corners collect 0.6x the
            # ambient and ranged as far as the inner zones in the lit rows (1.01-1.08x, against
            # 0.81-0.91x published).
            flash_profile_exponent=cal.flash_profile_exponent,
            receiver_cos_power=0.0,
            subpixels=16 if res == 8 else 32,
        ),
        timing=schema.Timing(
            n_bins=256,  # 256 x 125 ps = 32 ns window: direct returns up to 4.8 m
            bin_width_s=125e-12,
            start_s=0.0,
            pulse_fwhm_s=2.0e-9,  # assumed: VCSEL driver pulse; sets the ~60 cm two-target separation
            spad_jitter_fwhm_s=150e-12,  # typical CMOS SPAD at 940 nm
            tdc_jitter_fwhm_s=50e-12,
            # assumed: a 940 nm photon is mostly absorbed below a CMOS SPAD's junction, and the
            # carriers that diffuse back make a slow tail (a few hundred ps) of 10-20 % of the counts
            pulse_tail_fraction=0.15,
            pulse_tail_s=0.4e-9,
            repetition_rate_hz=rep_hz,
            cycles_per_frame=cycles,  # continuous mode: integration ~ the frame period
            dead_time_s=math.inf,  # synchronous: one detection per SPAD per cycle
            frame_rate_hz=cal.frame_rate_hz,
        ),
        # Receiver (assumed, made self-consistent by etendue): a 1.5 mm f/1.25 lens (f = 1.9 mm)
        # images the field onto a 128 x 128 array of 12 um SPADs split into zones; each SPAD
        # collects A_lens Omega_zone / n ~ (12 um)^2 pi / (4 N^2), which puts full sun at 940 nm on
        # a white target at 1e4-3e4 kcps/SPAD (outdoor worst cases of real sensors). Zone totals
        # (what ranging statistics depend on) do not depend on the SPAD count; pile-up does.
        budget=schema.PhotonBudget(
            wavelength_m=940e-9,
            pulse_energy_j=cal.pulse_energy_j,
            aperture_diameter_m=1.5e-3,  # assumed receiver lens
            optics_efficiency=0.5,
            pde=0.05,  # CMOS SPAD PDE at 940 nm is a few percent (fill factor included)
            dark_count_rate_hz=100.0,
            spads_per_zone=256 if res == 8 else 1024,  # assumed: 128 x 128 SPADs split into zones
            filter_bandwidth_m=ST_AMBIENT.filter_bandwidth_m,  # implied by ST's 5 kLux = 2 W/m^2
        ),
        estimation=schema.Estimation(
            max_targets=4,
            detection_k=4.0,
            min_signal_counts=10.0,
            counting="auto",
            coates=True,
            merge_width_ratio=1.1,
            max_sigma_m=0.15,
            min_signal_rate_mcps=cal.min_signal_rate_mcps,
            # the factory offset calibration: the pulse tail's delay through the nominal-IRF fit
            # on a white target at 1 m (measured with the datasheet study, tail only: 12 mm)
            range_offset_m=0.012,
        ),
        # assumed: what ST's factory offset calibration leaves (a few mm per zone, more at the
        # corners, where the datasheet allows 4 % more), and a walk of 1 cm per decade of signal
        # rate (weak returns read long), zero at the rate of a white target at ~20 cm (10 kcps per
        # SPAD at the VL53L5CX 8x8's pulse energy; the rate per SPAD scales with the energy)
        device=schema.DeviceErrors(
            zone_offset_sigma_m=0.005,
            corner_offset_gain=1.2,
            offset_seed=0,
            range_walk_m_per_decade=0.01,
            # the walk's zero follows the inner zones' signal per SPAD: fitted (10 kcps per 60 pJ)
            # with a cos^-5 flash, it moves with the share of the flash the inner zones get
            range_walk_ref_kcps=10.0
            * cal.pulse_energy_j
            / 6.0e-11
            * _inner_flash_share(res, fov_deg, cal.flash_profile_exponent)
            / _inner_flash_share(res, fov_deg, 5.0),
        ),
        detector=schema.Detector(dss_target_rate_mcps=ST_DSS_TARGET_MCPS),
        # assumed mount: sensor 2 cm to the right of the RGB camera, emitter 4 mm beside the receiver
        extrinsics=schema.Extrinsics(
            rgb_from_sensor=schema.rigid(0.02, 0.0, 0.0), emitter_offset_m=(0.004, 0.0, 0.0)
        ),
        datasheet=table,
        range_max_m=4.0,
        range_min_m=0.02,
        sources=sources,
    )


@dataclass(frozen=True)
class StMode:
    """One mode (4x4 or 8x8) of a part's data file."""

    source: str
    """Where the range table comes from (document, revision, table)."""
    max_range: list[tuple]
    """(ambient W/m^2, reflectance, zone, typical max range mm) rows."""
    accuracy_rel: dict[tuple[float, float], float]
    """(ambient W/m^2, reflectance) -> relative accuracy bound 201-4000 mm; empty when the part
    borrows another's (``accuracy_of``)."""
    calibration: StCalibration


@dataclass(frozen=True)
class StPart:
    """A part's data file, ``data/<part>.toml``."""

    fov_deg: float
    sources: tuple[str, ...]
    """The part's own sources (the family's, ST_FAMILY_SOURCES, follow them in a preset)."""
    path: str
    """The data file."""
    accuracy_of: str
    """The part whose accuracy table this one repeats ("" = its own)."""
    modes: dict[int, StMode]
    """Zones per side (4, 8) -> the mode."""


def _st_mode(t: Table, own_accuracy: bool) -> StMode:
    rows = t.rows("max_range", (float, float, str, float), "ambient W/m^2, reflectance, zone, max range mm")
    acc = {}
    if own_accuracy:
        acc = {
            (a, r): rel
            for a, r, rel in t.rows("accuracy_rel", (float,) * 3, "ambient W/m^2, reflectance, rel")
        }
    c = t.table("calibration")
    cal = StCalibration(
        pulse_energy_j=c.number("pulse_energy_j"),
        min_signal_rate_mcps=c.number("min_signal_rate_mcps"),
        frame_rate_hz=c.number("frame_rate_hz"),
        flash_profile_exponent=c.number("flash_profile_exponent"),
    )
    return StMode(source=t.text("source"), max_range=rows, accuracy_rel=acc, calibration=cal)


def st_part(part: str) -> StPart:
    """Read ``data/<part>.toml`` (every key checked; errors name the file and key)."""
    with read_table(part) as t:
        accuracy_of = t.text("accuracy_of") if t.has("accuracy_of") else ""
        fov_deg, sources, modes = t.number("fov_deg"), t.texts("sources"), t.table("mode")
        parsed = {}
        for key in modes.keys():
            n = key.partition("x")[0]
            if not (n.isdigit() and key == f"{n}x{n}"):
                raise modes.error(key, "a mode is named NxN (zones per side), e.g. 8x8")
            parsed[int(n)] = _st_mode(modes.table(key), own_accuracy=not accuracy_of)
    return StPart(fov_deg=fov_deg, sources=sources, path=str(t.path), accuracy_of=accuracy_of, modes=parsed)


def st_preset(part: str, res: int) -> schema.SensorPreset:
    """The preset ``<part>_<res>x<res>`` of an ST multizone part, from its data file."""
    spec = st_part(part)
    if res not in spec.modes:
        raise PresetError(f"{spec.path}: mode.{res}x{res}: missing")
    mode = spec.modes[res]
    if spec.accuracy_of:
        # the white (0.88) figure for reflectances above 0.5, the grey (0.13) one below
        other = st_part(spec.accuracy_of)
        ref = other.modes[res].accuracy_rel if res in other.modes else {}
        acc = {}
        for a, r, _z, _m in mode.max_range:
            key = (a, 0.88 if r > 0.5 else 0.13)
            if key not in ref:
                where = f"{other.path}: mode.{res}x{res}.accuracy_rel"
                raise PresetError(f"{where}: no row for (ambient, reflectance) = {key} ({spec.path} uses it)")
            acc[(a, r)] = ref[key]
    else:
        acc = mode.accuracy_rel
    table = _st_table(mode.source, mode.max_range, _st_accuracy(acc), 4.0)
    return _st_multizone(part, res, spec.fov_deg, mode.calibration, table, spec.sources + ST_FAMILY_SOURCES)
