"""``ray`` mode: direct ray casting of every footprint sub-ray with its radiometric return.

For each sub-ray from the receiver: first hit p (normal n, BSDF f), shadow test to the laser at
l, return L = f(w_l, w_rx) cos(theta_l) * I(w) / |p - l|^2 (Mitsuba's ``bsdf.eval`` includes the
cosine), at optical path |p - rx| + |p - l|. With ``specular_bounce`` a first hit on a delta BSDF
(mirror, glass) is followed once: the surface seen in the mirror returns through it, with the
laser taken as co-located for the folded path (OPL = 2 (t1 + t2)). No interreflection otherwise:
that is what ``transient`` mode is for. Same units as :mod:`.transient` (m^-2 per J emitted).
"""

from __future__ import annotations

from dataclasses import dataclass

import drjit as dr
import mitsuba as mi
import numpy as np

from .geometry import Footprints, LaserPattern
from .laser import intensity
from .transient import TimeBins, footprint_rays, per_footprint


@dataclass(frozen=True)
class RayReturns:
    """One entry per sub-ray."""

    footprint: np.ndarray
    """(M,) int64 footprint index of each sub-ray."""
    opl_m: np.ndarray
    """(M,) float64 optical path length receiver -> surface -> laser, metres (0 where no hit)."""
    energy: np.ndarray
    """(M,) float64 returned energy, m^-2 of aperture per J emitted (0 where no return)."""
    range_m: np.ndarray
    """(M,) float64 receiver-to-first-hit distance along the sub-ray, metres (0 = no hit)."""
    reflectance: np.ndarray
    """(M,) float64 diffuse reflectance of the first hit (BSDF's eval_diffuse_reflectance), 0..1."""
    count: int
    """Number of footprints."""


def ray_returns(
    scene: mi.Scene,
    footprints: Footprints,
    world_from_sensor: np.ndarray,
    world_from_laser: np.ndarray,
    pattern: LaserPattern,
    sub: int = 4,
    spp: int = 1,
    specular_bounce: bool = True,
    seed: int = 0,
    laser_radius_m: float = 1.5e-3,
) -> RayReturns:
    """First-return (plus optional specular bounce) radiometric returns of every sub-ray.

    ``scene`` should not contain the laser disk (it is evaluated analytically here). With
    ``specular_bounce``, a bounced ray that passes within ``laser_radius_m`` of the laser before
    hitting anything sees the aperture itself (a mirror facing the sensor shows it its own laser):
    that return is the aperture's radiance I / (A cos) at OPL t1 + distance to the laser.
    """
    sampler = mi.load_dict({"type": "independent"})
    ray, weight, _pos, n = footprint_rays(footprints, world_from_sensor, sub, spp, sampler, seed)
    # the laser's pose reaches the kernel as per-footprint arrays, like the receiver's
    # (footprint_rays): as literals it would make every frame compile the kernel anew
    lm = np.asarray(world_from_laser, dtype=np.float64)

    def every_footprint(kind, vector):
        return per_footprint(kind, np.repeat(vector[None], footprints.count, axis=0), n)

    l_pos = every_footprint(mi.Point3f, lm[:3, 3])
    lax = [every_footprint(mi.Vector3f, lm[:3, k]) for k in range(3)]
    ctx = mi.BSDFContext()

    def direct(si: mi.SurfaceInteraction3f, active: mi.Bool):
        to_l = l_pos - si.p
        dist = dr.norm(to_l)
        w_l = to_l / dist
        shadow = si.spawn_ray_to(l_pos)
        active = active & ~scene.ray_test(shadow, active)
        emit_dir = -w_l
        local = mi.Vector3f(dr.dot(emit_dir, lax[0]), dr.dot(emit_dir, lax[1]), dr.dot(emit_dir, lax[2]))
        bsdf = si.bsdf()
        fcos = bsdf.eval(ctx, si, si.to_local(w_l), active)
        value = mi.Float(fcos[0]) * intensity(pattern, local) / (dist * dist)
        return dr.select(active, value, 0.0), dist

    with dr.suspend_grad():
        si = scene.ray_intersect(ray)
        hit = si.is_valid()
        e1, dist_l = direct(si, hit)
        opl = dr.select(hit, si.t + dist_l, 0.0)
        rng = dr.select(hit, si.t, 0.0)
        energy = e1
        if specular_bounce:
            bsdf = si.bsdf()
            delta = hit & mi.has_flag(bsdf.flags(), mi.BSDFFlags.Delta)
            bs, bw = bsdf.sample(ctx, si, sampler.next_1d(delta), sampler.next_2d(delta), delta)
            ray2 = si.spawn_ray(si.to_world(bs.wo))
            si2 = scene.ray_intersect(ray2, delta)
            hit2 = delta & si2.is_valid()
            t_fold = si.t + si2.t
            # Folded path, laser taken as co-located: light returns along the same bounce.
            emit_local = mi.Vector3f(dr.dot(ray.d, lax[0]), dr.dot(ray.d, lax[1]), dr.dot(ray.d, lax[2]))
            fcos2 = si2.bsdf().eval(ctx, si2, si2.wi, hit2)
            thr = mi.Float(bw[0])
            e2 = thr * thr * mi.Float(fcos2[0]) * intensity(pattern, emit_local) / (t_fold * t_fold)
            energy = dr.select(hit2, e2, energy)
            opl = dr.select(hit2, 2.0 * t_fold, opl)
            # the bounced ray may look straight into the laser's exit aperture
            t_star = dr.dot(l_pos - ray2.o, ray2.d)
            miss = dr.norm(ray2.o + t_star * ray2.d - l_pos)
            emit = -ray2.d
            emit_l = mi.Vector3f(dr.dot(emit, lax[0]), dr.dot(emit, lax[1]), dr.dot(emit, lax[2]))
            sees = delta & (t_star > 0) & (miss <= laser_radius_m) & (~si2.is_valid() | (si2.t > t_star))
            sees &= emit_l.z > 1e-6
            area = float(np.pi * laser_radius_m**2)
            e_ap = thr * intensity(pattern, emit_l) / (area * dr.maximum(emit_l.z, 1e-6))
            energy = dr.select(sees, e_ap, energy)
            opl = dr.select(sees, si.t + t_star, opl)
        energy = energy * weight
        refl = dr.select(hit, mi.Float(si.bsdf().eval_diffuse_reflectance(si, hit)[0]), 0.0)
        dr.eval(energy, opl, rng, n, refl)
    return RayReturns(
        footprint=np.asarray(n.numpy(), dtype=np.int64),
        opl_m=np.asarray(opl.numpy(), dtype=np.float64),
        energy=np.asarray(energy.numpy(), dtype=np.float64),
        range_m=np.asarray(rng.numpy(), dtype=np.float64),
        reflectance=np.clip(np.asarray(refl.numpy(), dtype=np.float64), 0.0, 1.0),
        count=footprints.count,
    )


