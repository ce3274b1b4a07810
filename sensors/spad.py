"""SPAD dToF histogram physics in plain numpy: impulse response, photon budget, counting.

Chain (docs/sensors.md "SPAD physics" has the equations)::

    transient T_j (radiance per unit emitter intensity, m^-2, per OPL bin j; from the adapter)
      -> signal s_i = kappa * sum_j M_ij T_j       expected signal detections per bin per cycle
      -> flux   r_i = s_i + b                      b = (ambient rate + dark rate) * bin width
      -> counts N_i over L cycles                  Poisson (low flux) or first-photon pile-up /
                                                   dead time (sequential binomial, exact)
      -> Coates' estimate r_hat_i                  undoes pile-up before estimation

Adapter contract (what sensors/mitsuba hands to :func:`signal_photons`): ``transient[..., j]`` is
the radiance arriving at the receiver with optical path length in ``[start_opl_m + j w,
start_opl_m + (j + 1) w)`` (w = transient bin width in OPL metres), in W m^-2 sr^-1, averaged
(mean, not sum) over the zone's / dot's / beam's footprint, for an emitter of radiant intensity
1 W/sr that is uniform over the illuminated solid angle (whole FoV for flash sensors, one dot or
beam cone otherwise). Its unit is therefore m^-2 (radiance per unit intensity). A Lambertian plane
of reflectance rho at range r, incidence theta, seen by a co-located emitter, gives
sum_j T_j = rho cos(theta) / (pi r^2) in the bin holding OPL 2r. Ray mode hands per-sub-ray
(opl_m, amplitude) pairs with the same unit to :func:`signal_from_returns`.

Flux unit everywhere below: expected detections per bin per laser cycle for the whole zone
(summed over its SPADs, PDE included). Pile-up acts per SPAD: each of the zone's ``spads`` SPADs
sees flux / spads (a uniform zone), and their histograms add up, which is the same as
``spads * cycles`` independent first-photon trials.
"""

from __future__ import annotations

import functools
import math
from dataclasses import dataclass

import numpy as np
from scipy.special import log_ndtr, ndtr

from frameio.units import C_M_S
from sensors.preset import SensorPreset, Timing

_SQRT_2PI = math.sqrt(2.0 * math.pi)


def fwhm_to_sigma(fwhm):
    """Gaussian standard deviation from its full width at half maximum (same unit)."""
    return np.asarray(fwhm) / (2.0 * math.sqrt(2.0 * math.log(2.0)))


# ---------------------------------------------------------------------------------------------
# impulse response


def irf_cdf(x_s, timing: Timing, sigma_s: float | None = None) -> np.ndarray:
    """CDF of the simulated impulse response at x seconds after a delta arrival: the Gaussian
    core Phi(x / s) mixed with a fraction f = timing.pulse_tail_fraction of an exponentially
    modified Gaussian (core convolved with exp(-t / tau) / tau, tau = timing.pulse_tail_s)::

        F(x) = Phi(x/s) - f exp(s^2 / (2 tau^2) - x / tau) Phi(x/s - s/tau)

    (the second term evaluated in log space so it never overflows). s = timing.irf_sigma_s."""
    sigma = timing.irf_sigma_s if sigma_s is None else float(sigma_s)
    x = np.asarray(x_s, dtype=float)
    core = ndtr(x / sigma)
    f, tau = timing.pulse_tail_fraction, timing.pulse_tail_s
    if f <= 0.0 or tau <= 0.0:
        return core
    z = x / sigma - sigma / tau
    tail = np.exp(np.minimum(sigma * sigma / (2.0 * tau * tau) - x / tau + log_ndtr(z), 0.0))
    return core - f * tail


def irf_has_tail(timing: Timing) -> bool:
    """True when the simulated IRF has an exponential tail (it then differs from the nominal
    Gaussian the estimator uses)."""
    return timing.pulse_tail_fraction > 0.0 and timing.pulse_tail_s > 0.0


def impulse_response(arrival_time_s, timing: Timing, sigma_s: float | None = None) -> np.ndarray:
    """Bin-integrated impulse response for delta arrivals (the simulated one, tail included).

    arrival_time_s: (...) seconds after the pulse peak (OPL / c). Returns (..., n_bins): the
    fraction of a return's detections that fall in each bin, exactly F(t_{i+1} - t) - F(t_i - t)
    with F = :func:`irf_cdf` (Phi((t_{i+1} - t) / sigma) - Phi((t_i - t) / sigma) without a tail)."""
    edges = timing.bin_edges_s()
    t = np.asarray(arrival_time_s, dtype=float)[..., None]
    cdf = irf_cdf(edges - t, timing, sigma_s)
    return np.diff(cdf, axis=-1)


def _phi_antiderivative(x: np.ndarray) -> np.ndarray:
    """G(x) = x Phi(x) + phi(x), the antiderivative of the standard normal CDF."""
    return x * ndtr(x) + np.exp(-0.5 * x * x) / _SQRT_2PI


