"""``transient`` mode: time-resolved returns of every footprint, rendered with mitransient.

Rays start at the receiver and go through ``sub x sub`` sub-pixels of every zone, dot or beam
footprint (``spp`` jittered samples each); mitransient's ``transient_path`` integrator traces them
(``max_depth`` >= 3 gives interreflections: multipath) and splats every path's contribution into
a ``transient_hdr_film`` at its optical path length (camera -> scene -> laser aperture). The
laser is the :mod:`~sensors.mitsuba.laser` disk. Sub-pixel transients are summed into footprint
histograms, so mixed pixels and multipath are what the light transport gives.

Units of the returned histograms: each bin holds the energy reaching 1 m^2 of receiver aperture
per joule of emitted pulse energy (m^-2), i.e. sum over sub-rays of L * cos(theta_rx) * dOmega.
Multiply by aperture area, pulse energy, optics efficiency and PDE / photon energy to get photons
(``sensors.spad`` does that). mitransient ignores its temporal filter: bins are a box and the IRF
is convolved afterwards.
"""

from __future__ import annotations

from dataclasses import dataclass

import drjit as dr
import mitsuba as mi
import numpy as np

from frameio.errors import ConfigError
from frameio.units import C_M_S

from .geometry import Footprints


@dataclass(frozen=True)
class TimeBins:
    """Histogram time axis."""

    count: int
    """Number of bins >= 1."""
    width_s: float
    """Bin width in seconds (> 0)."""
    start_s: float = 0.0
    """Time of the left edge of bin 0 after the laser fires, seconds (>= 0)."""

    def __post_init__(self):
        if int(self.count) != self.count or self.count < 1:
            raise ValueError(f"TimeBins.count must be an integer >= 1, got {self.count}")
        if not (np.isfinite(self.width_s) and self.width_s > 0):
            raise ValueError(f"TimeBins.width_s must be > 0, got {self.width_s}")
        if not (np.isfinite(self.start_s) and self.start_s >= 0):
            raise ValueError(f"TimeBins.start_s must be >= 0, got {self.start_s}")

    @property
    def width_opl_m(self) -> float:
        """Bin width in optical path length (metres)."""
        return self.width_s * C_M_S

    @property
    def start_opl_m(self) -> float:
        return self.start_s * C_M_S

    def centres_opl_m(self) -> np.ndarray:
        return self.start_opl_m + (np.arange(self.count) + 0.5) * self.width_opl_m


@dataclass(frozen=True)
class TransientResult:
    """Rendered returns of every footprint."""

    histogram: np.ndarray
    """(rows, cols, T) float64: returned energy per bin, m^-2 per J emitted (see module docstring)."""
    steady: np.ndarray
    """(rows, cols) float64: the same rays' total return over all path lengths (in and out of the
    time window), m^-2 per J; equals histogram.sum(-1) when the window holds every path."""
    sub_histogram: np.ndarray | None
    """(rows*sub, cols*sub, T) float32 per-sub-pixel transient (the film), or None when not kept."""
    bins: TimeBins
    """The time axis."""
    sub: int
    """Sub-pixels per footprint side."""
    spp: int
    """Samples per sub-pixel."""
    max_depth: int
    """Path depth used (-1 = unbounded)."""


def per_footprint(kind, rows: np.ndarray, index: mi.UInt32):
    """``rows`` (one per footprint: (N,) for ``mi.Float``, (N, 3) for a 3-vector ``kind``) as a
    Dr.Jit array read per ray at the rays' footprint ``index``: an input of the kernel, not a
    literal of its code, so that another pose runs the kernels compiled before. A one-element
    array is padded to two, since a kernel loads it as a scalar with an alignment that follows its
    memory (which changes the code now and then)."""
    rows = np.asarray(rows, dtype=np.float64)
    if len(rows) == 1:
        rows = np.concatenate([rows, rows])
    rows = np.ascontiguousarray(rows, dtype=np.float32)
    data = kind(rows) if rows.ndim == 1 else kind(rows[:, 0], rows[:, 1], rows[:, 2])
    return dr.gather(kind, data, index)


