"""Benchmark of the numpy SPAD core: histogram simulation and target estimation.

    python -m bench.bench_spad            # or through bench/run_all.py

Figures (seconds, wall clock on this machine, best of ``repeats``):
  vl53l5cx_8x8 frame: 64 zones x 256 bins, transient of 256 OPL bins -> signal, counting (auto
  Poisson / pile-up), estimation of up to 4 targets per zone; also with pile-up forced and with a
  two-surface scene; subvga_flash frame (38 400 zones x 128 bins, a third of them with two
  surfaces, auto pile-up); vlp16 full scan at 0.2 deg (28 800 beams x 400 bins) from ray returns.
Physics figures: rated-range performance, near-range accuracy (targets whose peak window is cut
by the histogram start), and the ambient rate per SPAD of a sunlit white target.
"""

from __future__ import annotations

import time

import numpy as np

from sensors import estimate, spad
from sensors.preset import C_M_S, get_preset


def _best(fn, repeats: int) -> float:
    best = float("inf")
    for _ in range(repeats):
        t0 = time.perf_counter()
        fn()
        best = min(best, time.perf_counter() - t0)
    return best


def _flash_transient(preset, rng):
    """A tilted wall plus a nearer box edge in a quarter of the zones, 256 OPL bins of one sensor bin."""
    t = preset.timing
    w = C_M_S * t.bin_width_s
    dirs = preset.geometry.zone_directions()
    r = 2.0 / dirs[..., 2] * (1.0 + 0.1 * dirs[..., 0])
    T = np.zeros(dirs.shape[:2] + (t.n_bins,))
    j = np.clip((2 * r / w).astype(int), 0, t.n_bins - 1)
    np.put_along_axis(T, j[..., None], spad.lambertian_amplitude(0.5, dirs[..., 2], r)[..., None], axis=-1)
    j2 = np.clip((2 * 0.8 * r / w).astype(int), 0, t.n_bins - 1)
    near = rng.random(dirs.shape[:2]) < 0.25
    T2 = np.zeros_like(T)
    np.put_along_axis(
        T2, j2[..., None], 0.3 * spad.lambertian_amplitude(0.5, 1.0, 0.8 * r)[..., None], axis=-1
    )
    return T + T2 * near[..., None], w


def _on_axis_trials(p, kappa: float, d: float, rho: float, ambient_hz: float, trials: int, seed: int):
    """``trials`` frames of one zone facing an on-axis Lambertian target: ``d`` metres away,
    reflectance ``rho`` (0..1), ``ambient_hz`` ambient detections per second, ``kappa`` photons per
    unit transient (:func:`sensors.spad.photons_per_unit_transient`), noise of
    ``default_rng(seed)``. Returns the signal, the histograms, the estimated targets, whether the
    first target is valid per trial and the range error (m) of the valid ones."""
    opl = np.full((trials, 1), 2 * d)
    amp = spad.lambertian_amplitude(rho, 1.0, np.full((trials, 1), d))
    sig = spad.signal_from_returns(opl, amp, p, kappa=kappa)
    hist, _ = spad.simulate(
        p, np.random.default_rng(seed), signal=sig, ambient_rate_hz=np.full(trials, ambient_hz)
    )
    tg = estimate.estimate_targets(hist, p)
    ok = tg.valid[:, 0]
    return sig, hist, tg, ok, (tg.distance_m[:, 0] - d)[ok]


# (preset, range m, reflectance, in-band ambient irradiance W/m^2): rated-range operating points of
# the calibrated presets -- the published typical ranges (VL53L5CX 8x8 Table 18: 88 % at 3.5 m in
# the dark and 1.1 m at 5 kLux = 2 W/m^2; 13 % at 1.3 m dark), apple_lidar's 5 m, the Velodyne
# rated ranges at the 80 % they are assumed to hold at, and a 10 % target at sqrt(0.1 / 0.8) of it
RATED_POINTS = (
    ("vl53l5cx_8x8", 3.5, 0.88, 0.0),
    ("vl53l5cx_8x8", 1.1, 0.88, 2.0),
    ("vl53l5cx_8x8", 1.3, 0.13, 0.0),
    ("apple_lidar", 5.0, 0.5, 0.05),
    ("vlp16", 100.0, 0.8, 0.0),
    ("vlp16", 35.0, 0.1, 0.0),
    ("vlp32c", 200.0, 0.8, 0.0),
)