def transient_to_bins_matrix(
    timing: Timing,
    start_opl_m: float,
    bin_width_opl_m: float,
    n_transient_bins: int,
    sigma_s: float | None = None,
) -> np.ndarray:
    """Matrix M (n_bins, n_transient_bins): energy in transient bin j (spread uniformly over its
    OPL interval, which is what a box-filtered transient film records) convolved with the Gaussian
    IRF and integrated over histogram bin i, exactly (closed form through G = x Phi + phi)::

        M_ij = sigma / (b_j - a_j) [G((d_i - a_j)/s) - G((d_i - b_j)/s) - G((c_i - a_j)/s) + G((c_i - b_j)/s)]

    with [a_j, b_j) the transient bin in seconds and [c_i, d_i) the histogram bin. Columns sum to
    the fraction of the return inside the histogram window (1 well inside it)."""
    if not (bin_width_opl_m > 0.0) or n_transient_bins < 1:
        raise ValueError(
            f"transient bin_width_opl_m = {bin_width_opl_m!r}, n_transient_bins = "
            f"{n_transient_bins!r}: need a positive width and at least one bin"
        )
    return _transient_matrix_cached(
        timing,
        float(start_opl_m),
        float(bin_width_opl_m),
        int(n_transient_bins),
        timing.irf_sigma_s if sigma_s is None else float(sigma_s),
    )


@functools.lru_cache(maxsize=16)
def _transient_matrix_cached(timing: Timing, start_opl_m, bin_width_opl_m, n_transient_bins, sigma):
    a = (start_opl_m + bin_width_opl_m * np.arange(n_transient_bins)) / C_M_S
    b = a + bin_width_opl_m / C_M_S
    edges = timing.bin_edges_s()
    c, d = edges[:-1, None], edges[1:, None]
    if irf_has_tail(timing):
        # the tailed IRF has no closed-form box average: a 16-point midpoint rule over each
        # transient bin (the bin is < 1/4 of the IRF width, so this is exact to ~1e-5)
        M = np.zeros((timing.n_bins, n_transient_bins))
        for q in (np.arange(16) + 0.5) / 16:
            t = a + q * (b - a)
            M += np.diff(irf_cdf(edges[:, None] - t[None, :], timing, sigma), axis=0)
        M /= 16
    else:
        G = _phi_antiderivative
        M = G((d - a) / sigma) - G((d - b) / sigma) - G((c - a) / sigma) + G((c - b) / sigma)
        M = M * (sigma / (b - a))
    M = np.clip(M, 0.0, 1.0)
    M.flags.writeable = False  # shared by the cache
    return M


# ---------------------------------------------------------------------------------------------
# photon budget


def _zone_cos(preset: SensorPreset) -> np.ndarray | float:
    g = preset.geometry
    if g.kind == "flash":
        return g.zone_directions()[..., 2]
    return 1.0


def flash_profile(preset: SensorPreset) -> np.ndarray | float:
    """Flash intensity in each zone's direction relative to a uniform-per-sr flash of the same
    energy, (zones_y, zones_x): w(theta) Omega_illum / sum_z w(theta_z) Omega_z with
    w = cos(theta)^-p (geometry.flash_profile_exponent); 1.0 for p = 0, dots and beams."""
    g = preset.geometry
    if g.kind != "flash" or g.flash_profile_exponent == 0.0:
        return 1.0
    w = g.zone_directions()[..., 2] ** (-g.flash_profile_exponent)
    omega = g.zone_solid_angle_sr()
    return w * omega.sum() / (w * omega).sum()


def receiver_gain(preset: SensorPreset) -> np.ndarray | float:
    """Receiver collection in each zone relative to a pinhole receiver's etendue
    A cos(theta) Omega_zone, (zones_y, zones_x): cos(theta_zone)^(q - 4) with
    q = geometry.receiver_cos_power (1 on the axis); 1.0 for q = 4, dots and beams. It scales the
    signal and the ambient of a zone alike."""
    g = preset.geometry
    if g.kind != "flash" or g.receiver_cos_power == 4.0:
        return 1.0
    return g.zone_directions()[..., 2] ** (g.receiver_cos_power - 4.0)


def photons_per_unit_transient(preset: SensorPreset) -> np.ndarray:
    """kappa: expected detected photons per laser cycle per unit transient (m^-2).

    kappa = (E_pulse / Omega_illum) * A_aperture cos(theta_zone) * Omega_zone * eta_optics * PDE
            / (h c / lambda)

    E_pulse / Omega_illum is the pulse's radiant intensity (J/sr) that replaces the renderer's
    1 W/sr emitter; A cos(theta) Omega_zone is the receiver etendue of the zone. Returns an array
    (zones_y, zones_x) (flash zones differ by solid angle and aperture foreshortening; dots and
    beams share one value)."""
    g, b = preset.geometry, preset.budget
    intensity_j_sr = b.pulse_energy_j / g.illuminated_solid_angle_sr() * flash_profile(preset)
    etendue = b.aperture_area_m2 * _zone_cos(preset) * g.zone_solid_angle_sr() * receiver_gain(preset)
    return intensity_j_sr * etendue * b.optics_efficiency * b.pde / b.photon_energy_j


