"""The Velodyne presets (VLP-16, VLP-32C, HDL-32E): rotating linear-mode APD LiDARs. The family's
receiver, estimator and mount are here; each model's laser table, rated range and accuracy are in
``sensors/preset/data/<model>.toml`` (:func:`velodyne_preset` reads one).
"""

from __future__ import annotations

import numpy as np

from . import schema
from .tables import read_table

# A Velodyne frame (x fwd, y left, z up) mounted looking along the camera's z axis:
# camera x = -y_v, camera y = -z_v, camera z = x_v.
_CAMERA_FROM_VELODYNE = np.array([[0.0, -1.0, 0.0], [0.0, 0.0, -1.0], [1.0, 0.0, 0.0]])

# Rated range of the spinning LiDARs, and the reflectance it holds at. What was found (search of
# public copies, December 2026; see docs/sensors.md "Rated ranges"):
# - VLP-16: "range from 1m to 100m" (VLP-16 User Manual and Programming Guide 63-9243 Rev A,
#   p. 3, quoted in https://github.com/ros-drivers/velodyne/issues/60); no reflectance stated.
# - VLP-32C: 200 m (https://github.com/ros-drivers/velodyne/issues/315, citing
#   velodynelidar.com/vlp-32c.html); no reflectance stated.
# - HDL-32E: 80-100 m (User Manual 63-9113, as transcribed in design.md 5b); unverified here, no
#   copy of the manual's specification page was found.
# - HDL-64E S2: "120 m for cars and foliage, 50 m for pavement" appears only in secondary sources
#   (KITTI / CARLA tutorials); the reflectances ~0.80 / ~0.10 often attached to it were not found in
#   any copy of the datasheet. Unverified.
# - For comparison, Hesai states ranges at a low reflectance: PandarXT-16 manual, Appendix I
#   "Range (in meters) with Reflectivity" 50@10 % / 80@10 % (instrument range 120 m), Pandar20A/B
#   200@20 % (manualshive.com copies of the Hesai user manuals).
# No source contradicts the assumption kept here -- the rated range holds for a bright (80 %)
# diffuse target, with sqrt(0.1 / 0.8) x 120 m = 42 m for a 10 % one, close to the HDL-64E's
# 50 m "pavement" -- but none confirms the 80 % either: it is an assumption, not a citation.
VELODYNE_RATED_REFLECTANCE = 0.8


def _velodyne_table(name, rng_max, accuracy_m):
    return schema.Datasheet(
        source=f"Velodyne {name} manual: rated range {rng_max:g} m, no reflectance stated (assumed 80 %, "
        "unverified: see VELODYNE_RATED_REFLECTANCE), accuracy +-{:g} cm".format(100 * accuracy_m),
        ambient_w_m2=(0.0,),
        reflectance=(VELODYNE_RATED_REFLECTANCE,),
        zone=("inner",),
        max_range_m=(float(rng_max),),
        accuracy_ambient_w_m2=(0.0,),
        accuracy_reflectance=(VELODYNE_RATED_REFLECTANCE,),
        accuracy_from_m=(1.0,),
        accuracy_to_m=(float(rng_max),),
        accuracy_abs_m=(float(accuracy_m),),
        accuracy_rel=(0.0,),
        distances_m=tuple(float(x) for x in np.round(np.linspace(rng_max / 40, 1.25 * rng_max, 50), 3)),
    )


