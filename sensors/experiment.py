"""Sensor-model studies on small analytic Mitsuba scenes (``dtof experiment``).

* :func:`ranging_sweep` -- a Lambertian plane facing the sensor at distance d, reflectance rho,
  under in-band ambient irradiance E: range error, range sigma and detection rate vs distance
  (the shape of a datasheet's ranging-performance curves). The plane is rendered once per
  distance with rho = 1 and max_depth = 2 (a single plane has no interreflection, so its
  transient is exactly linear in rho), then counted ``trials`` times per (rho, E).
* :func:`angle_sweep` -- the plane tilted about the zone's centre ray, at the farthest distance
  where the darkest reflectance is still detected at normal incidence: rendered return vs a
  Lambertian quadrature, detection rate and range sigma vs incidence.
* :func:`pileup_sweep` -- the same plane at one distance with the pulse energy scaled so that
  the peak bin's detection probability per SPAD per cycle spans the low-flux to the saturated
  regime (SPAD selection off): raw first-photon histograms, their Coates-corrected flux and the
  true flux, per SPAD per cycle; raw vs corrected range.
* :func:`two_target_sweep` -- a zone half on a near plane and half on a far one, separations from
  below to above the pulse width: number of targets and status (two targets vs one merged).
* :func:`corner_study` -- a concave corner: the zone histogram with and without interreflection.
* ``datasheet`` -- the vendor's own test (:mod:`sensors.datasheet`): a full-FoV plane at the
  datasheet's reflectances and ambient levels, detection rate / error / spread per zone class vs
  distance, written as ``<preset>_datasheet.npz`` with a plot of the published points.

Everything runs through the same adapter and SPAD/estimation code as ``dtof simulate``.
"""

from __future__ import annotations

import math
from dataclasses import replace
from pathlib import Path

import numpy as np

from frameio import ensure_dir, save_npz
from frameio.errors import ConfigError
from frameio.units import C_M_S

from . import estimate, spad
from .mitsuba.settings import RenderSettings
from .preset import SensorPreset, resolve_preset


def _save_figure(fig, path) -> Path:
    """Lay out, write (atomically, creating the folder) and close a figure; returns the path."""
    from viz.figures import save_figure

    fig.tight_layout()
    return save_figure(fig, path, dpi=110)


def plane(distance_m: float, *args, **kwargs) -> dict:
    """A diffuse square facing the sensor ``distance_m`` metres away: :func:`sensors.mitsuba.shapes.plane`
    (same arguments), whose module imports Mitsuba, which this one loads only when it renders."""
    from .mitsuba import shapes

    return shapes.plane(distance_m, *args, **kwargs)


def _returns(shapes, preset, settings):
    """Render with the receiver at the world origin looking along +z (the analytic scenes are
    laid out in the receiver's frame): world_from_camera = inverse(rgb_from_sensor)."""
    from .mitsuba.returns import render_returns

    return render_returns(shapes, preset, np.linalg.inv(preset.extrinsics.matrix()), settings)


def _count_and_estimate(
    preset: SensorPreset,
    signal: np.ndarray,
    ambient_hz: np.ndarray,
    trials: int,
    rng: np.random.Generator,
    coates: bool | None = None,
    mode: str | None = None,
):
    """Repeat counting+estimation ``trials`` times: signal (Z, n_bins) -> Targets (trials, Z, K)."""
    sig = np.broadcast_to(signal, (trials,) + signal.shape)
    amb = np.broadcast_to(ambient_hz, (trials,) + ambient_hz.shape)
    hist, _flux = spad.simulate(preset, rng, signal=sig, ambient_rate_hz=amb, mode=mode)
    return estimate.estimate_targets(hist, preset, coates=coates, directions=None), hist


def _signal(returns, preset, scale=1.0):
    from .simulate import measure_signal

    return measure_signal(returns, preset) * scale