def _broadcast_zone_array(values: np.ndarray, lead_shape: tuple[int, ...], what: str) -> np.ndarray:
    """Fit a per-zone (zones_y, zones_x) array to a transient's leading shape."""
    values = np.asarray(values, dtype=float)
    if values.ndim == 0 or np.all(values == values.flat[0]):
        return np.full(lead_shape, float(values.flat[0])) if lead_shape else np.asarray(values.flat[0])
    if lead_shape[-values.ndim :] == values.shape:
        return np.broadcast_to(values, lead_shape)
    if lead_shape[-1:] == (values.size,):
        return np.broadcast_to(values.reshape(-1), lead_shape)
    raise ValueError(f"{what}: leading shape {lead_shape} does not match the preset's zones {values.shape}")


def signal_photons(
    transient: np.ndarray,
    preset: SensorPreset,
    start_opl_m: float,
    bin_width_opl_m: float,
    kappa: np.ndarray | float | None = None,
) -> np.ndarray:
    """Expected signal detections per histogram bin per laser cycle, (..., n_bins).

    transient: (..., T) radiance per unit emitter intensity (module docstring), leading shape
    (zones_y, zones_x), (n_zones,) or anything when kappa is given / uniform. Non-negative."""
    transient = np.asarray(transient, dtype=float)
    if transient.ndim < 1:
        raise ValueError("transient: needs a trailing time axis")
    if np.any(transient < 0) or not np.all(np.isfinite(transient)):
        raise ValueError("transient: values must be finite and >= 0 (radiance per unit intensity, m^-2)")
    M = transient_to_bins_matrix(preset.timing, start_opl_m, bin_width_opl_m, transient.shape[-1])
    k = photons_per_unit_transient(preset) if kappa is None else kappa
    k = _broadcast_zone_array(k, transient.shape[:-1], "transient")
    return (transient @ M.T) * np.asarray(k)[..., None]


def signal_from_returns(
    opl_m: np.ndarray,
    amplitude: np.ndarray,
    preset: SensorPreset,
    kappa: np.ndarray | float | None = None,
) -> np.ndarray:
    """Ray-mode signal: discrete returns (..., S) (OPL in metres, amplitude = radiance per unit
    intensity, e.g. f_r cos(theta) / r^2, m^-2) averaged over the S sub-rays of each footprint ->
    expected signal detections per bin per cycle (..., n_bins). amplitude 0 marks a miss."""
    opl = np.asarray(opl_m, dtype=float)
    amp = np.asarray(amplitude, dtype=float)
    if opl.shape != amp.shape:
        raise ValueError(f"opl_m {opl.shape} and amplitude {amp.shape} must have the same shape")
    if np.any(amp < 0):
        raise ValueError("amplitude: must be >= 0")
    mean = _returns_to_bins(opl / C_M_S, amp, preset.timing) / opl.shape[-1]
    k = photons_per_unit_transient(preset) if kappa is None else kappa
    k = _broadcast_zone_array(k, opl.shape[:-1], "opl_m")
    return mean * np.asarray(k)[..., None]


def _returns_to_bins(t_s: np.ndarray, amp: np.ndarray, timing: Timing) -> np.ndarray:
    """sum_s amp_s * impulse_response(t_s) over the last axis, (..., n_bins), evaluated only within
    +-6 sigma of each return (the rest is < 1e-9 of it): one CDF evaluation per window edge, and
    one bincount into a histogram padded by the window so no index needs masking."""
    n, dt, sigma = timing.n_bins, timing.bin_width_s, timing.irf_sigma_s
    lead = t_s.shape[:-1]
    Z = int(np.prod(lead)) if lead else 1
    R = int(math.ceil(6.0 * sigma / dt)) + 1
    Rt = int(math.ceil(12.0 * timing.pulse_tail_s / dt)) if irf_has_tail(timing) else 0  # exp(-12) tail
    a = amp.reshape(Z, -1)
    hit = a > 0
    t = np.where(hit, t_s.reshape(Z, -1), timing.start_s)  # misses may carry inf / nan path lengths
    # returns far outside the window only need their (zero) tails: clamp their window start so the
    # padded index stays in range; their bins beyond the histogram are dropped with the padding
    pad = 2 * R + 2 + Rt
    c = np.clip(np.floor((t - timing.start_s) / dt).astype(np.int64), -R - 1 - Rt, n + R)
    lo = timing.start_s + (c[..., None] + np.arange(-R, R + Rt + 2)) * dt  # (Z, S, 2R + Rt + 2) edges
    cdf = irf_cdf(lo - t[..., None], timing)
    vals = np.where(hit[..., None], a[..., None] * (cdf[..., 1:] - cdf[..., :-1]), 0.0)
    stride = n + 2 * pad
    idx = (np.arange(Z)[:, None, None] * stride + pad) + c[..., None] + np.arange(-R, R + Rt + 1)
    out = np.bincount(idx.ravel(), weights=vals.ravel(), minlength=Z * stride).reshape(Z, stride)
    return out[:, pad : pad + n].reshape(lead + (n,))


def lambertian_amplitude(reflectance, cos_incidence, range_m) -> np.ndarray:
    """Radiance per unit emitter intensity returned by a Lambertian surface, m^-2:
    rho cos(theta) / (pi r^2) (co-located emitter and receiver)."""
    r = np.asarray(range_m, dtype=float)
    return np.asarray(reflectance, dtype=float) * np.clip(cos_incidence, 0.0, 1.0) / (math.pi * r * r)