def _velodyne(name, elevation, az_offset, v_offset, rng_max, step_deg, n_bins, desc, sources, fire_hz, acc_m):
    # pulse energy scaled so that the rated range holds at 80 % for each model's APD noise floor
    energy = VELODYNE_PULSE_ENERGY_J * (rng_max / 100.0) ** 2
    return schema.SensorPreset(
        name=name,
        description=desc,
        geometry=schema.Geometry(
            kind="rotating",
            zones_x=1,
            zones_y=len(elevation),
            fov_x_deg=360.0,
            fov_y_deg=max(elevation) - min(elevation),
            beam_divergence_deg=0.18,
            receiver_fov_deg=0.4,  # assumed: detector / focal length, with margin for TX-RX parallax
            elevation_deg=elevation,
            azimuth_offset_deg=az_offset,
            vertical_offset_m=v_offset,
            azimuth_step_deg=step_deg,
            subpixels=4,
        ),
        # 2 ns waveform samples: sub-sample fitting gives cm accuracy; window covers the rated range
        timing=schema.Timing(
            n_bins=n_bins,
            bin_width_s=2.0e-9,
            pulse_fwhm_s=5.0e-9,
            spad_jitter_fwhm_s=0.5e-9,  # APD + TIA rise-time jitter
            repetition_rate_hz=fire_hz,
            cycles_per_frame=1,
            dead_time_s=0.0,
            frame_rate_hz=10.0,
        ),
        budget=schema.PhotonBudget(
            wavelength_m=903e-9,
            pulse_energy_j=energy,  # fitted (effective: atmosphere and optics losses folded in)
            aperture_diameter_m=2.5e-2,
            optics_efficiency=0.6,
            pde=0.8,  # silicon APD quantum efficiency at 903 nm
            dark_count_rate_hz=1.0e7,  # APD dark current, electrons/s (a few pA / q before gain)
            spads_per_zone=1,
            filter_bandwidth_m=30e-9,
        ),
        # Linear-mode silicon APD at gain M ~ 30: F = k M + (1 - k)(2 - 1/M) ~ 2.5 for k ~ 0.02; a
        # TIA of ~5 pA/sqrt(Hz) over ~250 MHz adds ~1000 electrons rms per 2 ns sample, ~30
        # photoelectrons referred to the input (assumed). Full sun on a white target (~400
        # photoelectrons per sample) then raises the noise ~1.7x: range drops by a quarter.
        detector=schema.Detector(kind="apd", excess_noise_factor=2.5, amplifier_noise_pe=30.0),
        estimation=schema.Estimation(
            max_targets=1,  # Velodyne's default return mode "Strongest"; 2 = dual return
            detection_k=5.0,  # the analog threshold, in noise standard deviations of the window
            min_signal_counts=0.0,
            counting="poisson",
            coates=False,
            merge_width_ratio=1.3,
        ),
        # assumed mount: 10 cm above the RGB camera, beams' azimuth 0 along the camera's optical axis
        extrinsics=schema.Extrinsics(rgb_from_sensor=schema.rigid(0.0, -0.10, 0.0, _CAMERA_FROM_VELODYNE)),
        datasheet=_velodyne_table(name, rng_max, acc_m),
        range_max_m=rng_max,
        range_min_m=0.5,
        sources=sources
        + (
            "Velodyne manuals: calibrated reflectivity byte 0-100 for diffuse reflectors (0-100 %), "
            "101-255 for retroreflectors; distance 0 = no return",
            "assumed: pulse energy (fitted), pulse width, aperture, APD noise, receiver field of view",
        ),
    )


VELODYNE_PULSE_ENERGY_J = 2.0e-8
"""Effective pulse energy that puts the VLP-16's 90 %-detection range of an 80 % target at 100 m
with the APD noise above (fitted; scaled by (rated range / 100 m)^2 for the other models)."""


def velodyne_preset(name: str) -> schema.SensorPreset:
    """The preset ``name`` from ``data/<name>.toml`` (every key checked; errors name the file and key)."""
    with read_table(name) as t:
        spec = dict(
            elevation=t.numbers("elevation_deg"),
            az_offset=t.numbers("azimuth_offset_deg"),
            v_offset=t.numbers("vertical_offset_m"),
            rng_max=t.number("rated_range_m"),
            step_deg=t.number("azimuth_step_deg"),
            n_bins=t.integer("n_bins"),
            desc=t.text("description"),
            sources=t.texts("sources"),
            fire_hz=t.number("firing_rate_hz"),
            acc_m=t.number("accuracy_m"),
        )
        if not spec["elevation"]:
            raise t.error("elevation_deg", "needs one elevation per laser", [])
    return _velodyne(name, **spec)