def _central_zones(preset: SensorPreset) -> list[tuple[int, int]]:
    g = preset.geometry
    r0, c0 = (g.zones_y - 1) // 2, (g.zones_x - 1) // 2
    return sorted({(r0, c0), (r0, g.zones_x // 2), (g.zones_y // 2, c0), (g.zones_y // 2, g.zones_x // 2)})


def ranging_sweep(
    preset: SensorPreset | str,
    distances_m,
    reflectances=(0.02, 0.1, 0.5, 0.9),
    ambients_w_m2=(0.0, 5.0),
    trials: int = 50,
    rng: np.random.Generator | None = None,
    settings: RenderSettings | None = None,
) -> dict:
    """Range error / sigma / detection rate of the central zones vs distance (module docstring).

    Returns a dict of arrays indexed [ambient, reflectance, distance]: ``error_m`` (mean estimate
    minus true range over detections), ``sigma_m`` (std of the estimates), ``predicted_sigma_m``
    (mean reported range_sigma_m), ``detection_rate`` (valid status 5/9 with error < 10 cm),
    plus the axes."""
    preset = resolve_preset(preset)
    rng = np.random.default_rng(0) if rng is None else rng
    settings = settings or RenderSettings(mode="transient", subpixels=8, spp=4, max_depth=2)
    if trials < 2:
        raise ConfigError(f"trials must be >= 2, got {trials}")
    d = np.asarray(distances_m, float)
    rho = np.asarray(reflectances, float)
    amb = np.asarray(ambients_w_m2, float)
    shape = (len(amb), len(rho), len(d))
    out = {k: np.full(shape, np.nan) for k in ("error_m", "sigma_m", "predicted_sigma_m", "detection_rate")}
    zones = _central_zones(preset)
    for j, dist in enumerate(d):
        ret = _returns([plane(dist, 1.0)], preset, settings)
        dirs = ret.rig.footprints.centre_directions().reshape(ret.rig.footprints.grid_shape + (3,))
        sig1 = _signal(ret, preset)
        zi = tuple(np.array(zones).T)
        true_r = dist / dirs[zi][:, 2]  # range along the zone centre ray to the plane z = d
        for a, e_amb in enumerate(amb):
            for i, r in enumerate(rho):
                grid = preset.geometry.zones_y, preset.geometry.zones_x
                ambient = np.broadcast_to(
                    np.asarray(spad.ambient_rate_hz(preset, e_amb, np.full(grid, r)), float), grid
                )[zi]
                t, _ = _count_and_estimate(preset, sig1[zi] * r, ambient, trials, rng)
                est = t.distance_m[..., 0]
                err = est - true_r[None, :]
                ok = t.valid[..., 0] & (np.abs(err) < 0.1)
                out["detection_rate"][a, i, j] = ok.mean()
                if ok.sum() >= 2:
                    out["error_m"][a, i, j] = err[ok].mean()
                    # per-zone spread, pooled (zones differ slightly in true range); a zone with no
                    # detection has no mean (np.nanmean warned "Mean of empty slice" there) and
                    # contributes no deviation
                    n_zone = ok.sum(axis=0, keepdims=True)
                    zone_mean = np.where(ok, err, 0.0).sum(axis=0, keepdims=True) / np.maximum(n_zone, 1)
                    dev = (err - zone_mean)[ok]
                    out["sigma_m"][a, i, j] = np.sqrt(np.mean(dev**2))
                    out["predicted_sigma_m"][a, i, j] = t.range_sigma_m[..., 0][ok].mean()
    out.update(distances_m=d, reflectances=rho, ambients_w_m2=amb, trials=trials, preset=preset.name)
    return out


def plot_ranging(result: dict, path: str | Path) -> Path:
    """Three panels vs distance: range error, range sigma (measured; reported dashed), detection rate."""
    from viz.figures import pyplot

    plt = pyplot()

    d, rho, amb = result["distances_m"], result["reflectances"], result["ambients_w_m2"]
    fig, ax = plt.subplots(1, 3, figsize=(15, 4.2))
    colors = plt.cm.viridis(np.linspace(0, 0.9, len(rho)))
    styles = ["-", "--", ":", "-."]
    for a, e in enumerate(amb):
        for i, r in enumerate(rho):
            lab = f"rho={r:g}, E_amb={e:g} W/m2"
            kw = dict(color=colors[i], ls=styles[a % 4], marker="o", ms=3)
            ax[0].plot(d, 100 * result["error_m"][a, i], label=lab, **kw)
            ax[1].semilogy(d, 100 * result["sigma_m"][a, i], **kw)
            ax[2].plot(d, result["detection_rate"][a, i], **kw)
    ax[0].set(xlabel="distance (m)", ylabel="mean range error (cm)", title="range error")
    ax[1].set(xlabel="distance (m)", ylabel="range sigma (cm)", title="range sigma (std over trials)")
    ax[2].set(xlabel="distance (m)", ylabel="detection rate", title="detection rate", ylim=(-0.02, 1.02))
    for x in ax:
        x.grid(alpha=0.3)
    ax[0].legend(fontsize=7, ncol=1)
    fig.suptitle(
        f"{result['preset']}: ranging performance, plane target, {result['trials']} frames per point "
        "(Mitsuba transient + SPAD model)"
    )
    return _save_figure(fig, path)


def pileup_sweep(
    preset: SensorPreset | str,
    distance_m: float = 1.0,
    peak_probabilities=(0.01, 0.1, 0.3, 0.6, 0.9),
    trials: int = 20,
    rng: np.random.Generator | None = None,
    settings: RenderSettings | None = None,
) -> dict:
    """Raw vs Coates-corrected first-photon histograms of one zone for pile-up levels given as the
    probability that a SPAD detects a photon in the peak bin in one cycle (pulse energy scaled to
    reach it).

    Dynamic SPAD selection is switched off for this study: it caps the zone's total rate (the
    model attenuates the flux), so the requested peak probabilities would not be reached (with it
    the VL53L5CX's 3 Mcps cap held the peak bin at p = 0.08 in 4x4 and 0.28 in 8x8 for any
    requested p above those). The
    histograms are per SPAD and per cycle (``unit``): ``raw_hist`` the detections (a probability,
    at most 1), ``true_flux`` the expected photons the SPAD model counted (signal + background,
    after the unit's range walk and crosstalk; the detections there would be without pile-up),
    ``corrected_flux`` Coates' estimate of that flux from the raw counts (nan past the bin where
    every SPAD-cycle has fired: at p = 0.9 none is armed at the peak, and Coates recovers only the
    leading edge, which is what its range estimate uses)."""
    preset = resolve_preset(preset)
    preset = replace(preset, detector=replace(preset.detector, dss_target_rate_mcps=0.0))
    rng = np.random.default_rng(0) if rng is None else rng
    settings = settings or RenderSettings(mode="transient", subpixels=8, spp=4, max_depth=2)
    ret = _returns([plane(distance_m, 0.5)], preset, settings)
    zone = _central_zones(preset)[0]
    dirs = ret.rig.footprints.centre_directions().reshape(ret.rig.footprints.grid_shape + (3,))
    true_r = distance_m / dirs[zone][2]
    base = _signal(ret, preset)[zone]
    spads_n = preset.budget.spads_per_zone
    out = {
        "raw_hist": [],
        "corrected_flux": [],
        "true_flux": [],
        "raw_error_m": [],
        "corrected_error_m": [],
        "peak_probability": [],
        "detections_per_cycle": [],
    }
    for p in peak_probabilities:
        # zone flux in the peak bin giving detection probability p per SPAD per cycle:
        # 1 - exp(-f / n) = p
        sig = base * (-spads_n * math.log1p(-p) / base.max())
        sigs = np.broadcast_to(sig, (trials, 1) + sig.shape)
        hist, flux = spad.simulate(
            preset, rng, signal=sigs, ambient_rate_hz=np.zeros((trials, 1)), mode="pileup"
        )
        t_raw = estimate.estimate_targets(hist, preset, coates=False, directions=None)
        t_cor = estimate.estimate_targets(hist, preset, coates=True, directions=None)
        counts = hist.counts[:, 0].astype(float)
        trials_per_cycle = hist.cycles * hist.spads
        armed = hist.armed_trials(hist.counts[:, 0])
        cor = spad.coates_from_armed(hist.counts[:, 0], armed, hist.spads)
        out["raw_hist"].append(counts.mean(0) / trials_per_cycle)
        # past the bin where every trial has fired (first-photon, high flux) nothing is measured
        out["corrected_flux"].append(np.where(armed.min(0) >= 1, cor.mean(0) / hist.spads, np.nan))
        out["true_flux"].append(flux[0, 0] / hist.spads)
        for key, t in (("raw_error_m", t_raw), ("corrected_error_m", t_cor)):
            ok = t.valid[:, 0, 0]
            out[key].append(float(np.mean(t.distance_m[:, 0, 0][ok] - true_r)) if ok.any() else np.nan)
        out["peak_probability"].append(p)
        out["detections_per_cycle"].append(float(counts.sum(-1).mean() / trials_per_cycle))
    res = {k: np.asarray(v) for k, v in out.items()}
    res.update(
        bin_centres_s=preset.timing.start_s
        + (np.arange(preset.timing.n_bins) + 0.5) * preset.timing.bin_width_s,
        distance_m=distance_m,
        true_range_m=true_r,
        spads_per_zone=spads_n,
        unit="per SPAD per bin per cycle",
        preset=preset.name,
    )
    return res


def plot_pileup(result: dict, path: str | Path) -> Path:
    from viz.figures import pyplot

    plt = pyplot()

    t_ns = result["bin_centres_s"] * 1e9
    peak_t = 2 * result["true_range_m"] / C_M_S * 1e9
    sel = np.abs(t_ns - peak_t) < 6
    n = len(result["peak_probability"])
    fig, ax = plt.subplots(1, n + 1, figsize=(3.2 * (n + 1), 3.8))
    for i in range(n):
        a = ax[i]
        a.plot(t_ns[sel], result["true_flux"][i][sel], "k-", lw=2, label="true flux (photons)")
        a.plot(t_ns[sel], result["raw_hist"][i][sel], "r.-", label="raw detections")
        a.plot(t_ns[sel], result["corrected_flux"][i][sel], "b--", label="Coates estimate of the flux")
        a.axvline(peak_t, color="gray", lw=0.8, label="true range")
        a.set(title=f"peak-bin detection p = {result['peak_probability'][i]:g}", xlabel="time (ns)")
        a.grid(alpha=0.3)
        if i == 0:
            a.set_ylabel(f"photons or detections\n{result['unit']}")
            a.legend(fontsize=7)
    a = ax[n]
    p = result["peak_probability"]
    a.plot(p, 100 * result["raw_error_m"], "r.-", label="raw")
    a.plot(p, 100 * result["corrected_error_m"], "b.-", label="Coates")
    a.axhline(0, color="k", lw=0.8)
    a.set(xlabel="peak-bin detection probability", ylabel="mean range error (cm)")
    a.set_title("range bias (with this unit's\nrange walk and offset)", fontsize=10)
    a.grid(alpha=0.3)
    a.legend(fontsize=8)
    fig.suptitle(
        f"{result['preset']}: pile-up, plane at {result['distance_m']:g} m, one zone of "
        f"{int(result['spads_per_zone'])} SPADs (dynamic SPAD selection off)"
    )
    return _save_figure(fig, path)


def two_target_sweep(
    preset: SensorPreset | str,
    near_m: float = 0.5,
    separations_m=(0.1, 0.2, 0.3, 0.45, 0.6, 0.8, 1.0),
    trials: int = 20,
    rng: np.random.Generator | None = None,
    settings: RenderSettings | None = None,
    near_reflectance: float = 0.5,
    far_reflectance: float = 0.9,
    ambient_w_m2: float = 0.0,
) -> dict:
    """One zone half on a near plane (x < 0 of the zone) and half on a far plane behind it.

    The defaults (a grey object at 0.5 m half covering the zone in front of a white wall, no
    ambient) keep the far surface detectable on its own at every separation, so that what the
    sweep shows is the pulse width: one merged target (status 9) below about twice the IRF FWHM,
    two targets above. With the earlier near plane at 1 m, both at 50 % and 0.5 W/m^2 ambient, the
    far half-zone return at 1.8 m was below the detection threshold of the VL53L5CX 8x8 (two
    targets in 0 of 20 frames at every separation)."""
    preset = resolve_preset(preset)
    rng = np.random.default_rng(0) if rng is None else rng
    settings = settings or RenderSettings(mode="transient", subpixels=16, spp=2, max_depth=2)
    zone = _central_zones(preset)[0]
    out = {"mean_targets": [], "merged_rate": [], "two_rate": [], "hist": []}
    for s in separations_m:
        # the near plane's edge on the zone's centre ray, so it covers half the zone
        fp_dirs = preset.geometry.zone_directions()
        u = fp_dirs[zone]
        x_edge = near_m * u[0] / u[2]
        shapes = [
            plane(near_m, near_reflectance, size_m=8.0, offset_x_m=x_edge - 4.0),
            plane(near_m + s, far_reflectance),
        ]
        ret = _returns(shapes, preset, settings)
        sig = _signal(ret, preset)[zone]
        grid = preset.geometry.zones_y, preset.geometry.zones_x
        amb = np.broadcast_to(
            np.asarray(
                spad.ambient_rate_hz(
                    preset, ambient_w_m2, np.full(grid, 0.5 * (near_reflectance + far_reflectance))
                ),
                float,
            ),
            grid,
        )[zone].reshape(1)
        t, hist = _count_and_estimate(preset, sig[None, :], amb, trials, rng)
        nb = t.nb_target_detected[:, 0]
        out["mean_targets"].append(nb.mean())
        out["two_rate"].append(np.mean(nb >= 2))
        out["merged_rate"].append(np.mean(t.status[:, 0, 0] == estimate.STATUS_MERGED))
        out["hist"].append(hist.counts[0, 0])
    res = {k: np.asarray(v) for k, v in out.items()}
    res.update(
        separations_m=np.asarray(separations_m, float),
        near_m=near_m,
        near_reflectance=near_reflectance,
        far_reflectance=far_reflectance,
        ambient_w_m2=ambient_w_m2,
        max_targets=preset.estimation.max_targets,
        preset=preset.name,
        pulse_fwhm_m=preset.timing.irf_fwhm_s * C_M_S / 2,
        bin_centres_s=preset.timing.start_s
        + (np.arange(preset.timing.n_bins) + 0.5) * preset.timing.bin_width_s,
    )
    return res


def plot_two_targets(result: dict, path: str | Path) -> Path:
    from viz.figures import pyplot

    plt = pyplot()

    s = result["separations_m"]
    fig, ax = plt.subplots(1, 2, figsize=(11, 3.8))
    ax[0].plot(s, result["two_rate"], "b.-", label="two targets reported")
    ax[0].plot(s, result["merged_rate"], "r.-", label="one target, status 9 (merged)")
    ax[0].axvline(result["pulse_fwhm_m"], color="gray", ls="--", label="IRF FWHM (range)")
    ax[0].set(
        xlabel="separation of the two surfaces (m)",
        ylabel="fraction of frames",
        ylim=(-0.02, 1.02),
        title="two surfaces in one zone",
    )
    ax[0].grid(alpha=0.3)
    ax[0].legend(fontsize=8)
    t_ns = result["bin_centres_s"] * 1e9
    for i, h in enumerate(result["hist"]):
        ax[1].plot(t_ns, h, lw=1, label=f"{s[i]:g} m")
    t_far = 2 * (result["near_m"] + s.max()) / C_M_S * 1e9
    ax[1].set(
        xlabel="time (ns)",
        ylabel="counts per bin (one frame)",
        title="zone histograms",
        xlim=(0, min(t_ns.max(), t_far + 4.0)),
    )
    ax[1].grid(alpha=0.3)
    ax[1].legend(fontsize=7, ncol=2, title="separation", title_fontsize=7)
    fig.suptitle(
        f"{result['preset']}: rho={result['near_reflectance']:g} plane at {result['near_m']:g} m "
        f"covering half the zone, rho={result['far_reflectance']:g} plane behind, "
        f"ambient {result['ambient_w_m2']:g} W/m2, up to {int(result['max_targets'])} targets per zone"
    )
    return _save_figure(fig, path)


def corner_study(
    preset: SensorPreset | str,
    edge_m: float = 1.5,
    reflectance: float = 0.8,
    settings: RenderSettings | None = None,
) -> dict:
    """Transient of the central zone looking into a 90-degree concave corner, max_depth 2 vs 4."""
    preset = resolve_preset(preset)
    settings = settings or RenderSettings(mode="transient", subpixels=8, spp=32)
    from .mitsuba import shapes

    walls = shapes.corner(edge_m, reflectance)
    zone = _central_zones(preset)[0]
    out = {}
    for depth in (2, 4):
        ret = _returns(walls, preset, replace(settings, max_depth=depth))
        out[depth] = ret.transient[zone]
        bins = ret.bins
    return {
        "direct": out[2],
        "multipath": out[4],
        "opl_m": bins.centres_opl_m(),
        "edge_m": edge_m,
        "preset": preset.name,
        "reflectance": reflectance,
    }


def plot_corner(result: dict, path: str | Path) -> Path:
    from viz.figures import pyplot

    plt = pyplot()

    opl = result["opl_m"]
    fig, ax = plt.subplots(figsize=(6.5, 3.8))
    ax.plot(opl / 2, result["multipath"], "r-", label="max_depth 4 (interreflections)")
    ax.plot(opl / 2, result["direct"], "k-", label="max_depth 2 (direct only)")
    ax.axvline(result["edge_m"], color="gray", ls="--", label="corner edge")
    ax.set(
        xlabel="OPL / 2 (m)",
        ylabel="return per bin (m^-2 per J)",
        xlim=(0, 2.5 * result["edge_m"]),
        title=f"{result['preset']}: central zone into a concave corner (rho={result['reflectance']:g})",
    )
    ax.legend(fontsize=8)
    return _save_figure(fig, path)


def _lambert_zone_integral(footprints, zone, pivot, angle_deg, m=300) -> float:
    """Numerical quadrature (numpy, independent of the renderer) of the co-located Lambertian
    return of one footprint on a plane through ``pivot`` tilted by angle_deg about the vertical:
    integral of cos(incidence) / r^2 cos(theta_rx) dOmega (flash intensity constant over it)."""
    rows, cols = footprints.grid_shape
    k = zone[0] * cols + zone[1]
    g = (np.arange(m) + 0.5) / m * 2 - 1
    U, V = np.meshgrid(g * footprints.half_u[k], g * footprints.half_v[k])
    p = footprints.anchor[k] + U[..., None] * footprints.axis_u[k] + V[..., None] * footprints.axis_v[k]
    r = np.linalg.norm(p, axis=-1)
    w = p / r[..., None]
    h = footprints.anchor[k] @ footprints.normal[k]
    d_omega = (2 * footprints.half_u[k] / m) * (2 * footprints.half_v[k] / m) * h / r**3
    th = np.radians(angle_deg)
    n = np.array([-np.sin(th), 0.0, -np.cos(th)])  # plane normal, facing the sensor
    with np.errstate(divide="ignore"):
        t = (pivot @ n) / (w @ n)
    cos_inc = np.abs(w @ n)
    cos_rx = np.clip(w @ footprints.aperture_normal[k], 0, None)
    return float(np.sum(np.where(t > 0, cos_inc / t**2 * cos_rx * d_omega, 0.0)))


def facing_plane_reach(
    preset: SensorPreset,
    zone: tuple[int, int],
    reflectance: float,
    ambient_w_m2: float,
    rng: np.random.Generator,
    settings: RenderSettings,
    max_distance_m: float,
    rate: float = 0.9,
    trials: int = 20,
    step: float = 0.9,
) -> float:
    """The largest distance, down from ``max_distance_m`` in steps of x ``step``, at which a plane
    of ``reflectance`` facing the sensor is detected by ``zone`` in at least ``rate`` of
    ``trials`` frames under ``ambient_w_m2`` (its range_min_m-limited nearest candidate if none).
    The plane is rendered once at max_distance_m; a plane facing the sensor returns exactly
    1 / d^2 of that at distance d (every ray meets it at d / cos), so the candidates scale the
    signal (the return's arrival time, which detection does not depend on, stays that of the
    rendered plane)."""
    ret = _returns([plane(max_distance_m, 1.0)], preset, settings)
    sig = _signal(ret, preset)[zone] * reflectance
    grid = preset.geometry.zones_y, preset.geometry.zones_x
    amb = np.broadcast_to(
        np.asarray(spad.ambient_rate_hz(preset, ambient_w_m2, np.full(grid, reflectance)), float), grid
    )[zone].reshape(1)
    nearest = max(2.0 * preset.range_min_m, 0.1)
    d = float(max_distance_m)
    while True:
        t, _ = _count_and_estimate(preset, sig[None, :] * (max_distance_m / d) ** 2, amb, trials, rng)
        if t.valid[:, 0, 0].mean() >= rate or d * step < nearest:
            return d
        d *= step


def angle_sweep(
    preset: SensorPreset | str,
    distance_m: float | None = None,
    angles_deg=(0, 15, 30, 45, 60, 70, 80),
    reflectances=(0.1, 0.5, 0.9),
    ambient_w_m2: float = 1.0,
    trials: int = 20,
    rng: np.random.Generator | None = None,
    settings: RenderSettings | None = None,
) -> dict:
    """A plane at ``distance_m`` tilted by each angle about the vertical axis: the central zone's
    rendered return relative to the untilted plane, and detection rate / range sigma per
    reflectance under ``ambient_w_m2``. The plane pivots about the point where the zone's centre
    ray meets it; ``expected_return`` is the numpy quadrature of the Lambertian law over the zone
    (the zone is wide: its rays meet the tilted plane at different ranges and incidences).

    distance_m None: the farthest distance up to min(2 m, half the rated range) at which the
    darkest reflectance is still detected in 90% of the frames at normal incidence
    (:func:`facing_plane_reach`), so that every curve starts detected and the angle is what
    takes the return away. A fixed 2 m under 1 W/m^2 is beyond the reach of most presets (the
    VL53L5CX 8x8 ranges 1.1 m on a white target under 2 W/m^2, datasheet Table 18): the study
    then showed detection 0 for every reflectance and an empty range-sigma panel."""
    preset = resolve_preset(preset)
    rng = np.random.default_rng(0) if rng is None else rng
    settings = settings or RenderSettings(mode="transient", subpixels=8, spp=4, max_depth=2)
    zone = _central_zones(preset)[0]
    ang = np.asarray(angles_deg, float)
    rho = np.asarray(reflectances, float)
    grid = preset.geometry.zones_y, preset.geometry.zones_x
    auto_distance = distance_m is None
    if auto_distance:
        cap = min(2.0, 0.5 * preset.range_max_m)
        distance_m = facing_plane_reach(preset, zone, float(rho.min()), ambient_w_m2, rng, settings, cap)
    u = preset.geometry.zone_directions()[zone]
    pivot = u * distance_m / u[2]
    out = {
        "expected_return": np.zeros(len(ang)),
        "relative_return": np.zeros(len(ang)),
        "detection_rate": np.zeros((len(rho), len(ang))),
        "sigma_m": np.full((len(rho), len(ang)), np.nan),
    }
    for j, a in enumerate(ang):
        ret = _returns(
            [plane(distance_m, 1.0, angle_deg=float(a), offset_x_m=pivot[0], offset_y_m=pivot[1])],
            preset,
            settings,
        )
        sig = _signal(ret, preset)[zone]
        if j == 0:
            base = sig.sum()
        out["relative_return"][j] = sig.sum() / base
        out["expected_return"][j] = _lambert_zone_integral(ret.rig.footprints, zone, pivot, float(a))
        for i, r in enumerate(rho):
            amb = np.broadcast_to(
                np.asarray(spad.ambient_rate_hz(preset, ambient_w_m2, np.full(grid, r)), float), grid
            )[zone].reshape(1)
            t, _ = _count_and_estimate(preset, sig[None, :] * r, amb, trials, rng)
            ok = t.valid[:, 0, 0]
            out["detection_rate"][i, j] = ok.mean()
            if ok.sum() >= 2:
                out["sigma_m"][i, j] = float(np.std(t.distance_m[:, 0, 0][ok]))
    out["expected_return"] /= out["expected_return"][0]
    out.update(
        angles_deg=ang,
        reflectances=rho,
        distance_m=distance_m,
        ambient_w_m2=ambient_w_m2,
        auto_distance=auto_distance,
        preset=preset.name,
        zone=np.asarray(zone),
    )
    return out


def plot_angle(result: dict, path: str | Path) -> Path:
    from viz.figures import pyplot

    plt = pyplot()

    a = result["angles_deg"]
    fig, ax = plt.subplots(1, 3, figsize=(14, 3.8))
    ax[0].plot(
        a, result["expected_return"], "k-", lw=1, label="quadrature of rho cos(inc) / r^2 over the zone"
    )
    ax[0].plot(a, result["relative_return"], "ro", label="rendered (Mitsuba transient)")
    ax[0].set(xlabel="incidence angle (deg)", ylabel="return / return at 0 deg", title="return vs incidence")
    ax[0].legend(fontsize=8)
    for i, r in enumerate(result["reflectances"]):
        ax[1].plot(a, result["detection_rate"][i], ".-", label=f"rho={r:g}")
        ax[2].semilogy(a, 100 * result["sigma_m"][i], ".-", label=f"rho={r:g}")
    ax[1].set(
        xlabel="incidence angle (deg)",
        ylabel="fraction of frames with a valid range",
        ylim=(-0.02, 1.02),
        title="detection (status 5 or 9)",
    )
    ax[2].set(
        xlabel="incidence angle (deg)",
        ylabel="range sigma (cm)",
        title="range sigma (std over detected frames)",
    )
    for x in ax:
        x.grid(alpha=0.3)
    ax[1].legend(fontsize=8)
    ax[2].legend(fontsize=8)
    rule = ""
    if bool(result.get("auto_distance", False)):
        rule = f" (the farthest where rho={min(result['reflectances']):g} is detected in 90% at 0 deg)"
    zone = tuple(int(z) for z in result["zone"])
    fig.suptitle(
        f"{result['preset']}: tilted plane at {result['distance_m']:.2f} m{rule}, zone {zone}, "
        f"ambient {result['ambient_w_m2']:g} W/m2 in band"
    )
    return _save_figure(fig, path)


STUDIES = ("ranging", "angle", "pileup", "two_targets", "corner", "datasheet")

_PLOTS = {
    "ranging": plot_ranging,
    "angle": plot_angle,
    "pileup": plot_pileup,
    "two_targets": plot_two_targets,
    "corner": plot_corner,
}
"""study -> the function that draws its result (``datasheet`` draws its own)."""


def run_experiments(
    out_dir: str | Path,
    preset: str = "vl53l5cx_4x4",
    studies=STUDIES,
    quick: bool = False,
    variant: str | None = None,
    seed: int = 0,
) -> list[Path]:
    """Run the studies and write their PNG plots (and an .npz of the numbers) under out_dir."""
    from tqdm import tqdm

    from .mitsuba import backend

    backend.use_variant(variant)
    unknown = [s for s in studies if s not in STUDIES]
    if unknown:
        raise ConfigError(f"unknown studies {unknown}; valid: {', '.join(STUDIES)}")
    if isinstance(seed, bool) or not isinstance(seed, int) or seed < 0:
        raise ConfigError(f"seed {seed!r}: expected a whole number >= 0")
    p = resolve_preset(preset)
    out = Path(out_dir)
    ensure_dir(out)
    rng = np.random.default_rng(seed)
    written = []
    rmax = p.range_max_m
    for name in tqdm(list(studies), desc="experiments", unit="study"):
        if name == "datasheet":  # analytic plane, writes its own npz and plot
            from .datasheet import run_datasheet

            written.extend(run_datasheet(p, out, quick=quick, rng=rng))
            continue
        if name == "ranging":
            dist = np.linspace(0.25, 1.2 * rmax, 6 if quick else 14)
            res = ranging_sweep(p, dist, trials=10 if quick else 40, rng=rng)
        elif name == "angle":
            angles = (0, 30, 50, 70) if quick else (0, 15, 30, 45, 60, 70, 80)
            res = angle_sweep(p, trials=10 if quick else 20, rng=rng, angles_deg=angles)
        elif name == "pileup":
            res = pileup_sweep(p, trials=5 if quick else 20, rng=rng)
        elif name == "two_targets":
            seps = (0.15, 0.3, 0.6, 0.9) if quick else (0.1, 0.2, 0.3, 0.45, 0.6, 0.8, 1.0)
            res = two_target_sweep(p, trials=10 if quick else 20, rng=rng, separations_m=seps)
        elif name == "corner":
            res = corner_study(
                p, settings=RenderSettings(mode="transient", subpixels=8, spp=8 if quick else 32)
            )
        written.append(_PLOTS[name](res, out / f"{p.name}_{name}.png"))
        save_npz(
            out / f"{p.name}_{name}.npz",
            **{k: np.asarray(v) for k, v in res.items() if not isinstance(v, str)},
        )
    return written
