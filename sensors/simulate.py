"""``dtof simulate``: physically based dToF measurements for every frame of a dataset.

Per frame: load ``scene/scene.xml`` and ``camera.json``; render the preset's returns with the
Mitsuba adapter (``transient`` or ``ray`` mode); turn them into photon-count histograms with the
SPAD model (signal from the photon budget, ambient from the in-band NIR irradiance times the
reflectance each footprint sees, dark counts, Poisson or pile-up counting); estimate up to K
targets per zone; project the targets into the RGB camera (real extrinsics, z-buffer) and write
``<frame>/dtof/<preset>.npz`` atomically. Finished outputs are skipped, so a killed run resumes.
The npz layout is documented in docs/sensors.md ("Simulated sensor files").
"""

from __future__ import annotations

import json
import os
import sys
import time
from collections.abc import Sequence
from dataclasses import asdict, dataclass, field
from pathlib import Path

import numpy as np

from frameio import claim, load_frame, save_npz, select_frames, sensor_lock_path, sensor_path
from frameio.atomic import remove_stale_temps
from frameio.errors import ConfigError
from frameio.lens import as_coeffs
from frameio.measurement import FORMAT_VERSION

from . import estimate, spad
from .chunks import map_blocks
from .mitsuba.settings import RenderSettings
from .preset import SensorPreset, resolve_preset
from .project import SparseDepth, points_from_ranges, project_to_camera


@dataclass(frozen=True)
class SimulationOptions:
    """Everything besides the preset that decides a simulated measurement."""

    render: RenderSettings = field(default_factory=RenderSettings)
    """How Mitsuba renders the returns (mode, sub-pixels, spp, depth, baseline...)."""
    ambient_irradiance_w_m2: float | None = None
    """None: ambient light is rendered from the scene's own NIR emitters (the studio exports sun,
    sky and lamps in W m^-2 nm^-1 / W m^-2 sr^-1 nm^-1 / W sr^-1 nm^-1) and integrated over the
    receiver's filter band (budget.filter_bandwidth_m), sun and sky with the ASTM G173 solar
    spectrum, lamps with an incandescent one (sensors/illuminants.py). A number: a uniform
    in-band irradiance on
    the scene instead, W/m^2 (>= 0), times the reflectance each footprint sees (indoor at 940 nm
    through 20 nm: ~0.01-0.1; overcast daylight ~1; direct sun ~5-10)."""
    seed: int = 0
    """Dataset seed of the photon counting; frame i uses SeedSequence([seed, i]) (>= 0)."""
    variant: str | None = None
    """Mitsuba variant ('llvm_ad_mono' default, 'cuda_ad_mono' on a GPU, None/'auto' = best)."""

    def __post_init__(self):
        e = self.ambient_irradiance_w_m2
        if e is not None and not (np.isfinite(e) and e >= 0):
            raise ConfigError(
                f"SimulationOptions.ambient_irradiance_w_m2 must be >= 0, got {self.ambient_irradiance_w_m2}"
            )
        if self.seed < 0:
            raise ConfigError(f"SimulationOptions.seed must be >= 0, got {self.seed}")


@dataclass(frozen=True)
class Measurement:
    """The SPAD model's output for one frame (numpy only)."""

    signal: np.ndarray
    """(rows, cols, n_bins) expected signal detections per bin per laser cycle."""
    flux: np.ndarray
    """(rows, cols, n_bins) expected detections per bin per cycle (signal + ambient + dark)."""
    histogram: spad.Histogram
    """Photon counts over the frame's cycles, (rows, cols, n_bins)."""
    targets: estimate.Targets
    """Up to K targets per zone."""
    ambient_rate_hz: np.ndarray
    """(rows, cols) detected ambient photon rate that was simulated (ground truth), Hz."""
    directions: np.ndarray
    """(rows, cols, 3) unit centre direction of each footprint, sensor frame."""
    laser_directions: np.ndarray | None
    """(rows, cols, 3) unit direction of each dot from the laser (dot sensors), else None."""
    preset: SensorPreset
    """The preset used (with the rig's baseline as extrinsics.emitter_offset_m)."""


