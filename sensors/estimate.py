"""Depth estimation from dToF histograms: background, matched filter, up to K targets per zone,
sub-bin refinement, detection test, range sigma, rates and VL53L5CX-style status codes.

Algorithm (vectorised over any leading shape of zones; docs/sensors.md "Estimation")::

    y   = counts (Poisson zones) or L * Coates(counts) (pile-up zones: the log-matched filter,
          with the per-bin variance inflation n L / A_i of Coates' estimate carried along)
    b   = median of y (pile-up zones: of the well-armed bins away from the strongest peak), then
          the mean of the bins outside the windows of strong candidates
    for k in 1..K (strongest first):
        m = (y - b - sum_{j<k} model_j) correlated with the IRF; argmax over local maxima of the
            first matched-filter output, at least min_separation (default IRF FWHM) from targets
        detect if N_win - b w > k_sigma sqrt(b w) and N_win - b w >= min_signal_counts
              (w = bins within +-3 sigma of the peak)
        model_k = N_k IRF(t - mu_k) (centroid start) is subtracted before the next search
    refine: Poisson maximum likelihood of (mu_k, N_k) for the detected targets with the Gaussian
            IRF integrated over the bins that exist (a window cut by the histogram's start or end
            is fitted with the truncated IRF; N_k is the whole return), by Fisher scoring batched
            over all (zone, target) pairs (closed-form 2x2 for isolated targets; jointly for
            targets closer than 10 sigma)
    sigma:  Cramer-Rao bound of that fit, [I^-1]_mu_mu, I = J^T diag(1 / m) J; for one target it
            is about (c/2) sigma_eff / sqrt(N) sqrt(1 + b_win / N) (see range_sigma_s)
    status: 9 where the measured second moment of the target exceeds merge_width_ratio^2 x the
            IRF's by more than 3 standard errors (merged surfaces / large pulse), 4 where the
            fitted peak lies in the first or last bin (or outside the window, clipped there), so
            its position is unconstrained, 3 where sigma > max_sigma_m
"""

from __future__ import annotations

import math
from dataclasses import dataclass, fields

import numpy as np
from scipy.ndimage import correlate1d, maximum_filter1d
from scipy.special import erf, ndtr

from frameio.units import C_M_S
from sensors.chunks import map_blocks
from sensors.preset import SensorPreset
from sensors.spad import Histogram, coates_from_armed

_SQRT_2PI = math.sqrt(2.0 * math.pi)

STATUS_NOT_UPDATED = 0
"""Zone not measured (for completeness; the estimator never emits it)."""
STATUS_SIGNAL_TOO_LOW = 8
"""Target found but its signal rate is below estimation.min_signal_rate_mcps (VL53L5CX status 8:
signal rate too low for the current target)."""
STATUS_SIGMA_TOO_HIGH = 3
"""Target found but its range sigma exceeds estimation.max_sigma_m."""
STATUS_TARGET_CONSISTENCY = 4
"""Target found but its peak lies in the histogram's first or last bin, or beyond (range unreliable)."""
STATUS_VALID = 5
"""Range valid."""
STATUS_MERGED = 9
"""Range valid with large pulse: the peak is wider than the IRF, possibly two merged surfaces."""
STATUS_NO_TARGET = 255
"""No target detected in this slot."""

STATUS_DESCRIPTIONS = {
    STATUS_NOT_UPDATED: "ranging data not updated",
    STATUS_SIGMA_TOO_HIGH: "sigma estimator too high",
    STATUS_SIGNAL_TOO_LOW: "signal rate too low for the current target",
    STATUS_TARGET_CONSISTENCY: "target consistency failed (peak at or beyond the histogram edge)",
    STATUS_VALID: "range valid",
    STATUS_MERGED: "range valid with large pulse (may be merged targets)",
    STATUS_NO_TARGET: "no target detected",
}


@dataclass(frozen=True)
class Targets:
    """Per-zone, per-target estimates. Target arrays are (..., K), zone arrays (...). Slots without
    a target hold 0 (floats) and status 255; targets are ordered strongest first."""

    distance_m: np.ndarray
    """(..., K) float32 range from the receiver to the target along the zone's direction, metres
    (OPL / 2 without emitter offset; exact two-leg inversion with one), 0 = none."""
    opl_m: np.ndarray
    """(..., K) float32 optical path length of the peak, metres (c * time)."""
    range_sigma_m: np.ndarray
    """(..., K) float32 one-sigma range uncertainty, metres."""
    signal_counts: np.ndarray
    """(..., K) float32 signal detections of the target over the frame (background subtracted; the
    fitted amplitude of the whole return, including any part cut off by the histogram's edge)."""
    signal_rate_hz: np.ndarray
    """(..., K) float32 signal detection rate of the zone during integration, counts/s."""
    signal_per_spad_kcps: np.ndarray
    """(..., K) float32 signal rate per SPAD, kilo-counts per second (VL53L5CX signal_per_spad)."""
    peak_width_s: np.ndarray
    """(..., K) float32 measured standard deviation of the peak, seconds (IRF sigma if single)."""
    status: np.ndarray
    """(..., K) uint8 status code (5 valid, 9 merged / large pulse, 3 sigma too high, 4 peak at or
    beyond the histogram edge, 255 no target)."""
    nb_target_detected: np.ndarray
    """(...) uint8 number of targets reported in the zone, 0..K."""
    background_per_bin: np.ndarray
    """(...) float32 estimated background detections per bin over the frame (Poisson scale)."""
    ambient_rate_hz: np.ndarray
    """(...) float32 background (ambient + dark) detection rate of the zone, counts/s."""
    ambient_per_spad_kcps: np.ndarray
    """(...) float32 background rate per SPAD, kcps (VL53L5CX ambient_per_spad)."""
    coates_applied: np.ndarray
    """(...) bool: the zone was estimated on Coates-corrected counts."""

    @property
    def valid(self) -> np.ndarray:
        """(..., K) bool: status 5 or 9."""
        return (self.status == STATUS_VALID) | (self.status == STATUS_MERGED)

    def confidence(self, tolerance_m: float = 0.02, relative_tolerance: float = 0.01) -> np.ndarray:
        """(..., K) float32 in [0, 1]: probability that the range error is within
        max(tolerance_m, relative_tolerance * distance) for a Gaussian error of range_sigma_m,
        halved for status 9 (possibly merged), x 0.1 for statuses 3, 4 and 8, 0 without a target."""
        tol = np.maximum(tolerance_m, relative_tolerance * self.distance_m)
        with np.errstate(divide="ignore", invalid="ignore"):
            p = erf(tol / (math.sqrt(2.0) * np.maximum(self.range_sigma_m, 1e-12)))
        factor = np.select(
            [
                self.status == STATUS_VALID,
                self.status == STATUS_MERGED,
                (self.status == STATUS_SIGMA_TOO_HIGH)
                | (self.status == STATUS_TARGET_CONSISTENCY)
                | (self.status == STATUS_SIGNAL_TOO_LOW),
            ],
            [1.0, 0.5, 0.1],
            0.0,
        )
        return (p * factor).astype(np.float32)

    def to_dict(self) -> dict[str, np.ndarray]:
        """Arrays by field name (for np.savez)."""
        return {f.name: getattr(self, f.name) for f in fields(self)}