def ambient_rate_from_radiance_hz(preset: SensorPreset, radiance_w_m2_sr) -> np.ndarray:
    """Detected ambient photon rate per zone, Hz, from the in-band ambient radiance seen by each
    zone (W m^-2 sr^-1): L A cos(theta) Omega_rx eta PDE / (h c / lambda), Omega_rx the solid
    angle the receiver channel collects from (:meth:`Geometry.receiver_solid_angle_sr`: the zone;
    a dot's whole grid cell; a rotating channel's receiver field of view)."""
    g, b = preset.geometry, preset.budget
    L = np.asarray(radiance_w_m2_sr, dtype=float)
    if np.any(L < 0):
        raise ValueError("radiance_w_m2_sr: must be >= 0")
    cos = g.zone_directions()[..., 2] if g.kind != "rotating" else 1.0
    etendue = b.aperture_area_m2 * cos * g.receiver_solid_angle_sr() * receiver_gain(preset)
    per_zone = etendue * b.optics_efficiency * b.pde / b.photon_energy_j
    return L * _broadcast_zone_array(per_zone, L.shape, "radiance_w_m2_sr") if L.ndim else L * per_zone


def ambient_rate_hz(preset: SensorPreset, nir_irradiance_w_m2, reflectance) -> np.ndarray:
    """Detected ambient photon rate per zone, Hz, for a Lambertian surface of NIR reflectance rho
    under in-band NIR irradiance E (W/m^2 within the receiver's filter): radiance rho E / pi.
    Independent of range: the footprint grows as r^2 while the solid angle per area falls as 1/r^2."""
    E = np.asarray(nir_irradiance_w_m2, dtype=float)
    rho = np.asarray(reflectance, dtype=float)
    if np.any(E < 0):
        raise ValueError("nir_irradiance_w_m2: must be >= 0")
    if np.any((rho < 0) | (rho > 1)):
        raise ValueError("reflectance: must be in [0, 1]")
    return ambient_rate_from_radiance_hz(preset, rho * E / math.pi)


def background_per_bin(preset: SensorPreset, ambient_rate_hz=0.0) -> np.ndarray:
    """Expected background detections per bin per cycle per zone: (ambient + dark) * bin width.
    ambient_rate_hz already includes PDE (from :func:`ambient_rate_hz`); dark counts add
    dark_count_rate_hz for each of the zone's SPADs."""
    b = preset.budget
    rate = np.asarray(ambient_rate_hz, dtype=float) + b.dark_count_rate_hz * b.spads_per_zone
    return rate * preset.timing.bin_width_s


# ---------------------------------------------------------------------------------------------
# counting


@dataclass(frozen=True)
class Histogram:
    """Photon-count histograms of many zones, with what is needed to invert them."""

    counts: np.ndarray
    """(..., n_bins) int64 detections per bin summed over cycles and the zone's SPADs."""
    cycles: int
    """Laser cycles accumulated (L), >= 1."""
    spads: int
    """SPADs summed per zone, >= 1."""
    dead_time_bins: int
    """Whole bins a SPAD stays blind after the detecting bin; >= n_bins means first-photon only."""
    pileup: np.ndarray
    """(...) bool: True where the counts were drawn with the pile-up (first-photon / dead-time)
    model, False where with the low-flux Poisson model."""
    bin_width_s: float
    """Bin width, seconds."""
    start_s: float = 0.0
    """Leading edge of bin 0 after the pulse peak, seconds."""
    dead_time_fraction: float = 0.0
    """Probability that a detection blinds one bin more than dead_time_bins (the dead time
    starts at the detection instant within its bin; see Timing.dead_time_bins), [0, 1)."""
    excess_noise_factor: float = 1.0
    """Linear-mode (APD) histograms: shot-noise variance multiplier F (1 for photon counts)."""
    read_noise_var: float = 0.0
    """Linear-mode histograms: additive noise variance per bin over the frame, photoelectrons^2
    (amplifier noise; 0 for photon counts)."""

    @property
    def linear(self) -> bool:
        """True for an analog (APD) waveform in photoelectron units rather than photon counts."""
        return self.excess_noise_factor != 1.0 or self.read_noise_var > 0.0

    @property
    def n_bins(self) -> int:
        return self.counts.shape[-1]

    @property
    def trials(self) -> int:
        """Independent first-photon trials per zone: cycles * spads."""
        return self.cycles * self.spads

    def armed_trials(self, counts: np.ndarray | None = None) -> np.ndarray:
        """Trials (SPAD-cycles) still armed at each bin, (..., n_bins), given ``counts`` counted
        like these (their cycles, SPADs and dead time; default these counts): A_i = n L -
        sum_{j<i} N_j + (1 - f) sum_{j <= i-d-1} N_j + f sum_{j <= i-d-2} N_j, f the dead-time
        fraction (first-photon: n L - sum_{j<i} N_j)."""
        counts = self.counts if counts is None else counts
        return _armed_trials(counts, self.trials, self.dead_time_bins, self.dead_time_fraction)