def effective_preset(preset: SensorPreset, baseline_m) -> SensorPreset:
    """The preset with its emitter offset replaced by an explicit baseline (the estimator inverts
    the two-leg optical path with it)."""
    if baseline_m is None:
        return preset
    return preset.replace_fields({"extrinsics.emitter_offset_m": [float(x) for x in baseline_m]})


def emitted_energy_j(preset: SensorPreset, pattern) -> float:
    """Energy (J) the rendered laser must emit per pulse so that the preset's calibrated pulse
    reaches the scene: the renderer's laser emits 1 J spread uniformly (per sr) over all the cells
    of ``pattern`` (a :class:`~sensors.mitsuba.geometry.LaserPattern`).

    Dots and beams: ``pulse_energy_j`` is per dot / beam, so cells x pulse_energy_j. Flash:
    ``pulse_energy_j`` is the energy inside the zone grid (what the calibrated analytic path,
    :func:`sensors.spad.photons_per_unit_transient`, spreads over ``illuminated_solid_angle_sr``);
    the rendered flash also lights a margin beyond the grid (``flash_margin``, so edge zones stay
    lit across the emitter baseline), so it emits pulse_energy_j * Omega_flash / Omega_grid and
    the grid gets exactly pulse_energy_j. Without that factor a 1.1x margin returns 0.85x the
    calibrated signal in every zone."""
    b, g = preset.budget, preset.geometry
    if g.kind != "flash":
        return b.pulse_energy_j * pattern.cell_count
    cells = np.arange(pattern.cell_count)
    rows, cols = np.divmod(cells, pattern.cols)
    flash_sr = float(np.sum(pattern.cell_solid_angle_sr(rows, cols)))
    return b.pulse_energy_j * flash_sr / g.illuminated_solid_angle_sr()


