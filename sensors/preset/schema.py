"""The sensor preset as data: frozen dataclasses (geometry, timing, photon budget, estimation,
device errors, detector, datasheet, rig extrinsics) with a docstring per field giving unit and
range, and their plain-dict round trip (:meth:`SensorPreset.to_dict`, :func:`from_plain_dict`).

Every preset round-trips through dicts, JSON and TOML (:mod:`sensors.preset.io`). Numbers that
come from a datasheet or manual say so where the built-in presets are defined
(:mod:`sensors.preset.st`, :mod:`sensors.preset.velodyne`, ``sensors/preset/data/*.toml``);
numbers that vendors do not publish are marked "assumed" there. Nothing here imports a renderer.

Conventions: the sensor frame is OpenCV-like (x right, y down, z forward, origin at the receiver
aperture). For rotating sensors the sensor frame is x forward, y left, z up (Velodyne's own), and
azimuth grows clockwise seen from above (from +x towards -y), as in Velodyne's packets; see
:meth:`Geometry.beam_directions`.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from frameio.camera import intrinsics
from frameio.units import C_M_S, H_J_S

from .validate import PresetError, validate


def _fwhm_to_sigma(fwhm: float) -> float:
    return fwhm / (2.0 * math.sqrt(2.0 * math.log(2.0)))


@dataclass(frozen=True)
class Geometry:
    """Where the sensor looks: zones of a flash receiver, a dot pattern, or rotating beams."""

    kind: str
    """'flash' (a SPAD array behind a lens, zones on a regular grid in the image plane), 'dots'
    (a projected dot grid, one receiver footprint per dot) or 'rotating' (a spinning column of
    lasers, one beam per laser id and azimuth step)."""
    zones_x: int = 1
    """Flash: zone columns; dots: dot columns. Rotating: unused (1). Range 1..4096."""
    zones_y: int = 1
    """Flash: zone rows; dots: dot rows. Rotating: number of lasers (len(elevation_deg))."""
    fov_x_deg: float = 45.0
    """Full horizontal field of view of the zone / dot grid, degrees, (0, 180). Rotating: 360."""
    fov_y_deg: float = 45.0
    """Full vertical field of view, degrees, (0, 180). Rotating: span of the elevation table."""
    beam_divergence_deg: float = 0.0
    """Dots and rotating beams: full-angle divergence of one dot / beam, degrees, [0, 10]. It is
    also the receiver footprint of that dot/beam. Flash: unused (the zone is the footprint)."""
    elevation_deg: tuple[float, ...] = ()
    """Rotating: elevation of each laser id, degrees, positive up, in laser-id order (the
    manuals' tables). Empty for flash/dots."""
    azimuth_offset_deg: tuple[float, ...] = ()
    """Rotating: per-laser azimuth offset, degrees (VLP-32C staggers its lasers by +-1.4 / 4.2
    deg). Empty means all zero."""
    vertical_offset_m: tuple[float, ...] = ()
    """Rotating: per-laser vertical offset of the beam origin, metres (VLP-16: +-11.2 mm).
    Empty means all zero."""
    azimuth_step_deg: float = 0.2
    """Rotating: azimuth resolution, degrees, (0, 10]. VLP-16: 0.1/0.2/0.4 at 5/10/20 Hz."""
    receiver_fov_deg: float = 0.0
    """Rotating: full-angle field of view of one channel's receiver (detector size / focal
    length), degrees, [0, 10]; 0 = the beam divergence. It sets the ambient light a channel
    collects. Dots: unused (the receiver sees the dot's whole grid cell). Flash: unused."""
    subpixels: int = 16
    """Sub-pixel samples per zone / footprint side that the renderer adapter uses (16 gives
    16x16 rays per zone), 1..256."""
    flash_profile_exponent: float = 0.0
    """Flash: the emitter's radiant intensity grows as cos(theta)^-p off axis (normalised so the
    pulse energy is unchanged), [0, 4]. 0 = uniform per steradian; 3 = uniform irradiance on a
    plane facing the sensor, the "flat-field" profile flash illuminators are designed for. Applied
    per zone in the zone's direction (exact for direct returns). Dots / rotating: unused."""
    receiver_cos_power: float = 4.0
    """Flash: relative illumination of the receiver, the exponent q of its collection efficiency
    across the field for zones of equal size in the image plane: a zone's etendue is
    A cos(theta) Omega_zone * cos(theta)^(q - 4), [0, 8]. 4 = a rectilinear pinhole receiver
    (natural vignetting: the aperture's cos(theta) times the cos^3 of a zone's solid angle);
    0 = flat relative illumination, every zone (an equal block of SPADs) collects the same
    etendue, so a lit plane's ambient is the same in every zone. Applied per zone in its centre
    direction to signal and ambient alike (spad.receiver_gain). Dots / rotating: unused."""
    dense_width: int = 0
    """Width of a densified depth map output (Apple: ARKit's 256x192), pixels; 0 = none."""
    dense_height: int = 0
    """Height of the densified map, pixels; 0 = none."""

    @property
    def n_zones(self) -> int:
        """Number of zones / dots / lasers (beams per azimuth step for rotating sensors)."""
        return self.zones_x * self.zones_y

    def zone_intrinsics(self) -> np.ndarray:
        """Pinhole K (3x3, in zone units) of a flash/dot grid: zone (row, col) centre is pixel
        (col, row); the grid spans exactly fov_x_deg x fov_y_deg."""
        if self.kind == "rotating":
            raise PresetError("geometry.kind: zone_intrinsics() is for 'flash' and 'dots' sensors")
        fx = (self.zones_x / 2.0) / math.tan(math.radians(self.fov_x_deg) / 2.0)
        fy = (self.zones_y / 2.0) / math.tan(math.radians(self.fov_y_deg) / 2.0)
        return intrinsics(fx, fy, self.zones_x / 2.0 - 0.5, self.zones_y / 2.0 - 0.5)

    def zone_directions(self) -> np.ndarray:
        """Unit ray directions (zones_y, zones_x, 3) through zone centres, sensor frame (OpenCV)."""
        K = self.zone_intrinsics()
        u, v = np.meshgrid(np.arange(self.zones_x, dtype=float), np.arange(self.zones_y, dtype=float))
        d = np.stack([(u - K[0, 2]) / K[0, 0], (v - K[1, 2]) / K[1, 1], np.ones_like(u)], axis=-1)
        return d / np.linalg.norm(d, axis=-1, keepdims=True)

    def zone_solid_angle_sr(self) -> np.ndarray:
        """Solid angle of each zone (zones_y, zones_x), steradians. Flash: exact solid angle of the
        zone's rectangle on the image plane; dots/rotating: the divergence cone of one dot/beam."""
        if self.kind != "flash":
            half = math.radians(self.beam_divergence_deg) / 2.0
            omega = 2.0 * math.pi * (1.0 - math.cos(half))
            return np.full((self.zones_y, self.zones_x), omega)
        K = self.zone_intrinsics()
        xs = (np.arange(self.zones_x + 1) - 0.5 - K[0, 2]) / K[0, 0]
        ys = (np.arange(self.zones_y + 1) - 0.5 - K[1, 2]) / K[1, 1]

        def corner(x, y):  # solid angle of the rectangle [0,x]x[0,y] on the z=1 plane (signed)
            return np.arctan2(x * y, np.sqrt(1.0 + x * x + y * y))

        X, Y = np.meshgrid(xs, ys)
        F = corner(X, Y)
        return F[1:, 1:] - F[1:, :-1] - F[:-1, 1:] + F[:-1, :-1]

    def receiver_solid_angle_sr(self) -> np.ndarray:
        """Solid angle each receiver channel collects ambient light from (zones_y, zones_x), sr.
        Flash: the zone; dots: the dot's whole grid cell (the receiver's macro-pixel, as the rig
        builds it), i.e. a flash zone of the dot grid; rotating: a cone of receiver_fov_deg (or
        the beam divergence when 0)."""
        if self.kind == "flash":
            return self.zone_solid_angle_sr()
        if self.kind == "dots":
            return dataclasses.replace(self, kind="flash").zone_solid_angle_sr()
        fov = self.receiver_fov_deg if self.receiver_fov_deg > 0 else self.beam_divergence_deg
        half = math.radians(fov) / 2.0
        return np.full((self.zones_y, self.zones_x), 2.0 * math.pi * (1.0 - math.cos(half)))

    def illuminated_solid_angle_sr(self) -> float:
        """Solid angle the emitter spreads one pulse over, sr: the whole grid for flash sensors, one
        dot/beam cone for dots and rotating beams (pulse energy is per dot / per beam there)."""
        if self.kind == "flash":
            return float(self.zone_solid_angle_sr().sum())
        half = math.radians(self.beam_divergence_deg) / 2.0
        return 2.0 * math.pi * (1.0 - math.cos(half))

    def beam_directions(self, azimuth_deg: np.ndarray | None = None) -> np.ndarray:
        """Rotating sensors: unit directions (n_azimuth, n_lasers, 3) in the sensor's own frame
        (x forward at azimuth 0, y left, z up; azimuth grows clockwise seen from above, as in
        Velodyne's packets, so direction = (cos(el) cos(az), -cos(el) sin(az), sin(el))).
        azimuth_deg defaults to a full turn at azimuth_step_deg."""
        if self.kind != "rotating":
            raise PresetError("geometry.kind: beam_directions() is for 'rotating' sensors")
        if azimuth_deg is None:
            azimuth_deg = np.arange(0.0, 360.0, self.azimuth_step_deg)
        el = np.radians(np.asarray(self.elevation_deg, dtype=float))
        off = np.asarray(self.azimuth_offset_deg or (0.0,) * len(el), dtype=float)
        az = np.radians(np.asarray(azimuth_deg, dtype=float)[:, None] + off[None, :])
        return np.stack(
            [np.cos(el) * np.cos(az), -np.cos(el) * np.sin(az), np.broadcast_to(np.sin(el), az.shape)],
            axis=-1,
        )


@dataclass(frozen=True)
class Timing:
    """Histogram binning, impulse response and the laser cycle."""

    n_bins: int
    """Histogram bins per zone, 1..65536."""
    bin_width_s: float
    """TDC bin width, seconds, > 0 (VL53L5CX-like: 125 ps = 1.87 cm of range)."""
    start_s: float = 0.0
    """Time of the first bin's leading edge after the laser pulse peak, seconds, >= 0."""
    pulse_fwhm_s: float = 1.0e-9
    """Laser pulse full width at half maximum (Gaussian model), seconds, > 0."""
    spad_jitter_fwhm_s: float = 100e-12
    """SPAD timing jitter FWHM (Gaussian), seconds, >= 0."""
    pulse_tail_fraction: float = 0.0
    """Fraction of the detections in the impulse response's slow tail, [0, 1): the diffusion
    tail of a SPAD at NIR wavelengths (carriers generated below the junction) and the VCSEL's
    turn-off tail. The simulated IRF is (1 - f) Gaussian + f (Gaussian convolved with a one-sided
    exponential of time constant pulse_tail_s); the estimator only knows the nominal Gaussian."""
    pulse_tail_s: float = 0.0
    """Time constant of that exponential tail, seconds, >= 0 (0 = no tail)."""
    tdc_jitter_fwhm_s: float = 0.0
    """TDC / electronics jitter FWHM (Gaussian), seconds, >= 0; the TDC's own quantisation is the
    bin integration itself."""
    repetition_rate_hz: float = 1.0e6
    """Laser repetition rate, Hz, > 0. Must leave the histogram window inside one period."""
    cycles_per_frame: int = 10_000
    """Laser cycles accumulated into one histogram (one frame / one beam firing), >= 1."""
    dead_time_s: float = math.inf
    """SPAD dead time after a detection, seconds, >= 0. inf (default) = at most one detection per
    cycle (first-photon / synchronous TCSPC)."""
    frame_rate_hz: float = 15.0
    """Output frame rate, Hz, > 0 (informative; rotating: rotation rate)."""

    @property
    def irf_sigma_s(self) -> float:
        """Standard deviation of the Gaussian impulse response (pulse * jitter * TDC jitter), s."""
        return math.sqrt(
            sum(
                _fwhm_to_sigma(f) ** 2
                for f in (self.pulse_fwhm_s, self.spad_jitter_fwhm_s, self.tdc_jitter_fwhm_s)
            )
        )

    @property
    def irf_fwhm_s(self) -> float:
        """FWHM of the combined impulse response, s."""
        return self.irf_sigma_s * 2.0 * math.sqrt(2.0 * math.log(2.0))

    @property
    def integration_time_s(self) -> float:
        """Time spent firing for one histogram: cycles_per_frame / repetition_rate_hz, s."""
        return self.cycles_per_frame / self.repetition_rate_hz

    @property
    def window_s(self) -> float:
        """Histogram window length, s."""
        return self.n_bins * self.bin_width_s

    @property
    def max_range_m(self) -> float:
        """Largest one-way range whose direct return (OPL 2r) falls inside the histogram, m."""
        return C_M_S * (self.start_s + self.window_s) / 2.0

    @property
    def dead_time_bins(self) -> int:
        """Whole bins of dead time, floor(dead_time_s / bin_width_s) (>= n_bins means first-photon
        only). The dead time starts at the detection instant, uniform within the detecting bin, so
        a SPAD that fires in bin j is blind for bins j+1..j+d with probability 1 - f and for
        j+1..j+d+1 with probability f (f = :attr:`dead_time_fraction`): it re-arms at the first
        bin edge after t_detect + dead_time_s."""
        if not math.isfinite(self.dead_time_s):
            return self.n_bins
        return min(self.n_bins, int(math.floor(self.dead_time_s / self.bin_width_s + 1e-9)))

    @property
    def dead_time_fraction(self) -> float:
        """Fractional part of dead_time_s / bin_width_s, [0, 1) (0 for first-photon sensors)."""
        if not math.isfinite(self.dead_time_s) or self.dead_time_bins >= self.n_bins:
            return 0.0
        x = self.dead_time_s / self.bin_width_s
        f = x - math.floor(x + 1e-9)
        return 0.0 if f < 1e-9 else float(f)

    def bin_edges_s(self) -> np.ndarray:
        """Bin edges (n_bins + 1,), seconds after the pulse peak."""
        return self.start_s + self.bin_width_s * np.arange(self.n_bins + 1)

    def bin_centres_s(self) -> np.ndarray:
        """Bin centres (n_bins,), seconds."""
        return self.start_s + self.bin_width_s * (np.arange(self.n_bins) + 0.5)


@dataclass(frozen=True)
class PhotonBudget:
    """What turns the renderer's transient into photons (see sensors/spad.py: kappa)."""

    wavelength_m: float = 940e-9
    """Laser wavelength, metres, (200e-9, 2e-6)."""
    pulse_energy_j: float = 1.0e-9
    """Optical energy of one pulse, joules, > 0: the whole flash (flash sensors), or one dot /
    one beam (dots, rotating)."""
    aperture_diameter_m: float = 1.5e-3
    """Receiver entrance-pupil diameter, metres, > 0."""
    optics_efficiency: float = 0.5
    """Receiver optics and band-pass filter transmission, (0, 1]."""
    pde: float = 0.05
    """SPAD photon detection efficiency at the wavelength (fill factor included), (0, 1]."""
    dark_count_rate_hz: float = 100.0
    """Dark count rate per SPAD, Hz, >= 0."""
    spads_per_zone: int = 1
    """SPADs whose detections are summed into one zone histogram, >= 1. Pile-up happens per SPAD,
    so more SPADs per zone push the pile-up onset to higher flux."""
    filter_bandwidth_m: float = 20e-9
    """Receiver band-pass filter width, metres, > 0, centred on the laser wavelength: the band the
    rendered scene's NIR emitters (per nm) are integrated over, each with its own spectrum
    (``sensors.illuminants``), and the band a datasheet's ambient figures are given in."""

    @property
    def photon_energy_j(self) -> float:
        """h c / lambda, joules."""
        return H_J_S * C_M_S / self.wavelength_m

    @property
    def aperture_area_m2(self) -> float:
        """pi D^2 / 4, m^2."""
        return math.pi * self.aperture_diameter_m**2 / 4.0


@dataclass(frozen=True)
class Estimation:
    """How targets are found in a histogram (sensors/estimate.py)."""

    max_targets: int = 1
    """Up to K targets per zone, 1..8 (VL53L5CX: up to 4)."""
    detection_k: float = 4.0
    """Detection threshold in background standard deviations: N_win - b w > k sqrt(b w), > 0."""
    min_signal_counts: float = 5.0
    """Also require at least this many background-subtracted counts in the window, >= 0."""
    min_separation_s: float = 0.0
    """Minimum time separation of two targets, seconds, >= 0; 0 = the IRF FWHM."""
    counting: str = "auto"
    """'auto' (pile-up model where detections per cycle per SPAD exceed pileup_threshold),
    'poisson' (low-flux model) or 'pileup' (first-photon / dead-time model) for simulation."""
    pileup_threshold: float = 0.05
    """Detections per cycle per SPAD above which 'auto' uses the pile-up model, (0, 1)."""
    coates: bool = True
    """Undo pile-up with Coates' estimator before peak finding (the log-matched filter)."""
    merge_width_ratio: float = 1.1
    """A peak whose measured width exceeds this times the IRF width is flagged 'merged / large
    pulse' (status 9), > 1."""
    max_sigma_m: float = 0.0
    """Targets whose range sigma exceeds this get status 3 (sigma too high), metres; 0 = off."""
    range_offset_m: float = 0.0
    """Offset calibration the firmware subtracts from every range, metres, |x| < 1 (a unit's
    factory calibration: it removes the mean delay of the pulse tail at the calibration
    condition, not its dependence on signal level)."""
    min_signal_rate_mcps: float = 0.0
    """Firmware signal-rate threshold: targets whose fitted signal rate (whole zone, during
    integration) is below this get status 8 (signal rate too low), Mcps, >= 0; 0 = off. In the
    dark this, not the histogram window, is what ends a SPAD sensor's range."""


@dataclass(frozen=True)
class DeviceErrors:
    """Systematic errors of one physical unit that its factory calibration leaves behind. They act
    on the simulated photons (sensors/spad.py: :func:`~sensors.spad.device_signal`), not on the
    estimator, which knows none of them: a target's measured range is off by them."""

    zone_offset_sigma_m: float = 0.0
    """One-sigma residual range offset per zone after offset calibration, metres, >= 0 (each
    zone's SPADs reach the TDC through their own path; per-unit, drawn once from offset_seed)."""
    corner_offset_gain: float = 0.0
    """Growth of that sigma towards the field's corner: sigma(zone) = zone_offset_sigma_m
    (1 + gain * rho^2), rho = zone centre's field radius / corner radius in [0, 1], >= 0."""
    offset_seed: int = 0
    """Seed of this unit's zone offsets (a different seed = a different unit), >= 0."""
    range_walk_m_per_decade: float = 0.0
    """Signal-dependent range walk, metres per decade of signal rate per SPAD, >= 0: a return of
    rate R reads (range_walk_m_per_decade * log10(range_walk_ref_kcps / R)) long (weak returns
    late, strong early: the front end's rate-dependent timing and the residual of the pile-up
    compensation), clipped to +-3 decades."""
    range_walk_ref_kcps: float = 1000.0
    """Signal rate per SPAD at which the walk is zero (the offset calibration's rate), kcps, > 0."""
    crosstalk_kcps_per_spad: float = 0.0
    """Cover-glass crosstalk: signal rate per SPAD reflected by a cover glass back into the
    receiver, kcps, >= 0 (0 = no cover glass, the datasheet's test condition)."""
    cover_glass_distance_m: float = 0.003
    """Distance of that cover glass from the receiver, metres, [0, 0.1]."""


@dataclass(frozen=True)
class Detector:
    """Photodetector: photon-counting SPADs, or a linear-mode avalanche photodiode (rotating
    LiDARs) whose analog waveform is sampled and thresholded."""

    kind: str = "spad"
    """'spad' (photon counting, sensors/spad.py counting models) or 'apd' (linear mode: a
    Gaussian waveform with excess noise and amplifier noise, no pile-up)."""
    excess_noise_factor: float = 1.0
    """APD excess noise factor F = <M^2>/<M>^2 at the operating gain, >= 1 (silicon APDs at
    M ~ 100: 3-5). The photoelectron shot-noise variance is multiplied by it."""
    amplifier_noise_pe: float = 0.0
    """APD: input-referred amplifier (TIA) noise per waveform sample, in photoelectrons rms (the
    amplifier's noise charge per sample divided by the APD gain), >= 0. Dominant in the dark, so
    the detection threshold is fixed and range grows as sqrt(reflectance)."""
    dss_target_rate_mcps: float = 0.0
    """SPAD sensors: dynamic SPAD selection (DSS) target, Mcps, >= 0; 0 = off (every SPAD on).
    Like ST's FlightSense firmware, the zone enables only as many of its SPADs as keep its total
    detection rate (signal + ambient + dark) at or below this; the rest are off, so under strong
    ambient a bright target's signal and background shrink together (sensors/spad.py
    dss_fraction). This is what makes a lit grey target range nearly as far as a white one."""


@dataclass(frozen=True)
class Datasheet:
    """The vendor's own ranging test, as published: one row per (ambient, reflectance, zone)
    with the typical maximum range at 90 % detection rate, and the accuracy table. Used by
    ``dtof experiment --studies datasheet`` and the calibration tests."""

    source: str = ""
    """Where the table comes from (document, revision, table numbers)."""
    ambient_w_m2: tuple[float, ...] = ()
    """Per range row: ambient irradiance on the target inside the receiver's filter band
    (budget.filter_bandwidth_m around the laser wavelength), W/m^2, >= 0. ST: 5 kLux of a
    halogen lamp = 2 W/m^2 (see ST_AMBIENT)."""
    ambient_illuminant: str = "cie_a"
    """Spectrum of the lit rows' ambient source (``sensors.illuminants.ILLUMINANTS``): with it
    an in-band figure converts to the illuminance a rendered lamp or sun must have
    (``sensors.datasheet.ambient_illuminance_lux``)."""
    reflectance: tuple[float, ...] = ()
    """Per range row: target reflectance at the laser wavelength, (0, 1]."""
    zone: tuple[str, ...] = ()
    """Per range row: 'inner' (the central 2x2 zones; rotating: every beam) or 'corner' (the four
    corner zones)."""
    max_range_m: tuple[float, ...] = ()
    """Per range row: typical maximum range (90 % detection), metres, > 0."""
    range_capped: tuple[float, ...] = ()
    """Per range row: 1 where the published figure is the device's range limit rather than a
    measured detection limit (the simulated range may exceed it), else 0; empty = all 0."""
    accuracy_ambient_w_m2: tuple[float, ...] = ()
    """Per accuracy row: ambient irradiance, W/m^2."""
    accuracy_reflectance: tuple[float, ...] = ()
    """Per accuracy row: target reflectance, (0, 1]."""
    accuracy_from_m: tuple[float, ...] = ()
    """Per accuracy row: start of the distance interval, metres; sorted within a condition."""
    accuracy_to_m: tuple[float, ...] = ()
    """Per accuracy row: end of the distance interval, metres, > accuracy_from_m."""
    accuracy_abs_m: tuple[float, ...] = ()
    """Per accuracy row: absolute bound on |error|, metres, >= 0 (0 = use the relative bound)."""
    accuracy_rel: tuple[float, ...] = ()
    """Per accuracy row: relative bound on |error| / distance, [0, 1)."""
    distances_m: tuple[float, ...] = ()
    """Distances the datasheet study sweeps, metres, strictly increasing, > 0."""
    detection_rate: float = 0.9
    """Detection rate that defines 'maximum range', (0, 1)."""

    @property
    def has_table(self) -> bool:
        """True when the preset carries a published range table."""
        return len(self.max_range_m) > 0

    def accuracy_bound_m(self, ambient_w_m2: float, reflectance: float, distance_m: float) -> float:
        """The published |error| bound at a distance for the nearest tabulated condition, metres
        (nan outside every interval)."""
        if not self.accuracy_from_m:
            return float("nan")
        amb = np.asarray(self.accuracy_ambient_w_m2)
        rho = np.asarray(self.accuracy_reflectance)
        a = amb[np.argmin(np.abs(amb - ambient_w_m2))]
        r = rho[np.argmin(np.abs(rho - reflectance))]
        for i in range(len(self.accuracy_from_m)):
            if amb[i] == a and rho[i] == r and self.accuracy_from_m[i] <= distance_m <= self.accuracy_to_m[i]:
                return max(self.accuracy_abs_m[i], self.accuracy_rel[i] * distance_m)
        return float("nan")


@dataclass(frozen=True)
class Extrinsics:
    """Rig geometry: where the sensor sits relative to the RGB camera, and its emitter."""

    rgb_from_sensor: tuple[tuple[float, ...], ...] = (
        (1.0, 0.0, 0.0, 0.0),
        (0.0, 1.0, 0.0, 0.0),
        (0.0, 0.0, 1.0, 0.0),
        (0.0, 0.0, 0.0, 1.0),
    )
    """4x4 rigid transform, sensor frame -> RGB camera frame (both OpenCV; metres). Rotating
    sensors: from the Velodyne frame (x fwd, y left, z up) to the RGB camera frame."""
    emitter_offset_m: tuple[float, float, float] = (0.0, 0.0, 0.0)
    """Laser emitter position in the sensor (receiver) frame, metres."""

    def matrix(self) -> np.ndarray:
        """rgb_from_sensor as a (4, 4) float64 array."""
        return np.asarray(self.rgb_from_sensor, dtype=float)


def rigid(x: float, y: float, z: float, rotation=None) -> tuple[tuple[float, ...], ...]:
    """A 4x4 rigid transform (as ``Extrinsics.rgb_from_sensor`` holds it): translation (x, y, z),
    metres, and an optional 3x3 rotation (default identity)."""
    M = np.eye(4)
    if rotation is not None:
        M[:3, :3] = rotation
    M[:3, 3] = (x, y, z)
    return tuple(tuple(float(v) for v in row) for row in M)


@dataclass(frozen=True)
class SensorPreset:
    """A complete dToF sensor model: geometry, timing, photon budget, estimation and rig."""

    name: str
    """Identifier used in file names (dtof/<name>.npz), [a-z0-9_]+."""
    geometry: Geometry
    timing: Timing
    budget: PhotonBudget
    estimation: Estimation = field(default_factory=Estimation)
    extrinsics: Extrinsics = field(default_factory=Extrinsics)
    device: DeviceErrors = field(default_factory=DeviceErrors)
    detector: Detector = field(default_factory=Detector)
    datasheet: Datasheet = field(default_factory=Datasheet)
    range_max_m: float = 4.0
    """Rated maximum range, metres (datasheet), > 0. Informative: targets beyond it are still
    reported while the histogram window holds them (timing.max_range_m)."""
    range_min_m: float = 0.0
    """Rated minimum range (blind zone), metres, >= 0. Nearer estimates are dropped."""
    description: str = ""
    """One line for humans."""
    sources: tuple[str, ...] = ()
    """Where the numbers come from (datasheets, manuals)."""

    def __post_init__(self):
        validate(self)

    def to_dict(self) -> dict[str, Any]:
        """Plain, JSON/TOML-safe dict (tuples become lists; inf becomes the string 'inf')."""

        def clean(v):
            if isinstance(v, float) and not math.isfinite(v):
                return "inf" if v > 0 else "-inf"
            if isinstance(v, tuple | list):
                return [clean(x) for x in v]
            if isinstance(v, dict):
                return {k: clean(x) for k, x in v.items()}
            return v

        return clean(dataclasses.asdict(self))

    def ideal(self) -> SensorPreset:
        """The same sensor as a perfect unit: a Gaussian pulse without tail (the nominal IRF the
        estimator assumes), no zone offsets, range walk or crosstalk, a flash uniform per sr and
        no firmware signal-rate threshold or SPAD selection. What the physics tests check exactness
        against."""
        return dataclasses.replace(
            self,
            detector=dataclasses.replace(self.detector, dss_target_rate_mcps=0.0),
            timing=dataclasses.replace(self.timing, pulse_tail_fraction=0.0, pulse_tail_s=0.0),
            geometry=dataclasses.replace(self.geometry, flash_profile_exponent=0.0, receiver_cos_power=4.0),
            estimation=dataclasses.replace(self.estimation, min_signal_rate_mcps=0.0, range_offset_m=0.0),
            device=DeviceErrors(),
        )

    def replace_fields(self, overrides: dict[str, Any]) -> SensorPreset:
        """A copy with dotted-path overrides, e.g. {"timing.n_bins": 128, "name": "mine"}."""
        d = self.to_dict()
        for key, value in overrides.items():
            parts = key.split(".")
            node = d
            for p in parts[:-1]:
                if p not in node or not isinstance(node[p], dict):
                    raise PresetError(f"override '{key}': no section '{p}'")
                node = node[p]
            if parts[-1] not in node:
                raise PresetError(f"override '{key}': unknown field '{parts[-1]}'")
            node[parts[-1]] = value
        return from_plain_dict(SensorPreset, d, "")


def from_plain_dict(cls, data: dict[str, Any], where: str = ""):
    """Build dataclass ``cls`` (a preset or one of its sections) from a plain dict as read from
    TOML/JSON, with type coercion; unknown keys and wrong types raise PresetError naming the field
    (``where`` is the dotted path of ``data``, "" for a whole preset)."""
    if not isinstance(data, dict):
        raise PresetError(f"{where}: expected a table/dict, got {type(data).__name__}")
    fields = {f.name: f for f in dataclasses.fields(cls)}
    unknown = sorted(set(data) - set(fields))
    if unknown:
        raise PresetError(f"{where}.{unknown[0]}: unknown field; valid fields are {sorted(fields)}")
    kwargs = {}
    for name, value in data.items():
        default = fields[name].default
        label = f"{where}.{name}" if where else name
        try:
            if name in SECTIONS and cls is SensorPreset:
                kwargs[name] = from_plain_dict(SECTIONS[name], value, name)
                continue
            if isinstance(value, str) and value in ("inf", "-inf") and name != "name":
                value = float(value)
            if name == "rgb_from_sensor":
                value = tuple(tuple(float(x) for x in row) for row in value)
            elif isinstance(value, list | tuple):
                value = tuple(float(x) if not isinstance(x, str) else x for x in value)
            elif isinstance(default, bool):
                if not isinstance(value, bool):
                    raise TypeError("expected true/false")
            elif isinstance(default, int) and not isinstance(default, bool):
                if isinstance(value, float) and value.is_integer():
                    value = int(value)
                if not isinstance(value, int) or isinstance(value, bool):
                    raise TypeError("expected an integer")
            elif isinstance(default, float):
                if isinstance(value, bool) or not isinstance(value, int | float):
                    raise TypeError("expected a number")
                value = float(value)
            elif name in ("n_bins", "cycles_per_frame", "spads_per_zone") and isinstance(value, float):
                if not value.is_integer():
                    raise TypeError("expected an integer")
                value = int(value)
            elif name in ("bin_width_s",) and isinstance(value, int):
                value = float(value)
        except PresetError:
            raise  # a section's own error already names its field: no dump of the section
        except (TypeError, ValueError) as exc:
            raise PresetError(f"{label} = {value!r}: {exc}") from None
        kwargs[name] = value
    missing = [
        n
        for n, f in fields.items()
        if f.init and n not in kwargs and f.default is f.default_factory is dataclasses.MISSING
    ]
    if missing:  # named here: the dataclass's TypeError would speak of __init__ arguments
        raise PresetError(
            f"{where or 'preset'}: missing required field(s) {', '.join(missing)}"
            + ("" if where else " (or a 'base' preset to start from)")
        )
    try:
        return cls(**kwargs)
    except TypeError as exc:
        raise PresetError(f"{where or 'preset'}: {exc}") from None


SECTIONS = {
    "geometry": Geometry,
    "timing": Timing,
    "budget": PhotonBudget,
    "estimation": Estimation,
    "extrinsics": Extrinsics,
    "device": DeviceErrors,
    "detector": Detector,
    "datasheet": Datasheet,
}