def valid_zone_count(target_status: np.ndarray) -> tuple[int, int]:
    """(zones with a valid reading, zones) of a (..., K) target-status array (``dtof/PRESET.npz``
    ``target_status``): a zone counts when one of its targets has status 5 or 9."""
    status = np.asarray(target_status)
    valid = ((status == STATUS_VALID) | (status == STATUS_MERGED)).any(axis=-1)
    return int(valid.sum()), int(valid.size)


def measurement_zone_counts(paths) -> tuple[int, int]:
    """:func:`valid_zone_count` summed over measurement files (``dtof simulate``'s summary)."""
    from frameio import load_npz

    valid = total = 0
    for p in paths:
        v, n = valid_zone_count(load_npz(p)["target_status"])
        valid, total = valid + v, total + n
    return valid, total


def arkit_confidence_level(confidence: np.ndarray) -> np.ndarray:
    """Map confidence in [0, 1] to ARKit's ARConfidenceLevel: 0 low (< 0.5), 1 medium, 2 high (>= 0.9)."""
    c = np.asarray(confidence)
    return np.where(c >= 0.9, 2, np.where(c >= 0.5, 1, 0)).astype(np.uint8)


def range_from_opl(opl_m, direction=None, emitter_offset_m=None) -> np.ndarray:
    """Receiver-to-target range r from the optical path length OPL = r + |r u - e| (emitter at e
    in the receiver frame, u the unit viewing direction): r = (OPL^2 - |e|^2) / (2 (OPL - u.e)).
    Without an offset, r = OPL / 2. opl_m (...); direction (..., 3) or None."""
    opl = np.asarray(opl_m, dtype=float)
    if emitter_offset_m is None or not np.any(np.asarray(emitter_offset_m)):
        return opl / 2.0
    e = np.asarray(emitter_offset_m, dtype=float)
    if direction is None:
        raise ValueError("range_from_opl: an emitter offset needs the viewing direction")
    u = np.asarray(direction, dtype=float)
    u = u / np.linalg.norm(u, axis=-1, keepdims=True)
    ue = u @ e
    with np.errstate(divide="ignore", invalid="ignore"):
        r = (opl * opl - e @ e) / (2.0 * (opl - ue))
    return np.where(opl > np.linalg.norm(e), r, 0.0)


def irf_kernel(sigma_bins: float, half_width_bins: int) -> np.ndarray:
    """Bin-integrated unit-area Gaussian centred on the middle bin, length 2 half_width + 1."""
    k = np.arange(-half_width_bins, half_width_bins + 1, dtype=float)
    return ndtr((k + 0.5) / sigma_bins) - ndtr((k - 0.5) / sigma_bins)


def matched_filter(y: np.ndarray, kernel: np.ndarray) -> np.ndarray:
    """Correlation of y (..., n) with a symmetric kernel, same length, zeros outside."""
    return correlate1d(np.asarray(y, dtype=float), kernel, axis=-1, mode="constant", cval=0.0)


def range_sigma_s(n_signal, background_per_bin, sigma_irf_s: float, bin_width_s: float) -> np.ndarray:
    """Closed-form timing uncertainty of a single isolated target, seconds (design.md 4.6):
    s_eff / sqrt(N) * sqrt(1 + b_win / N), s_eff^2 = sigma_irf^2 + bin^2 / 12, with b_win the
    background counts in a window of width 4 sqrt(pi) s_eff (about +-3.5 sigma): the window that
    makes this the Cramer-Rao bound of a Gaussian peak in both limits (signal-limited:
    s^2 / N; background-limited: 4 sqrt(pi) s^3 b / (N^2 dt)). Multiply by c/2 for metres.
    :func:`estimate_targets` reports the exact bound of its fitted model instead."""
    N = np.maximum(np.asarray(n_signal, dtype=float), 1e-9)
    s_eff = math.sqrt(sigma_irf_s**2 + bin_width_s**2 / 12.0)
    b_win = np.asarray(background_per_bin, dtype=float) * 4.0 * math.sqrt(math.pi) * s_eff / bin_width_s
    return s_eff / np.sqrt(N) * np.sqrt(1.0 + b_win / N)