def _dead_bins(n_bins: int, dead_time_bins: int | None) -> int:
    """Whole bins a SPAD stays blind after a detection: ``dead_time_bins``, or ``n_bins`` (blind
    for the rest of the cycle: first-photon) when it is None."""
    return n_bins if dead_time_bins is None else int(dead_time_bins)


def detections_per_cycle_per_spad(flux: np.ndarray, spads: int = 1) -> np.ndarray:
    """Probability that a SPAD detects at least one photon in the window per cycle, (...)."""
    return -np.expm1(-np.sum(np.asarray(flux, dtype=float), axis=-1) / spads)


def choose_pileup(
    flux: np.ndarray, spads: int = 1, mode: str = "auto", threshold: float = 0.05
) -> np.ndarray:
    """Per zone, whether the pile-up model applies: 'pileup' -> all, 'poisson' -> none, 'auto' ->
    where detections per cycle per SPAD exceed ``threshold`` (about 5%: below it pile-up biases
    the peak by less than a few percent of the IRF)."""
    lead = np.shape(flux)[:-1]
    if mode == "pileup":
        return np.ones(lead, dtype=bool)
    if mode == "poisson":
        return np.zeros(lead, dtype=bool)
    if mode != "auto":
        raise ValueError(f"mode = {mode!r}: must be 'auto', 'poisson' or 'pileup'")
    return detections_per_cycle_per_spad(flux, spads) > threshold


def _alive_recursion(q: np.ndarray, dead_bins: int, trials, draw=None, frac: float = 0.0) -> np.ndarray:
    """Shared recursion of the pile-up model: A_i = A_{i-1} - D_{i-1} + S_{i-1-d} + (D - S)_{i-2-d}
    (a detection at bin j blinds the SPAD for bins j+1..j+d, or j+1..j+d+1 for the share ``frac``
    of detections late enough in their bin that the dead time ends after the edge of bin j+d+1;
    S = the others). With ``draw`` (a numpy Generator) returns sampled D (S drawn binomially);
    without, the expected D (a real-valued chain)."""
    n_bins = q.shape[-1]
    D = np.zeros(q.shape, dtype=np.int64 if draw is not None else float)
    S = D if frac == 0.0 else np.zeros_like(D)  # detections that recover after d bins
    A = np.broadcast_to(np.asarray(trials, dtype=D.dtype), q.shape[:-1]).copy()
    recover = dead_bins < n_bins
    for i in range(n_bins):
        if i > 0:
            A = A - D[..., i - 1]
            if recover and i - 1 - dead_bins >= 0:
                A = A + S[..., i - 1 - dead_bins]
            if recover and frac > 0.0 and i - 2 - dead_bins >= 0:
                A = A + (D[..., i - 2 - dead_bins] - S[..., i - 2 - dead_bins])
        D[..., i] = draw.binomial(A, q[..., i]) if draw is not None else A * q[..., i]
        if frac > 0.0:
            S[..., i] = draw.binomial(D[..., i], 1.0 - frac) if draw is not None else (1.0 - frac) * D[..., i]
    return D


def expected_counts(
    flux: np.ndarray,
    cycles: int,
    spads: int = 1,
    dead_time_bins: int | None = None,
    pileup: bool | np.ndarray = True,
    dead_time_fraction: float = 0.0,
) -> np.ndarray:
    """Mean counts (..., n_bins). Poisson model: L r_i. Pile-up model: n L a_i q_i with
    q_i = 1 - exp(-r_i / n), a_i the probability a SPAD is armed at bin i (first-photon:
    a_i = prod_{j<i} (1 - q_j))."""
    flux = np.asarray(flux, dtype=float)
    n_bins = flux.shape[-1]
    dead = _dead_bins(n_bins, dead_time_bins)
    poisson = cycles * flux
    q = -np.expm1(-flux / spads)
    piled = _alive_recursion(q, dead, float(cycles * spads), frac=dead_time_fraction)
    mask = np.broadcast_to(np.asarray(pileup, dtype=bool), flux.shape[:-1])[..., None]
    return np.where(mask, piled, poisson)