def first_hits(
    scene: mi.Scene,
    footprints: Footprints,
    world_from_sensor: np.ndarray,
    sub: int = 4,
    spp: int = 1,
    seed: int = 0,
) -> tuple[np.ndarray, np.ndarray]:
    """What the surfaces are, without the radiometry: (M,) float64 receiver-to-first-hit distance
    along every footprint sub-ray (metres, 0 = no hit) and (M,) diffuse reflectance of that hit
    (0..1), for the same rays as :func:`ray_returns` (same ``sub``, ``spp`` and ``seed``), whose
    ``range_m`` and ``reflectance`` they equal.

    The transient mode needs only these (hit fraction, first range, the reflectance that scales
    the ambient light): one intersection and one reflectance lookup per ray compile to a kernel a
    fraction of :func:`ray_returns`' size, which has shadow rays, BSDF evaluation and the specular
    bounce. Each frame's scene compiles its kernels anew (Dr.Jit bakes the scene's layout into
    them), so a smaller kernel is most of what this saves."""
    sampler = mi.load_dict({"type": "independent"})
    ray, _weight, _pos, _n = footprint_rays(footprints, world_from_sensor, sub, spp, sampler, seed)
    with dr.suspend_grad():
        si = scene.ray_intersect(ray)
        hit = si.is_valid()
        rng = dr.select(hit, si.t, 0.0)
        refl = dr.select(hit, mi.Float(si.bsdf().eval_diffuse_reflectance(si, hit)[0]), 0.0)
        dr.eval(rng, refl)
    return (
        np.asarray(rng.numpy(), dtype=np.float64),
        np.clip(np.asarray(refl.numpy(), dtype=np.float64), 0.0, 1.0),
    )


def footprint_radiance(
    scene: mi.Scene,
    footprints: Footprints,
    world_from_sensor: np.ndarray,
    sub: int = 4,
    spp: int = 4,
    max_depth: int = 3,
    seed: int = 0,
) -> np.ndarray:
    """(N,) steady-state radiance each footprint sees from the scene's own emitters, averaged with
    the receiver weight cos dOmega (units of the scene's emitters, e.g. W m^-2 sr^-1 nm^-1): the
    ambient light. Mitsuba's ``path`` integrator; ``max_depth`` 3 = direct light plus one bounce."""
    integrator = mi.load_dict({"type": "path", "max_depth": int(max_depth), "hide_emitters": False})
    sampler = mi.load_dict({"type": "independent"})
    ray, weight, _pos, n = footprint_rays(footprints, world_from_sensor, sub, spp, sampler, seed + 7919)
    with dr.suspend_grad():
        L, _valid, _aov = integrator.sample(scene, sampler, ray)
        acc = dr.zeros(mi.Float, footprints.count)
        wsum = dr.zeros(mi.Float, footprints.count)
        dr.scatter_reduce(dr.ReduceOp.Add, acc, mi.Float(L[0]) * weight, n)
        dr.scatter_reduce(dr.ReduceOp.Add, wsum, weight, n)
        dr.eval(acc, wsum)
    a, w = acc.numpy().astype(np.float64), wsum.numpy().astype(np.float64)
    return np.where(w > 0, a / np.maximum(w, 1e-30), 0.0)


def bin_returns(returns: RayReturns, bins: TimeBins, grid_shape: tuple[int, int]) -> np.ndarray:
    """Bin ray returns into (rows, cols, T) histograms (m^-2 per J) with linear (tent) weights
    between the two nearest bin centres, which keeps each return's energy and its mean arrival
    time exactly (a box would quantise arrival times to +-half a bin)."""
    rows, cols = grid_shape
    if rows * cols != returns.count:
        raise ValueError(f"grid_shape {grid_shape} does not hold {returns.count} footprints")
    x = (returns.opl_m - bins.start_opl_m) / bins.width_opl_m - 0.5  # in units of bin centres
    k0 = np.floor(x).astype(np.int64)
    frac = x - k0
    idx, wts = [], []
    for k, w in ((k0, 1.0 - frac), (k0 + 1, frac)):
        ok = (returns.energy > 0) & (k >= 0) & (k < bins.count)
        idx.append(returns.footprint[ok] * bins.count + k[ok])
        wts.append((returns.energy * w)[ok])
    hist = np.bincount(np.concatenate(idx), weights=np.concatenate(wts), minlength=returns.count * bins.count)
    return hist.reshape(rows, cols, bins.count)