def _masked_median(y: np.ndarray, keep: np.ndarray) -> np.ndarray:
    """Row medians of y (Z, n) over the entries where keep is True (np.nanmedian of the masked
    array, without its masked-array overhead); rows with nothing kept give nan."""
    ys = np.sort(np.where(keep, y, np.inf), axis=1)
    c = keep.sum(axis=1)
    lo = np.take_along_axis(ys, np.maximum((c - 1) // 2, 0)[:, None], axis=1)[:, 0]
    hi = np.take_along_axis(ys, np.maximum(c // 2, 0)[:, None], axis=1)[:, 0]
    return np.where(c > 0, 0.5 * (lo + hi), np.nan)


def _truncated_var(sigma: float, half: float) -> float:
    """Variance of a N(0, sigma^2) truncated to [-half, half]."""
    a = half / sigma
    z = 2.0 * ndtr(a) - 1.0
    return sigma**2 * (1.0 - 2.0 * a * math.exp(-0.5 * a * a) / math.sqrt(2.0 * math.pi) / z)


def _bin_model(mu_s, n_sig, edges, sigma):
    """Expected counts of a target (mu, N) in the bins between consecutive ``edges`` (..., B + 1):
    N (Phi((hi - mu)/s) - Phi((lo - mu)/s)), one CDF evaluation per edge."""
    cdf = ndtr((edges - mu_s[..., None]) / sigma)
    return n_sig[..., None] * (cdf[..., 1:] - cdf[..., :-1])


@dataclass(frozen=True)
class _Noise:
    """Per-bin variance model of the histogram: F * mean + read (photon counts: F = 1, read = 0;
    linear-mode APD waveforms: excess noise factor and amplifier noise variance)."""

    excess: float = 1.0
    read: float = 0.0

    def var(self, mean):
        """Variance of a bin of expected value ``mean`` (floored at 1e-3, as the fits need)."""
        return np.maximum(self.excess * np.maximum(mean, 0.0) + self.read, 1e-3)

    def noise_floor(self, b):
        """Variance used where a background level ``b`` sets the noise (at least one count)."""
        return self.excess * np.maximum(b, 1.0) + self.read


_POISSON = _Noise()


def estimate_targets(
    histogram: Histogram,
    preset: SensorPreset,
    *,
    coates: bool | None = None,
    directions: np.ndarray | None = None,
    max_targets: int | None = None,
    fit_iterations: int = 6,
    chunk_zones: int = 1024,
    threads: int | None = None,
) -> Targets:
    """Find up to K targets per zone in ``histogram`` (counts (..., n_bins)).

    preset supplies the IRF (timing: the NOMINAL Gaussian of irf_sigma_s; a simulated pulse tail
    is unknown to the estimator, as to real firmware), the detection settings (estimation), the
    rated range and the emitter offset (extrinsics). directions (..., 3): unit viewing direction
    of each zone in the receiver frame, needed only when the emitter is offset (exact range
    inversion); flash and dot sensors default to the preset's zone directions, rotating ones fall
    back to OPL / 2. coates overrides estimation.coates (False shows the raw, pile-up-biased
    estimate). Linear-mode (APD) histograms are weighted with their own noise model.
    Blocks of ``chunk_zones`` zones run on ``threads`` threads (None: ``chunks.cpu_threads()``);
    the result is the same for any count."""
    t, e = preset.timing, preset.estimation
    counts = np.asarray(histogram.counts)
    # The histogram is spad.simulate's for this preset: a mismatch is a bug (plain ValueError).
    if counts.ndim < 1 or counts.shape[-1] != t.n_bins:
        raise ValueError(
            f"histogram.counts: last axis {counts.shape[-1:]} must be timing.n_bins = {t.n_bins}"
        )
    if not math.isclose(histogram.bin_width_s, t.bin_width_s, rel_tol=1e-9):
        raise ValueError(
            f"histogram.bin_width_s = {histogram.bin_width_s} differs from the preset's "
            f"timing.bin_width_s = {t.bin_width_s}"
        )
    lead = counts.shape[:-1]
    n = counts.shape[-1]
    Z = int(np.prod(lead)) if lead else 1
    K = e.max_targets if max_targets is None else int(max_targets)
    use_coates = e.coates if coates is None else bool(coates)
    pile = np.broadcast_to(np.asarray(histogram.pileup, dtype=bool), lead).reshape(Z)
    corrected = pile & use_coates & (not histogram.linear)
    noise = _Noise(histogram.excess_noise_factor, histogram.read_noise_var)

    flat = counts.reshape(Z, n)

    def block(z0: int) -> dict:
        sl = slice(z0, min(Z, z0 + chunk_zones))
        y, var_scale = _chunk_input(flat[sl], corrected[sl], histogram)
        return _estimate_chunk(
            y,
            var_scale,
            histogram.start_s,
            t.bin_width_s,
            t.irf_sigma_s,
            t.irf_fwhm_s,
            e,
            K,
            fit_iterations,
            quiet_var_cap=max(2.0, min(50.0, histogram.trials / 200.0)),
            noise=noise,
        )

    parts = map_blocks(block, range(0, Z, chunk_zones), threads)
    r = {key: np.concatenate([p[key] for p in parts], axis=0) for key in parts[0]}
    return _assemble_targets(r, histogram, preset, lead, corrected, directions)


def _chunk_input(raw: np.ndarray, corrected: np.ndarray, histogram: Histogram):
    """(y, var_scale) of a block of zones: counts, or L * Coates(counts) with the variance
    inflation n L / A_i of Coates' estimate where pile-up is corrected."""
    y = raw.astype(float)
    if not np.any(corrected):  # a read-only view of ones: no (zones, bins) array to fill
        return y, np.broadcast_to(np.ones((1, 1)), y.shape)
    var_scale = np.ones_like(y)
    sub = raw[corrected]
    armed = histogram.armed_trials(sub)
    y[corrected] = histogram.cycles * coates_from_armed(sub, armed, histogram.spads)
    var_scale[corrected] = histogram.trials / np.maximum(armed, 1.0)
    return y, var_scale


def _zone_distances(opl, preset: SensorPreset, lead, directions) -> np.ndarray:
    """Receiver-to-target range from the OPL (Z, K), with the emitter offset inverted exactly."""
    Z = opl.shape[0]
    offset = np.asarray(preset.extrinsics.emitter_offset_m, dtype=float)
    dirs = None
    if np.any(offset):
        if directions is not None:
            dirs = np.broadcast_to(np.asarray(directions, dtype=float), lead + (3,)).reshape(Z, 3)
        elif preset.geometry.kind != "rotating" and lead and int(np.prod(lead)) == preset.geometry.n_zones:
            dirs = preset.geometry.zone_directions().reshape(Z, 3)
    if dirs is not None:
        return range_from_opl(opl, dirs[:, None, :], offset)
    return opl / 2.0


def _assemble_targets(r, histogram: Histogram, preset: SensorPreset, lead, corrected, directions) -> Targets:
    """Status codes, strongest-first ordering and rates of the fitted targets -> Targets."""
    t, e = preset.timing, preset.estimation
    nsig, det = r["nsig"], r["det"]
    Z, K = nsig.shape
    opl = C_M_S * r["mu"] - 2.0 * e.range_offset_m  # the firmware's offset calibration
    dist = _zone_distances(opl, preset, lead, directions)
    # the blind zone below range_min_m is dropped; beyond range_max_m (a rated figure, not a
    # hard limit) targets are kept as long as the histogram holds them (peak at the edge: status 4)
    det = det & (dist >= preset.range_min_m)
    sigma_m = C_M_S / 2.0 * r["sigma"]
    frame_s = histogram.cycles / t.repetition_rate_hz
    status = np.full((Z, K), STATUS_NO_TARGET, dtype=np.uint8)
    status[det] = STATUS_VALID
    status[det & r["merged_flag"]] = STATUS_MERGED
    if e.min_signal_rate_mcps > 0:
        status[det & (nsig / frame_s < e.min_signal_rate_mcps * 1e6)] = STATUS_SIGNAL_TOO_LOW
    if e.max_sigma_m > 0:
        status[det & (sigma_m > e.max_sigma_m)] = STATUS_SIGMA_TOO_HIGH
    status[det & r["edge"]] = STATUS_TARGET_CONSISTENCY

    # strongest first; empty slots last
    order = np.argsort(np.where(det, -nsig, np.inf), axis=1, kind="stable")

    def take(a):
        return np.take_along_axis(a, order, axis=1)

    det_o = take(det)
    integration_s = histogram.cycles * t.bin_width_s  # armed time per bin, for rates per bin

    def zero(a):
        return np.where(det_o, a, 0.0).astype(np.float32).reshape(lead + (K,))

    spads = histogram.spads
    b = r["b"]
    return Targets(
        distance_m=zero(take(dist)),
        opl_m=zero(take(opl)),
        range_sigma_m=zero(take(sigma_m)),
        signal_counts=zero(take(nsig)),
        signal_rate_hz=zero(take(nsig) / frame_s),
        signal_per_spad_kcps=zero(take(nsig) / frame_s / spads / 1e3),
        peak_width_s=zero(take(r["width"])),
        status=take(status).reshape(lead + (K,)),
        nb_target_detected=det_o.sum(axis=1).astype(np.uint8).reshape(lead),
        background_per_bin=b.astype(np.float32).reshape(lead),
        ambient_rate_hz=(b / integration_s).astype(np.float32).reshape(lead),
        ambient_per_spad_kcps=(b / integration_s / spads / 1e3).astype(np.float32).reshape(lead),
        coates_applied=corrected.reshape(lead),
    )


class _Grid:
    """Time axis, IRF kernel and padded windows shared by the steps of one chunk."""

    def __init__(self, n, start_s, dt, sigma_s, fwhm_s, e):
        self.n, self.dt, self.sigma_s, self.start_s = n, dt, sigma_s, start_s
        self.sb = sigma_s / dt  # IRF sigma in bins
        self.hw = max(1, int(math.ceil(3.0 * self.sb)))  # detection half window, bins
        self.P = int(math.ceil(6.0 * self.sb)) + 3  # padding, bins
        self.sep_s = e.min_separation_s if e.min_separation_s > 0 else fwhm_s
        self.edges_p = start_s + dt * (np.arange(n + 2 * self.P + 1) - self.P)
        self.t_lo, self.t_hi = start_s, start_s + n * dt
        self.centres = start_s + dt * (np.arange(n) + 0.5)
        self.kernel = irf_kernel(self.sb, self.hw)
        self.excl = max(self.hw, int(math.ceil(self.sep_s / dt))) + 1
        self.win = _Windows(self.edges_p, self.P, n, dt, self.t_lo, self.t_hi)


def _estimate_chunk(
    y, var_scale, start_s, dt, sigma_s, fwhm_s, e, K, fit_iterations, quiet_var_cap=2.0, noise=_POISSON
):
    """Core of :func:`estimate_targets` on a (Z, n) block of Poisson-scale counts (or APD
    waveform samples, with their ``noise`` model). quiet_var_cap: largest variance inflation of a
    Coates-corrected bin that enters the background's first guess.

    Work near a target is done on gathered windows of a zero-padded copy of the histogram so the
    cost is O(Z K window), not O(Z K n), which matters for rotating LiDARs (tens of thousands of
    beams x hundreds of bins)."""
    g = _Grid(y.shape[1], start_s, dt, sigma_s, fwhm_s, e)
    b0, b, m0 = _background(y, var_scale, g, e, quiet_var_cap, noise)
    mu, nsig, det = _detect(y, var_scale, b0, b, m0, g, e, K, noise)
    mu, nsig, crb_var = _refine(y, var_scale, b, mu, nsig, det, g, fit_iterations, noise)
    width, merged = _widths(y, var_scale, b, mu, nsig, det, g, e, noise)
    # the fit integrates the IRF over the bins that exist, so a peak whose +-3 sigma window is cut
    # by the histogram's start or end is still measured; only a peak that sits in the first or
    # last bin (or was clipped there because it lies outside) leaves (mu, N) unconstrained
    edge = det & ((mu - g.t_lo < dt) | (g.t_hi - mu < dt))
    return {
        "mu": mu,
        "nsig": nsig,
        "width": np.where(det, width, 0.0),
        "sigma": np.sqrt(np.where(det, np.maximum(crb_var, 0.0), 0.0)),
        "edge": edge,
        "det": det,
        "b": b,
        "merged_flag": merged,
    }


def _background(y, var_scale, g: _Grid, e, quiet_var_cap, noise: _Noise):
    """Background per bin: a first guess b0 (median), then the mean of the bins farther than the
    exclusion distance from any bin where the matched filter is significant (one pass of C-speed
    filters), per zone so that a zone's estimate does not depend on the other zones of its batch.
    Returns (b0, b, matched filter of y - b0)."""
    Z, n = y.shape
    kernel, excl = g.kernel, g.excl
    piled_z = var_scale.max(axis=1) > 1.0
    piled = bool(piled_z.any())
    # a first guess only (refined below): the median of every 4th bin is as good, 4x cheaper
    b0 = np.empty(Z)
    plain = ~piled_z
    if plain.any():
        b0[plain] = np.median(y[plain, :: 4 if n >= 64 else 1], axis=1)
    if piled:
        # Coates-corrected zones: late bins (few armed trials) are noisy, so the first guess is the
        # median of the bins still at least half armed (var_scale <= 2), away from the strongest
        # peak: a strong near peak can fill every half-armed bin, and its median would be taken for
        # the background. Where too few such bins remain, the bins with at least 2% (and 200) of
        # the trials armed (var_scale <= quiet_var_cap) are used instead, then all bins.
        yp, vp = y[piled_z], var_scale[piled_z]
        ipk = np.argmax(matched_filter(yp, kernel), axis=1)
        off_peak = np.abs(np.arange(n)[None, :] - ipk[:, None]) > excl
        keep = (vp <= 2.0) & off_peak
        few = keep.sum(axis=1) < 8
        if few.any():
            keep[few] = (vp[few] <= quiet_var_cap) & off_peak[few]
            few &= keep.sum(axis=1) < 8
            keep[few] = True
        b0[piled_z] = _masked_median(yp, keep)
    m = matched_filter(y - b0[:, None], kernel)
    nvar = noise.noise_floor(b0)[:, None] * (kernel**2).sum() * (var_scale if piled else 1.0)
    significant = (m > e.detection_k * np.sqrt(nvar)).view(np.uint8)
    strong = maximum_filter1d(significant, size=2 * excl + 1, axis=1) > 0
    if piled:  # inverse-variance weighted mean of the quiet bins (weights 1 in Poisson zones)
        wq = np.where(strong, 0.0, 1.0 / var_scale)
        use = wq.sum(axis=1)
        enough = use > np.where(piled_z, 0.05 * n, n // 8)
        b = np.where(enough, (wq * y).sum(axis=1) / np.maximum(use, 1e-12), b0)
    else:
        use = n - strong.sum(axis=1)
        b = np.where(use > n // 8, np.where(strong, 0.0, y).sum(axis=1) / np.maximum(use, 1), b0)
    # the filter of y - b is m + (b0 - b) * (filter of ones): a constant except within hw bins of
    # the edges, and a constant changes neither argmax nor local maxima, so correct the edges only
    hw = g.hw
    edge_gain = matched_filter(np.ones((1, n)), kernel)[0] - kernel.sum()
    m[:, :hw] += (b0 - b)[:, None] * edge_gain[None, :hw]
    m[:, n - hw :] += (b0 - b)[:, None] * edge_gain[None, n - hw :]
    return b0, b, m


def _detect(y, var_scale, b0, b, m0, g: _Grid, e, K, noise: _Noise):
    """Sequential detection, strongest first, each found target's model subtracted before the
    next search: returns (mu, nsig, det), (Z, K) centroid starts for the fit."""
    Z, n = y.shape
    P, hw, win, kernel, sigma_s = g.P, g.hw, g.win, g.kernel, g.sigma_s
    rows = np.arange(Z)
    piled = bool(var_scale.max() > 1.0)
    mu = np.zeros((Z, K))
    nsig = np.zeros((Z, K))
    det = np.zeros((Z, K), dtype=bool)
    resid_p = np.zeros((Z, n + 2 * P))
    resid_p[:, P : P + n] = y - b[:, None]
    local_max = None
    if piled:
        var_p = np.ones((Z, n + 2 * P))
        var_p[:, P : P + n] = var_scale
    for k in range(K):
        if k == 0:
            idx = np.argmax(m0, axis=1)
            ok = np.ones(Z, dtype=bool)
        else:
            if local_max is None:  # later targets must be peaks of their own, not lobes of a broad one
                pad = np.pad(m0, ((0, 0), (1, 1)), constant_values=-np.inf)
                local_max = (m0 >= pad[:, :-2]) & (m0 >= pad[:, 2:])
            m = matched_filter(resid_p[:, P : P + n], kernel)
            allowed = local_max.copy()
            for j in range(k):
                allowed &= ~(det[:, j, None] & (np.abs(g.centres[None, :] - mu[:, j, None]) < g.sep_s))
            idx = np.argmax(np.where(allowed, m, -np.inf), axis=1)
            ok = allowed[rows, idx]
        widx = (idx + P)[:, None] + np.arange(-hw, hw + 1)[None, :]  # padded indices, always inside
        excess = resid_p[rows[:, None], widx].sum(axis=1)
        # background variance in the window; Coates-corrected bins are noisier (var_scale > 1, one
        # raw count there weighs var_scale): test in raw-count units, at least one count of noise
        vs = var_p[rows[:, None], widx] * win.valid_p[widx] if piled else win.valid_p[widx]
        vs_mean = np.maximum(vs.sum(axis=1) / np.maximum(win.valid_p[widx].sum(axis=1), 1.0), 1.0)
        bw = np.maximum((noise.excess * b + noise.read) * vs.sum(axis=1), vs_mean * noise.noise_floor(0.0))
        found = ok & (excess > e.detection_k * np.sqrt(np.maximum(bw, 1.0)))
        found &= excess / vs_mean >= e.min_signal_counts
        mu_k, n_k = win.centroid(resid_p, g.centres[idx], 2.0 * sigma_s, sigma_s)
        mu[:, k] = np.where(found, mu_k, 0.0)
        nsig[:, k] = np.where(found, n_k, 0.0)
        det[:, k] = found & (n_k > 0)
        if k + 1 < K:
            win.subtract_model(resid_p, mu[:, k], np.where(det[:, k], nsig[:, k], 0.0), sigma_s)
    return mu, nsig, det


def _refine(y, var_scale, b, mu, nsig, det, g: _Grid, fit_iterations, noise: _Noise):
    """Maximum-likelihood refinement (Fisher scoring), batched over every (zone, target) at once:
    zones where a target lies closer than 10 sigma to another are fitted jointly on the whole
    histogram; isolated targets (those zones' included) in a +-5 sigma window each, with the 2x2
    Fisher system in closed form. Returns (mu, nsig, Cramer-Rao variance of mu)."""
    Z, K = mu.shape
    n, dt, sigma_s = g.n, g.dt, g.sigma_s
    mu, nsig = mu.copy(), nsig.copy()
    close = np.zeros((Z, K), dtype=bool)
    for k in range(K):
        for j in range(K):
            if j != k:
                close[:, k] |= det[:, j] & (np.abs(mu[:, k] - mu[:, j]) < 10.0 * sigma_s)
    close &= det
    crb_var = np.zeros((Z, K))
    joint = close.any(axis=1)
    fit = dict(sigma=sigma_s, iterations=fit_iterations, t_lo=g.t_lo, t_hi=g.t_hi, noise=noise)
    if np.any(joint):
        edges_full = g.start_s + dt * np.arange(n + 1)
        mj, aj, vj = _joint_fit(
            y[joint], var_scale[joint], edges_full[None, :], np.ones((1, n)), b[joint],
            mu[joint], nsig[joint], det[joint], **fit,
        )  # fmt: skip
        mu[joint], nsig[joint], crb_var[joint] = mj, aj, vj
    single = det & ~close
    if np.any(single):
        zi, ki = np.nonzero(single)
        R = int(math.ceil(5.0 * g.sb)) + 1
        i0 = g.win.start_index(mu[zi, ki], R)
        yw, vw, edges_w, valid = g.win.gather(y, var_scale, i0, 2 * R + 1, rows=zi)
        ms, as_, vs = _joint_fit(
            yw, vw, edges_w, valid, b[zi], mu[zi, ki, None], nsig[zi, ki, None],
            np.ones((zi.size, 1), dtype=bool), **fit,
        )  # fmt: skip
        mu[zi, ki], nsig[zi, ki], crb_var[zi, ki] = ms[:, 0], as_[:, 0], vs[:, 0]
    return mu, nsig, crb_var


def _widths(y, var_scale, b, mu, nsig, det, g: _Grid, e, noise: _Noise):
    """Second moment of each target's peak (the histogram minus the other targets) and the
    merged / large-pulse flag: (width (Z, K) seconds, merged (Z, K) bool)."""
    Z, K = mu.shape
    dt, sigma_s = g.dt, g.sigma_s
    width = np.zeros((Z, K))
    merged = np.zeros((Z, K), dtype=bool)
    half_w = 4.0 * sigma_s
    R = int(math.ceil(half_w / dt)) + 2
    expect = _truncated_var(sigma_s, half_w) + dt * dt / 12.0
    thresh = max((e.merge_width_ratio**2 - 1.0) * expect, 0.0)
    for k in range(K):
        i0 = g.win.start_index(mu[:, k], R)
        yw, vw, edges_w, valid = g.win.gather(y, var_scale, i0, 2 * R + 1)
        lo_w, hi_w = edges_w[:, :-1], edges_w[:, 1:]
        others = np.zeros_like(yw)
        for j in range(K):
            if j != k:
                others += _bin_model(mu[:, j], np.where(det[:, j], nsig[:, j], 0.0), edges_w, sigma_s)
        r_k = (yw - b[:, None] - others) * valid
        c_w = 0.5 * (lo_w + hi_w)
        overlap = np.minimum(hi_w, (mu[:, k] + half_w)[:, None]) - np.maximum(
            lo_w,
            (mu[:, k] - half_w)[:, None],
        )
        wts = np.clip(overlap, 0.0, None) / dt * valid
        d2 = (c_w - mu[:, k, None]) ** 2
        s0 = (wts * r_k).sum(axis=1)
        s2 = (wts * r_k * d2).sum(axis=1)
        with np.errstate(divide="ignore", invalid="ignore"):
            m2 = np.where(s0 > 0, s2 / s0, 0.0)
            var_y = noise.var(r_k + b[:, None]) * vw
            se = np.sqrt((wts**2 * var_y * (d2 - m2[:, None]) ** 2).sum(axis=1)) / np.maximum(s0, 1e-9)
        width[:, k] = np.sqrt(np.maximum(m2, 0.0))
        merged[:, k] = det[:, k] & (m2 - expect > thresh) & (m2 - expect > 3.0 * se)
    return width, merged


class _Windows:
    """Gather windows of bins around per-zone times from a zero-padded histogram."""

    def __init__(self, edges_p, P, n, dt, t_lo, t_hi):
        self.edges_p, self.P, self.n, self.dt, self.t_lo, self.t_hi = edges_p, P, n, dt, t_lo, t_hi
        self.valid_p = np.zeros(n + 2 * P)
        self.valid_p[P : P + n] = 1.0

    def start_index(self, mu, R):
        """Padded index of the first bin of a (2R+1)-bin window centred on the bin holding mu."""
        c = np.floor((np.clip(mu, self.t_lo, self.t_hi) - self.edges_p[0]) / self.dt).astype(np.int64)
        return np.clip(c - R, 0, self.n + 2 * self.P - (2 * R + 1))

    def gather(self, y, var_scale, i0, W, rows=None):
        """Windows (M, W) of rows ``rows`` (default all) of y and var_scale (unpadded (Z, n)),
        with their bin edges (M, W + 1) and validity (M, W; 0 in the padding)."""
        P, n = self.P, self.n
        idx = i0[:, None] + np.arange(W)[None, :]
        inner = np.clip(idx - P, 0, n - 1)
        rows = (np.arange(idx.shape[0]) if rows is None else np.asarray(rows))[:, None]
        valid = self.valid_p[idx]
        return (
            y[rows, inner] * valid,
            np.where(valid > 0, var_scale[rows, inner], 1.0),
            self.edges_p[i0[:, None] + np.arange(W + 1)[None, :]],
            valid,
        )

    def centroid(self, resid_p, mu, half, sigma_s, iterations=3):
        """Iterated centroid of resid_p (Z, n + 2P) within +-half of mu, fractional edge bins.
        Returns (mu, N): N is the window excess divided by the IRF mass within +-half."""
        R = int(math.ceil(half / self.dt)) + 2
        rows = np.arange(resid_p.shape[0])[:, None]
        mu = np.array(mu, dtype=float)
        for it in range(iterations + 1):
            idx = self.start_index(mu, R)[:, None] + np.arange(2 * R + 1)[None, :]
            r = resid_p[rows, idx]
            lo, hi = self.edges_p[idx], self.edges_p[idx + 1]
            wts = np.clip(
                np.minimum(hi, (mu + half)[:, None]) - np.maximum(lo, (mu - half)[:, None]), 0.0, None
            )
            wts = wts / self.dt * self.valid_p[idx]
            s0 = (wts * r).sum(axis=1)
            if it == iterations:
                break
            s1 = (wts * r * 0.5 * (lo + hi)).sum(axis=1)
            with np.errstate(divide="ignore", invalid="ignore"):
                mu = np.clip(np.where(s0 > 0, s1 / s0, mu), self.t_lo, self.t_hi)
        frac = 2.0 * ndtr(half / sigma_s) - 1.0
        return mu, s0 / frac

    def subtract_model(self, resid_p, mu, amp, sigma_s):
        """resid_p -= amp * IRF(mu) over +-6 sigma (in place)."""
        R = self.P - 1
        i0 = self.start_index(mu, R)
        idx = i0[:, None] + np.arange(2 * R + 1)[None, :]
        rows = np.arange(resid_p.shape[0])[:, None]
        edges = self.edges_p[i0[:, None] + np.arange(2 * R + 2)[None, :]]
        model = _bin_model(mu, amp, edges, sigma_s) * self.valid_p[idx]
        resid_p[rows, idx] -= model  # indices within a row are distinct


def _joint_fit(y, var_scale, edges, valid, b, mu, amp, det, sigma, iterations, t_lo, t_hi, noise=_POISSON):
    """Poisson maximum-likelihood fit of K Gaussian-IRF targets over a fixed background b:
    m_i = b + sum_k A_k (Phi((hi_i - mu_k)/s) - Phi((lo_i - mu_k)/s)), by Fisher scoring
    (Gauss-Newton weighted by 1 / (m_i * var_scale_i); var_scale > 1 where Coates' correction
    inflates the variance), batched over all M fits at once. y, var_scale (M, B); edges
    (M or 1, B + 1) bin edges (bins outside the histogram have valid 0, so a window cut by the
    histogram's start or end is fitted with the truncated IRF); valid (M or 1, B); mu, amp, det
    (M, K). Returns (mu, A, var_mu) with var_mu the Cramer-Rao bound [I^-1]_{mu mu},
    I = J^T diag(1 / var) J, at the solution."""
    M, K = mu.shape
    if K == 1 and np.all(det):
        return _single_fit(y, var_scale, edges, valid, b, mu, amp, sigma, iterations, t_lo, t_hi, noise)
    e3 = edges[:, None, :]
    mu = mu.copy()
    amp = np.where(det, np.maximum(amp, 1.0), 0.0)
    eye = np.eye(2 * K)[None]
    det2 = np.concatenate([det, det], axis=1)
    var_mu = np.zeros((M, K))
    for it in range(iterations + 1):
        z = (e3 - mu[..., None]) / sigma  # (M, K, B + 1): one CDF / PDF evaluation per edge
        cdf = ndtr(z)
        pdf = np.exp(-0.5 * z * z) * (1.0 / (_SQRT_2PI * sigma))
        h = cdf[..., 1:] - cdf[..., :-1]  # (M, K, B)
        dh = pdf[..., :-1] - pdf[..., 1:]  # d h / d mu
        a = np.where(det, amp, 0.0)
        model = b[:, None] + np.einsum("mk,mkb->mb", a, h)
        w = valid / (noise.var(model) * var_scale)
        J = np.concatenate([h, a[..., None] * dh], axis=1) * det2[..., None]
        JW = J * w[:, None, :]
        H = np.einsum("mpb,mqb->mpq", JW, J) + eye * (~det2)[:, :, None]
        if it == iterations:
            try:
                Hinv = np.linalg.inv(H)
            except np.linalg.LinAlgError:
                Hinv = np.linalg.pinv(H)
            var_mu = np.diagonal(Hinv, axis1=1, axis2=2)[:, K:]
            break
        g = np.einsum("mpb,mb->mp", JW, y - model)
        damped = H + 1e-3 * eye * np.diagonal(H, axis1=1, axis2=2)[:, :, None] + 1e-12 * eye
        step = np.linalg.solve(damped, g[..., None])[..., 0]
        step = np.where(det2, step, 0.0)
        mu = np.clip(mu + np.clip(step[:, K:], -sigma, sigma), t_lo, t_hi)
        amp = np.maximum(amp + step[:, :K], 1e-3)
    return mu, np.where(det, amp, 0.0), var_mu


def _single_fit(y, var_scale, edges, valid, b, mu, amp, sigma, iterations, t_lo, t_hi, noise=_POISSON):
    """:func:`_joint_fit` for one target per row (the common case: every isolated target of a
    frame in one batch), with the 2x2 Fisher system solved in closed form. Same iteration and
    damping; a row stops iterating once its steps fall below 1e-7 sigma and 1e-7 of its amplitude
    (the remaining steps would move it by less), so only unconverged rows cost time."""
    mu = mu[:, 0].copy()
    amp = np.maximum(amp[:, 0], 1.0)
    inv_var = valid / var_scale
    if inv_var.shape[0] != mu.shape[0]:
        inv_var = np.broadcast_to(inv_var, y.shape)
    edges = np.broadcast_to(edges, (y.shape[0], edges.shape[-1]))
    norm = 1.0 / (_SQRT_2PI * sigma)
    b = np.asarray(b, dtype=float)

    def fisher(rows, m, a):
        z = (edges[rows] - m[:, None]) / sigma  # (M, B + 1): one CDF / PDF evaluation per edge
        cdf = ndtr(z)
        pdf = np.exp(-0.5 * z * z) * norm
        h = cdf[:, 1:] - cdf[:, :-1]
        j1 = a[:, None] * (pdf[:, :-1] - pdf[:, 1:])
        model = b[rows, None] + a[:, None] * h
        w = inv_var[rows] / noise.var(model)
        wh, wj = w * h, w * j1
        return wh, wj, model, (wh * h).sum(axis=1), (wh * j1).sum(axis=1), (wj * j1).sum(axis=1)

    active = np.arange(mu.size)
    for _ in range(iterations):
        if active.size == 0:
            break
        m, a = mu[active], amp[active]
        wh, wj, model, h00, h01, h11 = fisher(active, m, a)
        r = y[active] - model
        g0 = (wh * r).sum(axis=1)
        g1 = (wj * r).sum(axis=1)
        a00 = h00 * (1.0 + 1e-3) + 1e-12
        a11 = h11 * (1.0 + 1e-3) + 1e-12
        with np.errstate(divide="ignore", invalid="ignore"):
            dnm = a00 * a11 - h01 * h01
            s_amp = np.where(dnm != 0, (a11 * g0 - h01 * g1) / dnm, 0.0)
            s_mu = np.where(dnm != 0, (a00 * g1 - h01 * g0) / dnm, 0.0)
        mu[active] = np.clip(m + np.clip(s_mu, -sigma, sigma), t_lo, t_hi)
        amp[active] = np.maximum(a + s_amp, 1e-3)
        moving = (np.abs(s_mu) > 1e-7 * sigma) | (np.abs(s_amp) > 1e-7 * a)
        active = active[moving]
    _, _, _, h00, h01, h11 = fisher(np.arange(mu.size), mu, amp)
    with np.errstate(divide="ignore", invalid="ignore"):
        dnm = h00 * h11 - h01 * h01
        var_mu = np.where(dnm > 0, h00 / dnm, 0.0)
    return mu[:, None], amp[:, None], var_mu[:, None]