def footprint_rays(
    footprints: Footprints,
    world_from_sensor: np.ndarray,
    sub: int,
    spp: int,
    sampler: mi.Sampler,
    seed: int = 0,
):
    """Dr.Jit rays through every footprint: returns (ray, weight, film_pos, footprint_index).

    weight = dA (p.n)/|p|^3 * cos(theta_aperture) / spp per ray: the receiver-side measure, so
    sum(weight * L) integrates L cos dOmega over each footprint.
    """
    if sub < 1 or spp < 1:
        raise ValueError(f"sub and spp must be >= 1, got sub={sub}, spp={spp}")
    rows, cols = footprints.grid_shape
    per_fp = sub * sub * spp
    total = footprints.count * per_fp
    if total >= 2**31:
        raise ConfigError(
            f"{total} rays in one pass is too many (limit 2^31): lower the sub-pixels per side ({sub}) "
            f"or spp ({spp})"
        )
    sampler.seed(int(seed), total)
    idx = dr.arange(mi.UInt32, total)
    n = idx // per_fp
    rem = idx - n * per_fp
    s = rem // spp
    sy = s // sub
    sx = s - sy * sub

    # Every vector in world coordinates, rotated here in float64: the pose reaches the kernels as
    # per-footprint arrays, not as scalars, so the same scene seen from another pose runs the very
    # kernels it compiled before (Dr.Jit's cache is keyed by the code; a pose of literals changes
    # it, and so does a one-element array, which a kernel loads as a scalar with an alignment
    # that follows its memory: such arrays are padded to two entries).
    m = np.asarray(world_from_sensor, dtype=np.float64)
    rot, t = m[:3, :3], m[:3, 3]

    def gather3(a, to_world: bool = True):
        a = np.asarray(a, dtype=np.float64)
        return per_footprint(mi.Vector3f, a @ rot.T if to_world else a, n)

    def gather1(a):
        return per_footprint(mi.Float, a, n)

    anchor, au, av = gather3(footprints.anchor), gather3(footprints.axis_u), gather3(footprints.axis_v)
    normal, apn = gather3(footprints.normal), gather3(footprints.aperture_normal)
    hu, hv = gather1(footprints.half_u), gather1(footprints.half_v)
    jitter = sampler.next_2d()
    u = (2.0 * (mi.Float(sx) + jitter.x) / sub - 1.0) * hu
    v = (2.0 * (mi.Float(sy) + jitter.y) / sub - 1.0) * hv
    p = anchor + u * au + v * av  # from the receiver to the footprint point, world axes
    r = dr.norm(p)
    d_world = p / r
    h = dr.dot(anchor, normal)
    cos_ap = dr.maximum(dr.dot(d_world, apn), 0.0)
    weight = (4.0 * hu * hv / (sub * sub * spp)) * h / (r * r * r) * cos_ap
    offsets = np.zeros((footprints.count, 3)) if footprints.origin is None else footprints.origin @ rot.T
    origin = gather3(t[None, :] + offsets, to_world=False)
    ray = mi.Ray3f(mi.Point3f(origin), d_world)
    row = n // cols
    col = n - row * cols
    pos = mi.Vector2f(mi.Float(col * sub + sx) + 0.5, mi.Float(row * sub + sy) + 0.5)
    return ray, weight, pos, n


FILM_FLOATS_LIMIT = 1 << 25
"""Largest transient film rendered in one pass (floats: pixels x bins x channels); larger sensors
(spinning LiDARs with fine bins) are rendered in chunks of footprints."""


def _subset(fp: Footprints, idx: np.ndarray) -> Footprints:
    return Footprints(
        anchor=fp.anchor[idx],
        axis_u=fp.axis_u[idx],
        axis_v=fp.axis_v[idx],
        half_u=fp.half_u[idx],
        half_v=fp.half_v[idx],
        aperture_normal=fp.aperture_normal[idx],
        grid_shape=(1, len(idx)),
        kind=fp.kind,
        origin=None if fp.origin is None else fp.origin[idx],
    )