def simulate_counts(
    flux: np.ndarray,
    cycles: int,
    rng: np.random.Generator,
    *,
    spads: int = 1,
    dead_time_bins: int | None = None,
    mode: str = "auto",
    pileup_threshold: float = 0.05,
    bin_width_s: float = 1.0,
    start_s: float = 0.0,
    dead_time_fraction: float = 0.0,
) -> Histogram:
    """Draw photon-count histograms.

    flux: (..., n_bins) expected detections per bin per cycle per zone (signal + background).
    Low flux: N_i ~ Poisson(L r_i), bins independent. Pile-up: each of the n L trials (n SPADs x
    L cycles) detects at most one photon until it re-arms d bins later; drawn exactly with
    sequential binomials D_i ~ Binomial(A_i, q_i) over the armed trials A_i, which for
    d >= n_bins is the multinomial Multinomial(n L, p), p_i = q_i prod_{j<i} (1 - q_j)."""
    if not isinstance(rng, np.random.Generator):
        raise TypeError("rng: pass a numpy.random.Generator (no global RNG)")
    flux = np.asarray(flux, dtype=float)
    if flux.ndim < 1:
        raise ValueError("flux: needs a trailing bin axis")
    if np.any(flux < 0) or not np.all(np.isfinite(flux)):
        raise ValueError("flux: must be finite and >= 0 (detections per bin per cycle)")
    if int(cycles) < 1 or int(spads) < 1:
        raise ValueError(f"cycles = {cycles!r}, spads = {spads!r}: both must be >= 1")
    n_bins = flux.shape[-1]
    dead = _dead_bins(n_bins, dead_time_bins)
    pileup = choose_pileup(flux, spads, mode, pileup_threshold)
    low = ~pileup
    if not np.any(pileup):  # fast paths: no boolean gathers of big arrays
        counts = rng.poisson(cycles * flux).astype(np.int64, copy=False)
    elif not np.any(low):
        q = -np.expm1(-flux / spads)
        counts = _alive_recursion(q, dead, cycles * spads, draw=rng, frac=dead_time_fraction)
    else:
        counts = np.zeros(flux.shape, dtype=np.int64)
        counts[low] = rng.poisson(cycles * flux[low])
        q = -np.expm1(-flux[pileup] / spads)
        counts[pileup] = _alive_recursion(q, dead, cycles * spads, draw=rng, frac=dead_time_fraction)
    return Histogram(
        counts=counts,
        cycles=int(cycles),
        spads=int(spads),
        dead_time_bins=dead,
        pileup=np.asarray(pileup),
        bin_width_s=float(bin_width_s),
        start_s=float(start_s),
        dead_time_fraction=float(dead_time_fraction) if dead < n_bins else 0.0,
    )


_LINEAR_BLOCK_VALUES = 262_144
"""Waveform samples per block in :func:`simulate_linear` (1 MiB of float32 per temporary)."""