def measure_signal(returns, preset: SensorPreset) -> np.ndarray:
    """Expected signal detections per bin per laser cycle, (rows, cols, n_bins), from rendered
    returns (m^-2 per J emitted) and the preset's photon budget."""
    b = preset.budget
    emitted_j = emitted_energy_j(preset, returns.rig.pattern)
    kappa = emitted_j * b.aperture_area_m2 * b.optics_efficiency * b.pde / b.photon_energy_j
    # the rendered flash is uniform per sr; a flat-field flash is brighter towards the corners
    kappa = kappa * np.asarray(spad.flash_profile(preset), dtype=float)
    # the rendered receiver is a pinhole (cos^4 relative illumination); the preset's may be flatter
    kappa = kappa * np.asarray(spad.receiver_gain(preset), dtype=float)
    if returns.ray_energy is None:
        return spad.signal_photons(
            returns.transient, preset, returns.bins.start_opl_m, returns.bins.width_opl_m, kappa=kappa
        )
    # ray mode: every sub-ray's exact arrival time through the IRF (chunks bound the memory of the
    # (zones, sub-rays, bins) intermediate)
    rows, cols = returns.rig.footprints.grid_shape
    opl, energy = returns.ray_opl_m, returns.ray_energy
    n, s = energy.shape
    out = np.zeros((n, preset.timing.n_bins))
    chunk = max(1, int(4_000_000 // max(s * preset.timing.n_bins, 1)))

    def block(i: int) -> None:  # each block fills its own rows of out
        sl = slice(i, min(n, i + chunk))
        # signal_from_returns averages over sub-rays; our energies are already integrals
        k = kappa if kappa.ndim == 0 else kappa.reshape(-1)[sl]
        out[sl] = spad.signal_from_returns(opl[sl], energy[sl] * s, preset, kappa=k)

    map_blocks(block, range(0, n, chunk))
    return out.reshape(rows, cols, -1)


def ambient_rate(returns, preset: SensorPreset, ambient_irradiance_w_m2: float | None) -> np.ndarray:
    """(rows, cols) detected ambient photon rate, Hz (see SimulationOptions.ambient_irradiance_w_m2)."""
    if ambient_irradiance_w_m2 is None:
        if returns.ambient_radiance is None:
            return np.zeros(returns.rig.footprints.grid_shape)
        # rendered in band: each NIR emitter integrated over the filter with its own spectrum
        # (rig.load_ambient_scene)
        radiance = np.clip(returns.ambient_radiance, 0.0, None)  # W m^-2 sr^-1 in band
        return np.asarray(spad.ambient_rate_from_radiance_hz(preset, radiance), dtype=float)
    return np.asarray(spad.ambient_rate_hz(preset, ambient_irradiance_w_m2, returns.reflectance), dtype=float)


def _dot_directions(returns) -> np.ndarray | None:
    fp, pat = returns.rig.footprints, returns.rig.pattern
    if fp.kind != "dots" or pat.coords != "planar":
        return None
    rows, cols = fp.grid_shape
    x = pat.col_start + pat.col_step * np.arange(cols)
    gx, gy = np.meshgrid(x, np.asarray(pat.row_centres, float))
    d = np.stack([gx, gy, np.ones_like(gx)], axis=-1)
    return d / np.linalg.norm(d, axis=-1, keepdims=True)


def measure(
    returns, preset: SensorPreset, ambient_irradiance_w_m2: float | None, rng: np.random.Generator
) -> Measurement:
    """Rendered returns (``sensors.mitsuba.returns.SensorReturns``) -> histograms and targets.
    ``ambient_irradiance_w_m2``: None = the rendered scene ambient (``returns.ambient_radiance``),
    a number = uniform in-band irradiance times the footprint reflectance."""
    preset = effective_preset(preset, returns.settings.baseline_m)
    rows, cols = returns.rig.footprints.grid_shape
    signal = measure_signal(returns, preset)
    ambient = ambient_rate(returns, preset, ambient_irradiance_w_m2)
    ambient = np.broadcast_to(ambient, (rows, cols))
    hist, flux = spad.simulate(preset, rng, signal=signal, ambient_rate_hz=ambient)
    dirs = returns.rig.footprints.centre_directions().reshape(rows, cols, 3)
    targets = estimate.estimate_targets(hist, preset, directions=dirs)
    return Measurement(
        signal=signal,
        flux=flux,
        histogram=hist,
        targets=targets,
        ambient_rate_hz=ambient,
        directions=dirs,
        laser_directions=_dot_directions(returns),
        preset=preset,
    )


def target_points(m: Measurement, origins: np.ndarray | None = None) -> np.ndarray:
    """(rows, cols, K, 3) sensor-frame points of the targets (NaN where none).

    Flash zones and beams: the range along the footprint's centre ray from the receiver. Dots: the
    point lies on the projector's known dot ray, so it is placed along the laser's dot direction
    from the laser origin, at the distance that explains the two-leg optical path (the receiver
    only knows which cell the dot fell in, the projector knows where it sent it)."""
    K = m.targets.distance_m.shape[-1]
    valid = m.targets.valid
    if m.laser_directions is not None:
        e = np.asarray(m.preset.extrinsics.emitter_offset_m, dtype=float)  # laser in the receiver frame
        dl = np.broadcast_to(m.laser_directions[:, :, None, :], m.laser_directions.shape[:2] + (K, 3))
        opl = np.where(valid, m.targets.opl_m, 0.0)
        t = estimate.range_from_opl(opl, dl, -e) if np.any(e) else opl / 2.0
        return points_from_ranges(dl, np.where(valid, t, 0.0), np.broadcast_to(e, dl.shape))
    dirs = np.broadcast_to(m.directions[:, :, None, :], m.directions.shape[:2] + (K, 3))
    rng_m = np.where(valid, m.targets.distance_m, 0.0)
    o = None if origins is None else np.broadcast_to(origins[:, :, None, :], dirs.shape)
    return points_from_ranges(dirs, rng_m, o)


def sparse_depth(
    m: Measurement,
    camera_from_sensor: np.ndarray,
    K: np.ndarray,
    width: int,
    height: int,
    origins: np.ndarray | None = None,
    distortion=None,
) -> SparseDepth:
    """Every valid target projected into the RGB camera (with its lens ``distortion``), nearest wins."""
    pts = target_points(m, origins).reshape(-1, 3)
    conf = np.where(m.targets.valid, m.targets.confidence(), 0.0).reshape(-1)
    return project_to_camera(
        pts, camera_from_sensor, K, width, height, confidence=np.clip(conf, 0, 1), distortion=distortion
    )


def densify(
    points_cam: np.ndarray,
    confidence: np.ndarray,
    K: np.ndarray,
    src_size: tuple[int, int],
    dst_size: tuple[int, int],
) -> tuple[np.ndarray, np.ndarray]:
    """ARKit-style dense map: the dot points (camera frame) interpolated linearly over a dst_size
    (width, height) version of the RGB camera; confidence level 2/1/0 (ARConfidenceLevel) from the
    interpolated dot confidence, one level lower more than half a dot pitch from any dot."""
    from scipy.interpolate import LinearNDInterpolator
    from scipy.spatial import cKDTree

    w, h = dst_size
    sx, sy = w / src_size[0], h / src_size[1]
    Kd = np.array(
        [
            [K[0, 0] * sx, 0, (K[0, 2] + 0.5) * sx - 0.5],
            [0, K[1, 1] * sy, (K[1, 2] + 0.5) * sy - 0.5],
            [0, 0, 1],
        ]
    )
    ok = np.isfinite(points_cam).all(axis=1) & (points_cam[:, 2] > 0)
    depth = np.zeros((h, w), np.float32)
    level = np.zeros((h, w), np.uint8)
    if ok.sum() < 3:
        return depth, level
    p = points_cam[ok]
    uv = np.stack([Kd[0, 0] * p[:, 0] / p[:, 2] + Kd[0, 2], Kd[1, 1] * p[:, 1] / p[:, 2] + Kd[1, 2]], axis=1)
    gu, gv = np.meshgrid(np.arange(w, dtype=float), np.arange(h, dtype=float))
    q = np.stack([gu.ravel(), gv.ravel()], axis=1)
    try:
        z = LinearNDInterpolator(uv, p[:, 2])(q)
        c = LinearNDInterpolator(uv, confidence[ok])(q)
    except Exception:  # noqa: BLE001 - degenerate (collinear) dots: no dense map
        return depth, level
    inside = np.isfinite(z)
    dist, _ = cKDTree(uv).query(q)
    pitch = np.sqrt(w * h / max(len(uv), 1))
    lv = estimate.arkit_confidence_level(np.where(inside, c, 0.0)).astype(int)
    lv = np.where(dist > pitch / 2, np.maximum(lv - 1, 0), lv)
    depth.ravel()[inside] = z[inside]
    level.ravel()[inside] = lv[inside]
    return depth, level


def frame_record(
    returns, m: Measurement, K: np.ndarray, width: int, height: int, extra_meta: dict, distortion=None
) -> dict:
    """The npz arrays of one frame (docs/sensors.md); ``distortion``: the camera's k1, k2, p1, p2, k3."""
    rig = returns.rig
    t = m.targets
    g = m.preset.geometry
    rows, cols = rig.footprints.grid_shape
    origins = None if rig.footprints.origin is None else rig.footprints.origin.reshape(rows, cols, 3)
    sd = sparse_depth(m, rig.camera_from_sensor, K, width, height, origins, distortion)
    Kt = t.distance_m.shape[-1]
    out = {
        "depth": sd.depth,
        "confidence": sd.confidence,
        "target_distance_m": t.distance_m,
        "target_sigma_m": t.range_sigma_m,
        "target_signal_counts": t.signal_counts,
        "target_signal_per_spad_kcps": t.signal_per_spad_kcps,
        "target_status": t.status,
        "target_confidence": np.where(t.valid, t.confidence(), 0.0).astype(np.float32),
        "target_pixel_uv": sd.pixel.reshape(rows, cols, Kt, 2).astype(np.float32),
        "nb_target_detected": t.nb_target_detected,
        "ambient_per_spad_kcps": t.ambient_per_spad_kcps,
        "ambient_rate_hz": t.ambient_rate_hz,
        "zone_directions": m.directions.astype(np.float32),
        "ambient_simulated_hz": np.asarray(m.ambient_rate_hz, dtype=np.float32),
        "zone_hit_fraction": returns.hit_fraction.astype(np.float32),
        "zone_first_range_m": returns.first_range_m.astype(np.float32),
        "world_from_sensor": rig.world_from_sensor,
        "world_from_laser": rig.world_from_laser,
        "camera_from_sensor": rig.camera_from_sensor,
        "camera_K": np.asarray(K, dtype=np.float64),
        "camera_distortion": as_coeffs(distortion),
        "bin_width_s": np.float64(m.preset.timing.bin_width_s),
        "start_s": np.float64(m.preset.timing.start_s),
        "n_bins": np.int64(m.preset.timing.n_bins),
        "cycles": np.int64(m.histogram.cycles),
    }
    if g.kind in ("flash", "dots"):
        out["sensor_K"] = g.zone_intrinsics()
        out["histogram"] = np.asarray(m.histogram.counts).astype(np.uint32)
        out["histogram_pileup"] = np.asarray(m.histogram.pileup, dtype=bool)
    if g.kind == "rotating":
        valid = t.valid
        pts = target_points(m, origins)
        r_idx, c_idx, k_idx = np.nonzero(valid)
        az = np.degrees(np.arctan2(-m.directions[..., 1], m.directions[..., 0]))
        out["points_xyz_m"] = pts[r_idx, c_idx, k_idx].astype(np.float32)
        out["points_range_m"] = t.distance_m[r_idx, c_idx, k_idx]
        refl = calibrated_reflectivity(t.signal_counts, t.distance_m, m.preset, m.histogram.cycles)
        out["points_intensity"] = refl[r_idx, c_idx, k_idx]
        out["points_signal_counts"] = t.signal_counts[r_idx, c_idx, k_idx]
        out["points_ring"] = r_idx.astype(np.uint16)
        out["points_azimuth_deg"] = np.mod(az[r_idx, c_idx], 360.0).astype(np.float32)
        out["points_return"] = k_idx.astype(np.uint8)
    if g.kind == "dots" and g.dense_width > 0 and g.dense_height > 0:
        pts = target_points(m, origins)[:, :, 0].reshape(-1, 3)
        T = rig.camera_from_sensor
        pc = pts @ T[:3, :3].T + T[:3, 3]
        conf = out["target_confidence"][:, :, 0].reshape(-1)
        dd, dl = densify(pc, conf, K, (width, height), (g.dense_width, g.dense_height))
        out["dense_depth"] = dd
        out["dense_confidence"] = dl
    meta = {
        "format_version": FORMAT_VERSION,
        "preset": m.preset.to_dict(),
        "render": asdict(returns.settings),
        "grid_shape": [rows, cols],
        "transient_bin_width_s": returns.bins.width_s,
        "laser_radius_m": rig.laser_radius_m,
        **extra_meta,
    }
    out["meta_json"] = np.array(json.dumps(meta))
    return out


def calibrated_reflectivity(signal_counts, distance_m, preset: SensorPreset, cycles: int) -> np.ndarray:
    """Velodyne's per-point "calibrated reflectivity" byte, uint8: the return's signal divided by
    what a Lambertian target of reflectance 1 facing the beam at that range returns (pulse
    energy, aperture, efficiencies, 1 / (pi r^2)); 0-100 for diffuse reflectors (0-100 %),
    101-255 for brighter-than-Lambertian (retroreflective) returns, 255 = ideal retroreflector
    (VLP-16 manual, "Calibrated Reflectivity"). Like the sensor's own, it does not correct for the
    incidence angle. 0 where there is no return."""
    r = np.asarray(distance_m, dtype=float)
    k = float(np.asarray(spad.photons_per_unit_transient(preset), dtype=float).ravel()[0])
    with np.errstate(divide="ignore", invalid="ignore"):
        rho = np.where(r > 0, np.asarray(signal_counts, float) * np.pi * r * r / (k * cycles), 0.0)
    diffuse = np.round(100.0 * np.clip(rho, 0.0, 1.0))
    retro = 101.0 + np.round(154.0 * (1.0 - 1.0 / np.maximum(rho, 1.0)))
    return np.where(rho > 1.0, retro, diffuse).astype(np.uint8)


def _check_frame_inputs(frame_dir: Path) -> None:
    """Raise the FrameError ``simulate_frame`` would, naming the file, without writing anything:
    the frame's camera.json (and its bounds) and its Mitsuba export."""
    from .mitsuba import rig as rig_mod

    load_frame(frame_dir, fields=(), allow_distortion=True)
    rig_mod.frame_scene_path(frame_dir)


def simulate_frame(
    frame_dir: str | Path,
    preset: SensorPreset | str,
    options: SimulationOptions = SimulationOptions(),
    frame_index: int | None = None,
    overwrite: bool = False,
    scenes: dict | None = None,
) -> Path:
    """Simulate one frame folder; returns the npz path (skipped when it exists unless overwrite).

    ``scenes``: the frame's loaded Mitsuba scenes, shared by the sensors simulated on it (a dict
    this fills: ``(wavelength_m, filter_bandwidth_m, ambient)`` -> ``(shapes, ambient scene)``, the
    ambient scene being scaled to the receiver's band; it holds the latest load only, since a load
    refills the BSDF slots the previous one used); pass one dict per frame, never across frames."""
    from .mitsuba import backend

    preset = resolve_preset(preset)
    frame_dir = Path(frame_dir)
    out = sensor_path(frame_dir, preset.name)
    if out.exists() and not overwrite:
        return out
    variant = backend.use_variant(options.variant)
    from .mitsuba import rig as rig_mod
    from .mitsuba.returns import render_returns

    scene_xml = rig_mod.frame_scene_path(frame_dir)
    frame = load_frame(frame_dir, fields=(), allow_distortion=True)  # projection applies it
    if frame_index is None:
        try:
            frame_index = int(frame_dir.name)
        except ValueError:
            frame_index = 0
    rng = np.random.default_rng(np.random.SeedSequence([options.seed, frame_index]))
    t0 = time.perf_counter()
    b = preset.budget
    key = (b.wavelength_m, b.filter_bandwidth_m, options.ambient_irradiance_w_m2 is None)
    if scenes is not None and key in scenes:
        shapes, amb_scene = scenes[key]
    else:
        if scenes is not None:
            scenes.clear()  # a new load refills the shared BSDF slots of the last (rig.load_frame_scene)
        shapes, amb_scene = rig_mod.load_frame_scene(scene_xml, *key[:2], ambient=key[2])
        if scenes is not None:
            scenes[key] = (shapes, amb_scene)
    returns = render_returns(shapes, preset, frame.world_from_camera, options.render, ambient_scene=amb_scene)
    t_render = time.perf_counter() - t0
    m = measure(returns, preset, options.ambient_irradiance_w_m2, rng)
    meta = {
        "frame": str(frame_dir),
        "frame_index": frame_index,
        "variant": variant,
        "ambient_irradiance_w_m2": options.ambient_irradiance_w_m2,
        "ambient_source": "uniform"
        if options.ambient_irradiance_w_m2 is not None
        else ("scene emitters" if amb_scene is not None else "none (the scene has no emitters)"),
        "seed": options.seed,
        "render_seconds": round(t_render, 3),
        "versions": backend.versions(),
    }
    record = frame_record(returns, m, frame.K, frame.width, frame.height, meta, frame.distortion)
    out.parent.mkdir(parents=True, exist_ok=True)
    return save_npz(out, **record)


def simulate_dataset(
    dataset_dir: str | Path,
    preset: SensorPreset | str | Sequence[SensorPreset | str],
    options: SimulationOptions = SimulationOptions(),
    frames=None,
    overwrite: bool = False,
    progress: bool = True,
    stop=None,
) -> list[Path]:
    """Simulate every finished frame of a dataset (or the frame indices ``frames``: a list, or a
    ``frameio.selection.FrameSelection`` whose open range ``START:`` means the frames on disk) for
    one sensor ``preset`` or several, resumably; returns the files written (frame by frame, in
    the order of the presets).

    With several presets each frame's scene is loaded once for all of them (once per receiver
    band: the ambient light is scaled to it) and the frame is done for every sensor before the
    next; the sensors must have different names (their files are ``dtof/<name>.npz``).

    Several processes may simulate one dataset at once: each frame is claimed per sensor with the
    lock file ``<frame>/dtof/.<preset>.lock`` (:mod:`frameio.locks`) and a frame another live
    process holds is left to it (and reported). An interrupt (``KeyboardInterrupt``) discards the
    frame in flight: its npz is written atomically, so it is either complete or absent, and a
    rerun resumes. ``stop()``, asked before each frame and sensor, returning a signal number ends
    the run there with a ``KeyboardInterrupt`` carrying it (``signum``): the work done so far is
    kept.
    """
    from tqdm import tqdm

    given = [preset] if isinstance(preset, (str, os.PathLike, SensorPreset)) else list(preset)
    if not given:
        raise ConfigError("simulate: no sensor preset given")
    presets = [resolve_preset(p) for p in given]
    names = [p.name for p in presets]
    twice = sorted({n for n in names if names.count(n) > 1})
    if twice:
        raise ConfigError(f"simulate: sensor {', '.join(twice)} given twice (each writes dtof/<name>.npz)")
    folders = select_frames(dataset_dir, frames)
    written = []

    def missing(f: Path) -> list[SensorPreset]:
        return [p for p in presets if overwrite or not sensor_path(f, p.name).exists()]

    todo = [f for f in folders if missing(f)]
    busy = []
    for f in tqdm(todo, desc=f"simulate {', '.join(names)}", unit="frame", disable=not progress):
        # a frame that cannot be simulated (no camera.json, a bad one, no scene export) is refused
        # before the lock makes its dtof/ folder: a failed run leaves the frame as it was
        _check_frame_inputs(f)
        scenes: dict = {}  # this frame's scene, loaded once for its sensors
        for p in missing(f):
            signum = stop() if stop is not None else None
            if signum is not None:
                exc = KeyboardInterrupt()
                exc.signum = signum
                raise exc
            with claim(sensor_lock_path(f, p.name)) as c:
                if not c.held:
                    busy.append(f"{f.name} {p.name} ({c.owner.describe()})")
                    continue
                if not overwrite and sensor_path(f, p.name).exists():
                    continue  # finished by another process since the listing
                remove_stale_temps(sensor_path(f, p.name).parent, p.name)  # of a killed run
                written.append(
                    simulate_frame(f, p, options, frame_index=int(f.name), overwrite=overwrite, scenes=scenes)
                )
    if busy:
        shown = ", ".join(busy[:5]) + (f" and {len(busy) - 5} more" if len(busy) > 5 else "")
        print(
            f"simulate {', '.join(names)}: left frame(s) {shown} to the processes simulating them",
            file=sys.stderr,
        )
    return written