def rated_range_performance(trials: int = 200, seed: int = 0) -> list[dict]:
    """Detection rate, empirical range std and mean reported sigma of an on-axis Lambertian target
    at each RATED_POINTS entry (co-located emitter, the preset's photon budget)."""
    rows = []
    for name, d, rho, E in RATED_POINTS:
        p = get_preset(name).replace_fields({"extrinsics.emitter_offset_m": [0.0, 0.0, 0.0]})
        kappa = np.asarray(spad.photons_per_unit_transient(p)).ravel()
        kappa = float(kappa[kappa.size // 2])
        amb = float(np.asarray(spad.ambient_rate_hz(p, E, rho)).ravel()[0])
        sig, _, tg, ok, err = _on_axis_trials(p, kappa, d, rho, amb, trials, seed)
        rows.append(
            {
                "preset": name,
                "range_m": d,
                "reflectance": rho,
                "ambient_w_m2": E,
                "detection_rate": float(ok.mean()),
                "range_std_m": float(err.std()) if ok.sum() > 2 else float("nan"),
                "reported_sigma_m": float(tg.range_sigma_m[:, 0][ok].mean()) if ok.any() else float("nan"),
                "signal_counts": float(sig[0].sum() * p.timing.cycles_per_frame),
            }
        )
    return rows


NEAR_POINTS = (("vlp16", (0.6, 0.8, 1.0, 1.3)), ("vl53l5cx_8x8", (0.05, 0.1, 0.2, 0.3, 0.5)))


def near_range_performance(trials: int = 200, seed: int = 0) -> list[dict]:
    """Valid fraction and range error of an on-axis 50% Lambertian plane closer than 3 IRF sigma
    of range to the histogram start (1 MHz ambient, the preset's budget, co-located emitter)."""
    rows = []
    for name, distances in NEAR_POINTS:
        p = get_preset(name).replace_fields({"extrinsics.emitter_offset_m": [0.0, 0.0, 0.0]})
        kappa = float(np.asarray(spad.photons_per_unit_transient(p)).ravel()[0])
        for d in distances:
            _, hist, _, ok, err = _on_axis_trials(p, kappa, d, 0.5, 1e6, trials, seed)
            rows.append(
                {
                    "preset": name,
                    "range_m": d,
                    "valid_rate": float(ok.mean()),
                    "pileup_rate": float(np.mean(hist.pileup)),
                    "mean_error_m": float(err.mean()) if ok.any() else float("nan"),
                    "max_abs_error_m": float(np.abs(err).max()) if ok.any() else float("nan"),
                }
            )
    return rows


def sunlit_ambient_per_spad_kcps(name: str = "vl53l5cx_8x8", sun_w_m2_nm: float = 0.5, rho: float = 0.9):
    """Ambient rate per SPAD (kcps) of the central zone looking at a white Lambertian target square
    to the sun (studio default sun: 0.5 W m^-2 nm^-1 at 940 nm, times the filter bandwidth)."""
    p = get_preset(name)
    band_nm = p.budget.filter_bandwidth_m * 1e9
    rate = np.asarray(spad.ambient_rate_hz(p, sun_w_m2_nm * band_nm, rho))
    return float(rate.max() / p.budget.spads_per_zone / 1e3)


def _cluttered_returns(preset, n_zones, rng, d_lo, d_hi, sub_rays=4):
    """Sub-ray returns of a cluttered scene: each footprint on one surface, a third of them split
    over two surfaces (half the sub-rays each), reflectances 5-90%."""
    opl = np.repeat(2 * rng.uniform(d_lo, d_hi, (n_zones, 1)), sub_rays, axis=1)
    split = rng.random(n_zones) < 1 / 3
    opl[split, : sub_rays // 2] = 2 * rng.uniform(d_lo, d_hi, (int(split.sum()), 1))
    amp = spad.lambertian_amplitude(rng.uniform(0.05, 0.9, (n_zones, sub_rays)), 1.0, opl / 2)
    return opl, amp


def run(quick: bool = False) -> dict:
    repeats = 3 if quick else 10
    rng = np.random.default_rng(0)
    out: dict = {}

    p = get_preset("vl53l5cx_8x8")
    T, w = _flash_transient(p, rng)
    amb = spad.ambient_rate_hz(p, 0.1, 0.5)
    sig = spad.signal_photons(T, p, 0.0, w)
    hist, _ = spad.simulate(p, rng, signal=sig, ambient_rate_hz=amb)
    out["vl53l5cx_8x8_signal_s"] = _best(lambda: spad.signal_photons(T, p, 0.0, w), repeats)
    out["vl53l5cx_8x8_count_s"] = _best(
        lambda: spad.simulate(p, rng, signal=sig, ambient_rate_hz=amb), repeats
    )
    out["vl53l5cx_8x8_count_pileup_s"] = _best(
        lambda: spad.simulate(p, rng, signal=sig, ambient_rate_hz=amb, mode="pileup"), repeats
    )
    out["vl53l5cx_8x8_estimate_s"] = _best(lambda: estimate.estimate_targets(hist, p), repeats)
    out["vl53l5cx_8x8_frame_total_s"] = (
        out["vl53l5cx_8x8_signal_s"] + out["vl53l5cx_8x8_count_s"] + out["vl53l5cx_8x8_estimate_s"]
    )
    out["vl53l5cx_8x8_frames_per_s"] = 1.0 / out["vl53l5cx_8x8_frame_total_s"]

    s = get_preset("subvga_flash")
    # Always the whole array: the preset's photon budget is per zone, so a subset would not match it.
    n_zones = s.geometry.n_zones
    sopl, samp = _cluttered_returns(s, n_zones, rng, 0.3, 4.5)
    ssig = spad.signal_from_returns(sopl, samp, s)
    shist, _ = spad.simulate(s, rng, signal=ssig, ambient_rate_hz=5e6)
    out["subvga_flash_zones"] = n_zones
    out["subvga_flash_pileup_fraction"] = float(np.mean(shist.pileup))
    out["subvga_flash_signal_s"] = _best(
        lambda: spad.signal_from_returns(sopl, samp, s), max(1, repeats // 3)
    )
    out["subvga_flash_count_s"] = _best(
        lambda: spad.simulate(s, rng, signal=ssig, ambient_rate_hz=5e6), max(1, repeats // 3)
    )
    out["subvga_flash_estimate_s"] = _best(lambda: estimate.estimate_targets(shist, s), max(1, repeats // 3))
    out["subvga_flash_frame_total_s"] = (
        out["subvga_flash_signal_s"] + out["subvga_flash_count_s"] + out["subvga_flash_estimate_s"]
    )

    v = get_preset("vlp16")
    n_beams = int(round(360.0 / v.geometry.azimuth_step_deg)) * v.geometry.zones_y
    if quick:
        n_beams //= 8
    opl = rng.uniform(2.0, 150.0, (n_beams, 4))  # 4 sub-rays per beam footprint
    amp = spad.lambertian_amplitude(0.3, 1.0, opl / 2)
    vsig = spad.signal_from_returns(opl, amp, v)
    vhist, _ = spad.simulate(v, rng, signal=vsig, ambient_rate_hz=1e6)
    out["vlp16_beams"] = n_beams
    out["vlp16_signal_s"] = _best(lambda: spad.signal_from_returns(opl, amp, v), max(1, repeats // 3))
    out["vlp16_count_s"] = _best(
        lambda: spad.simulate(v, rng, signal=vsig, ambient_rate_hz=1e6), max(1, repeats // 3)
    )
    out["vlp16_estimate_s"] = _best(lambda: estimate.estimate_targets(vhist, v), max(1, repeats // 3))
    out["vlp16_scan_total_s"] = out["vlp16_signal_s"] + out["vlp16_count_s"] + out["vlp16_estimate_s"]
    out["rated_range"] = rated_range_performance(trials=50 if quick else 200)
    out["near_range"] = near_range_performance(trials=50 if quick else 200)
    out["vl53l5cx_8x8_sunlit_white_ambient_per_spad_kcps"] = sunlit_ambient_per_spad_kcps()
    return out


if __name__ == "__main__":
    import json

    print(json.dumps(run(quick=False), indent=2))