def render_transient(
    scene: mi.Scene,
    footprints: Footprints,
    world_from_sensor: np.ndarray,
    bins: TimeBins,
    sub: int = 4,
    spp: int = 16,
    max_depth: int = 4,
    seed: int = 0,
    keep_sub: bool = False,
    pass_through_vertices: int = 0,
) -> TransientResult:
    """Render the transient of every footprint of a sensor placed at ``world_from_sensor``.

    ``pass_through_vertices``: null-BSDF vertices every path crosses before reaching the scene (1
    when the receiver sits inside a spherical laser aperture); added to the integrator's depth so
    ``max_depth`` keeps its meaning.

    ``scene`` must contain the laser disk (:func:`sensors.mitsuba.rig.build_scene`). ``max_depth``
    counts vertices as in Mitsuba (2 = direct return only, >= 3 adds interreflections, -1 = no
    limit). ``seed`` makes runs reproducible. Films above :data:`FILM_FLOATS_LIMIT` are rendered
    in chunks of footprints (``keep_sub`` then raises: the full sub-pixel film would not fit).
    """
    if max_depth != -1 and max_depth < 2:
        raise ValueError(f"max_depth must be -1 or >= 2 (2 = direct return only), got {max_depth}")
    if sub < 1 or spp < 1:
        raise ValueError(f"sub and spp must be >= 1, got sub={sub}, spp={spp}")
    if pass_through_vertices < 0:
        raise ValueError(f"pass_through_vertices must be >= 0, got {pass_through_vertices}")
    if max_depth != -1:
        max_depth_eff = max_depth + int(pass_through_vertices)
    else:
        max_depth_eff = -1
    rows, cols = footprints.grid_shape
    per_fp = sub * sub * bins.count * 4  # up to 4 film channels (RGB + weight)
    if footprints.count * per_fp <= FILM_FLOATS_LIMIT:
        hist, steady, sub_hist = _render_pass(
            scene, footprints, world_from_sensor, bins, sub, spp, max_depth_eff, seed
        )
        hist = hist.reshape(rows, cols, bins.count)
    else:
        if keep_sub:
            raise ConfigError(
                f"keep_sub: the {rows * sub}x{cols * sub}x{bins.count} sub-pixel film is too large"
            )
        chunk = max(1, FILM_FLOATS_LIMIT // per_fp)
        hist = np.zeros((footprints.count, bins.count))
        steady = np.zeros(footprints.count)
        for k, i in enumerate(range(0, footprints.count, chunk)):
            idx = np.arange(i, min(footprints.count, i + chunk))
            h, st, _ = _render_pass(
                scene,
                _subset(footprints, idx),
                world_from_sensor,
                bins,
                sub,
                spp,
                max_depth_eff,
                seed + 1009 * k,
            )
            hist[idx], steady[idx] = h.reshape(len(idx), bins.count), st
        hist = hist.reshape(rows, cols, bins.count)
        sub_hist = None
    return TransientResult(
        histogram=hist,
        steady=steady.reshape(rows, cols),
        sub_histogram=sub_hist if keep_sub else None,
        bins=bins,
        sub=sub,
        spp=spp,
        max_depth=max_depth,
    )


def _render_pass(scene, footprints, world_from_sensor, bins, sub, spp, max_depth, seed):
    """One mitransient pass: (hist (N, T) float64 in footprint order, steady (N,), sub-pixel film)."""
    rows, cols = footprints.grid_shape
    film = mi.load_dict(
        {
            "type": "transient_hdr_film",
            "width": cols * sub,
            "height": rows * sub,
            "temporal_bins": int(bins.count),
            "bin_width_opl": float(bins.width_opl_m),
            "start_opl": float(bins.start_opl_m),
            "rfilter": {"type": "box"},
        }
    )
    film.prepare([])
    integrator = mi.load_dict(
        {"type": "transient_path", "max_depth": int(max_depth), "rr_depth": 64, "hide_emitters": True}
    )
    sampler = mi.load_dict({"type": "independent"})
    ray, weight, pos, n = footprint_rays(footprints, world_from_sensor, sub, spp, sampler, seed)
    # Time dither: the film bins path lengths into boxes, so a delta return lands in one bin and
    # reads as that bin's centre (a +-half-bin sawtooth in range, learnable by a network). Shifting
    # each ray's path lengths by its own uniform offset in [-w/2, w/2) makes the expected film the
    # delta spread linearly over the two nearest bin centres, whose mean is the exact arrival time.
    dither = (sampler.next_1d() - 0.5) * float(bins.width_opl_m)

    def add_transient(spec, distance, wavelengths, active, laser_x=None, laser_y=None):
        film.add_transient_data(pos, distance + dither, wavelengths, spec, weight, active)

    with dr.suspend_grad():
        L, _valid, _aovs, _state = integrator.sample(
            mode=dr.ADMode.Primal,
            scene=scene,
            sampler=sampler,
            ray=ray,
            depth=mi.UInt32(0),
            β=mi.Spectrum(1.0),
            δL=None,
            δaovs=None,
            state_in=None,
            active=mi.Bool(True),
            add_transient=add_transient,
            pos=pos,
        )
        steady = dr.zeros(mi.Float, footprints.count)
        dr.scatter_reduce(dr.ReduceOp.Add, steady, mi.Float(L[0]) * weight, n)
        tensor = film.develop_transient_(raw=False)
        dr.eval(tensor, steady)
    sub_hist = np.asarray(tensor.numpy(), dtype=np.float32)[..., 0]  # (rows*sub, cols*sub, T)
    hist = sub_hist.reshape(rows, sub, cols, sub, bins.count).sum(axis=(1, 3), dtype=np.float64)
    return hist.reshape(-1, bins.count), np.asarray(steady.numpy(), dtype=np.float64), sub_hist