def simulate_linear(
    flux: np.ndarray,
    cycles: int,
    rng: np.random.Generator,
    *,
    excess_noise_factor: float,
    amplifier_noise_pe: float,
    bin_width_s: float = 1.0,
    start_s: float = 0.0,
) -> Histogram:
    """Linear-mode APD waveform summed over ``cycles`` pulses, in photoelectrons per bin.

    Per bin the photoelectrons are Poisson with mean L r_i; the avalanche gain multiplies each by
    a random gain of mean M and second moment F M^2, and the amplifier adds Gaussian noise of
    sigma_amp (input-referred: photoelectrons rms per sample per pulse). Divided by M, the sample
    is drawn as N(L r_i, F L r_i + L sigma_amp^2) (the Gaussian limit of the compound Poisson;
    the waveform is not an integer and can be negative). No pile-up: an APD is not blinded."""
    if not isinstance(rng, np.random.Generator):
        raise TypeError("rng: pass a numpy.random.Generator (no global RNG)")
    flux = np.asarray(flux, dtype=float)
    if np.any(flux < 0) or not np.all(np.isfinite(flux)):
        raise ValueError("flux: must be finite and >= 0 (photoelectrons per bin per pulse)")
    # float32, in place and in blocks of rows that stay in cache: a VLP-16 turn is 28800 beams x
    # 400 samples. The generator fills the blocks in order, so the draws equal one whole draw.
    read_var = cycles * float(amplifier_noise_pe) ** 2
    rows = flux.reshape(-1, flux.shape[-1]) if flux.ndim > 1 else flux.reshape(1, -1)
    y = np.empty(rows.shape, dtype=np.float32)
    block = max(1, _LINEAR_BLOCK_VALUES // max(rows.shape[1], 1))
    for i in range(0, rows.shape[0], block):
        mean = rows[i : i + block].astype(np.float32)
        if cycles != 1:
            mean *= np.float32(cycles)
        sd = mean * np.float32(excess_noise_factor)
        sd += np.float32(read_var)
        np.sqrt(sd, out=sd)
        out = y[i : i + block]
        rng.standard_normal(out.shape, dtype=np.float32, out=out)
        out *= sd
        out += mean
    y = y.reshape(flux.shape)
    return Histogram(
        counts=y,
        cycles=int(cycles),
        spads=1,
        dead_time_bins=flux.shape[-1],
        pileup=np.zeros(flux.shape[:-1], dtype=bool),
        bin_width_s=float(bin_width_s),
        start_s=float(start_s),
        excess_noise_factor=float(excess_noise_factor),
        read_noise_var=float(read_var),
    )


def simulate_histogram(
    preset: SensorPreset, flux: np.ndarray, rng: np.random.Generator, mode: str | None = None
) -> Histogram:
    """:func:`simulate_counts` with the preset's cycles, SPADs, dead time and counting mode
    (:func:`simulate_linear` for a linear-mode APD detector)."""
    t, e, det = preset.timing, preset.estimation, preset.detector
    if det.kind == "apd":
        return simulate_linear(
            flux,
            t.cycles_per_frame,
            rng,
            excess_noise_factor=det.excess_noise_factor,
            amplifier_noise_pe=det.amplifier_noise_pe,
            bin_width_s=t.bin_width_s,
            start_s=t.start_s,
        )
    return simulate_counts(
        flux,
        t.cycles_per_frame,
        rng,
        spads=preset.budget.spads_per_zone,
        dead_time_bins=t.dead_time_bins,
        mode=mode or e.counting,
        pileup_threshold=e.pileup_threshold,
        bin_width_s=t.bin_width_s,
        start_s=t.start_s,
        dead_time_fraction=t.dead_time_fraction,
    )


def simulate(
    preset: SensorPreset,
    rng: np.random.Generator,
    *,
    transient: np.ndarray | None = None,
    start_opl_m: float = 0.0,
    bin_width_opl_m: float | None = None,
    signal: np.ndarray | None = None,
    ambient_rate_hz=0.0,
    mode: str | None = None,
    zone_offsets: np.ndarray | None = None,
) -> tuple[Histogram, np.ndarray]:
    """Transient (or precomputed expected signal per bin per cycle) + ambient -> histograms.

    The signal passes through :func:`device_signal` (this unit's zone offsets, range walk and
    cover-glass crosstalk); ``zone_offsets`` (metres, broadcast to the leading shape) gives the
    zone offsets of a subset of zones explicitly. Returns (histogram, flux) where flux
    (..., n_bins) is the expected per-cycle flux that was counted (signal + ambient + dark)."""
    if (transient is None) == (signal is None):
        raise ValueError("simulate: pass exactly one of transient= or signal=")
    if transient is not None:
        if bin_width_opl_m is None:
            bin_width_opl_m = C_M_S * preset.timing.bin_width_s
        signal = signal_photons(transient, preset, start_opl_m, bin_width_opl_m)
    signal = device_signal(np.asarray(signal, dtype=float), preset, zone_offsets)
    bg = background_per_bin(preset, ambient_rate_hz)
    flux = signal + np.asarray(bg)[..., None] if np.ndim(bg) else signal + bg
    if preset.detector.kind == "spad" and preset.detector.dss_target_rate_mcps > 0:
        flux = flux * dss_fraction(preset, signal, ambient_rate_hz)[..., None]
    return simulate_histogram(preset, flux, rng, mode), flux


def dss_fraction(preset: SensorPreset, signal: np.ndarray, ambient_rate_hz=0.0) -> np.ndarray:
    """Share of a zone's SPADs that dynamic SPAD selection leaves on, (...) in (0, 1]:
    min(1, R / T), R = detector.dss_target_rate_mcps and T the zone's total detection rate with
    every SPAD on (signal sum x repetition rate + ambient + dark), Hz; 1 everywhere when DSS is off.

    ST's histogram-ranging firmware requests (target total rate) / (total rate per SPAD) effective
    SPADs (VL53L1 / VL53LX drivers, ``VL53L1_dynamic_zone_update``); with fewer SPADs a zone's
    signal and background both fall by this share. It is applied as an attenuation of the zone's
    flux with the SPAD count kept, so the zone totals that ranging depends on are exact while the
    per-SPAD flux (pile-up) is understated by the same share."""
    target_hz = preset.detector.dss_target_rate_mcps * 1e6
    sig = np.asarray(signal, dtype=float)
    if target_hz <= 0:
        return np.ones(sig.shape[:-1])
    b = preset.budget
    total = sig.sum(axis=-1) * preset.timing.repetition_rate_hz
    total = total + np.asarray(ambient_rate_hz, dtype=float) + b.dark_count_rate_hz * b.spads_per_zone
    return np.minimum(1.0, target_hz / np.maximum(total, 1e-300))


# ---------------------------------------------------------------------------------------------
# one unit's systematic errors (preset.device)


def zone_offsets_m(preset: SensorPreset) -> np.ndarray:
    """This unit's residual range offset per zone, (zones_y, zones_x) metres: Gaussian with sigma
    device.zone_offset_sigma_m (1 + corner_offset_gain rho^2), rho the zone centre's field radius
    relative to the corner's, drawn from device.offset_seed (the same unit every call). Rotating
    sensors and sigma 0: zeros."""
    d, g = preset.device, preset.geometry
    grid = (g.zones_y, g.zones_x)
    if d.zone_offset_sigma_m <= 0.0 or g.kind == "rotating":
        return np.zeros(grid)
    rng = np.random.default_rng(np.random.SeedSequence([int(d.offset_seed), 0x0FF5E7]))
    u = g.zone_directions()
    r2 = (u[..., 0] / u[..., 2]) ** 2 + (u[..., 1] / u[..., 2]) ** 2
    rho2 = r2 / r2.max() if r2.max() > 0 else r2
    return d.zone_offset_sigma_m * (1.0 + d.corner_offset_gain * rho2) * rng.standard_normal(grid)


def range_walk_m(preset: SensorPreset, signal_kcps_per_spad) -> np.ndarray:
    """Signal-dependent range walk, metres: device.range_walk_m_per_decade times the decades the
    signal rate per SPAD lies below device.range_walk_ref_kcps (clipped to +-3 decades); weak
    returns read long, strong ones short."""
    d = preset.device
    rate = np.maximum(np.asarray(signal_kcps_per_spad, dtype=float), 1e-9)
    if d.range_walk_m_per_decade <= 0.0:
        return np.zeros(rate.shape)
    return d.range_walk_m_per_decade * np.clip(np.log10(d.range_walk_ref_kcps / rate), -3.0, 3.0)


def _shift_bins(signal: np.ndarray, shift_bins: np.ndarray) -> np.ndarray:
    """Delay each row of signal (..., n) by a fractional number of bins (Fourier shift on a
    zero-padded copy: exact for the band-limited IRF-smoothed signal, no wrap-around)."""
    n = signal.shape[-1]
    m = 2 * n
    f = np.fft.rfftfreq(m)
    spec = np.fft.rfft(signal, n=m, axis=-1) * np.exp(-2j * np.pi * f * np.asarray(shift_bins)[..., None])
    return np.clip(np.fft.irfft(spec, n=m, axis=-1)[..., :n], 0.0, None)


def device_signal(signal: np.ndarray, preset: SensorPreset, zone_offsets=None) -> np.ndarray:
    """The expected signal (..., n_bins) as this unit detects it: every zone's return delayed by
    its zone offset (``zone_offsets`` in metres, broadcast to the leading shape; default
    :func:`zone_offsets_m` when the leading shape ends with the zone grid) and by the range walk
    of its own signal rate, plus cover-glass crosstalk. The estimator knows none of it."""
    d, t, g = preset.device, preset.timing, preset.geometry
    shift_m = np.zeros(signal.shape[:-1])
    grid = (g.zones_y, g.zones_x)
    if zone_offsets is not None:
        shift_m = shift_m + np.broadcast_to(np.asarray(zone_offsets, dtype=float), shift_m.shape)
    elif d.zone_offset_sigma_m > 0 and signal.shape[-3:-1] == grid:
        shift_m = shift_m + zone_offsets_m(preset)
    if d.range_walk_m_per_decade > 0:
        kcps = signal.sum(axis=-1) * t.repetition_rate_hz / preset.budget.spads_per_zone / 1e3
        shift_m = shift_m + range_walk_m(preset, kcps)
    if np.any(shift_m != 0):
        signal = _shift_bins(signal, 2.0 * shift_m / C_M_S / t.bin_width_s)
    if d.crosstalk_kcps_per_spad > 0:
        per_cycle = d.crosstalk_kcps_per_spad * 1e3 * preset.budget.spads_per_zone / t.repetition_rate_hz
        signal = signal + per_cycle * impulse_response(2.0 * d.cover_glass_distance_m / C_M_S, t)
    return signal


def _armed_trials(counts: np.ndarray, trials: float, dead: int, fraction: float) -> np.ndarray:
    """Trials (SPAD-cycles) still armed at each bin given the observed counts N, (..., n_bins):
    A_i = n L - sum_{j<i} N_j + (1 - f) sum_{j <= i-d-1} N_j + f sum_{j <= i-d-2} N_j (n L =
    ``trials``, d = ``dead`` bins, f = ``fraction``, the dead-time fraction; first-photon, d >=
    n_bins: n L - sum_{j<i} N_j)."""
    N = np.asarray(counts).astype(float)
    n_bins = N.shape[-1]
    cum = np.cumsum(N, axis=-1)
    before = np.concatenate([np.zeros(N.shape[:-1] + (1,)), cum[..., :-1]], axis=-1)  # sum_{j<i}
    if dead < n_bins:
        lag = np.zeros_like(before)
        lag[..., dead + 1 :] = cum[..., : n_bins - dead - 1]  # sum_{j <= i-d-1}
        if fraction > 0.0:
            lag2 = np.zeros_like(before)
            if dead + 2 < n_bins:
                lag2[..., dead + 2 :] = cum[..., : n_bins - dead - 2]
            lag = (1.0 - fraction) * lag + fraction * lag2
        return float(trials) - (before - lag)
    return float(trials) - before


def coates_correction(
    counts: np.ndarray,
    cycles: int,
    spads: int = 1,
    dead_time_bins: int | None = None,
    dead_time_fraction: float = 0.0,
) -> np.ndarray:
    """Coates' estimate of the per-cycle flux from pile-up-distorted counts, (..., n_bins).

    r_hat_i = -n ln(1 - N_i / A_i), A_i = n L - sum_{j=i-d}^{i-1} N_j the trials still armed at
    bin i (first-photon: n L - sum_{j<i} N_j). It is the maximum-likelihood flux per bin and the
    "log" in the log-matched filter. Bins with no armed trials give 0; a bin where every armed
    trial fired is clipped at N = A - 1/2."""
    N = np.asarray(counts).astype(float)
    dead = _dead_bins(N.shape[-1], dead_time_bins)
    return coates_from_armed(N, _armed_trials(N, cycles * spads, dead, dead_time_fraction), spads)


def coates_from_armed(counts: np.ndarray, armed: np.ndarray, spads: int = 1) -> np.ndarray:
    """:func:`coates_correction` given the armed trials A_i (from :meth:`Histogram.armed_trials`), so that a
    caller who also needs A_i (the estimator's variance weights) computes it once."""
    N = np.asarray(counts, dtype=float)
    with np.errstate(divide="ignore", invalid="ignore"):
        frac = np.where(armed > 0, np.minimum(N, armed - 0.5) / np.maximum(armed, 1e-300), 0.0)
        r = -spads * np.log1p(-np.clip(frac, 0.0, None))
    return np.where(armed > 0, r, 0.0)
