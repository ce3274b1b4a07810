"""Rotating dToF (Velodyne VLP-16/32-like LiDAR) scans simulated through the camera (paper 3.5).

A virtual sensor is placed near the camera (random offset and tilt). Its beams sit on elevation
rings ``lower + k * d_el`` and fire at azimuths ``phase + j * d_az`` in the sensor frame. Every
valid ground-truth pixel is back-projected to 3D and expressed in the sensor frame; a beam
returns the range of the nearest point inside its footprint (z-buffer in the sensor's angular
grid, so the sensor's own occlusions are respected). The measured point lies exactly on the
beam at that range (plus Gaussian range noise), is reprojected into the camera, and a second
z-buffer keeps the nearest return per pixel. Because the sensor is offset from the camera, the
pattern is line-structured and view dependent (beams can see past foreground edges, as in
KITTI).

Paper ranges (used by the `rotating` preset): horizontal resolution 0.33-2 deg, vertical
resolution 0.1-0.4 deg, vertical field of view within -30..30 deg, Gaussian noise standard
deviation up to 0.001 (interpreted here as relative range noise: 0.1% of the range, i.e. 1 cm at
10 m). Real VLP-16/32 sensors have the finer step horizontally (0.1-0.4 deg azimuth) and the
coarser one vertically (0.33-2 deg between rings); the `rotating_velodyne` preset uses those.
"""

from __future__ import annotations

import dataclasses

import numpy as np

from frameio.errors import ConfigError, FrameError
from sensors.imagespace._common import (
    check_drawn_ranges,
    drawn_range,
    normalised_rays,
    sample_range,
    scatter_min,
)
from sensors.imagespace.steps import Step


@dataclasses.dataclass(frozen=True)
class RotatingConfig:
    """Ranges the stochastic scan parameters are drawn from (each uniform in [min, max])."""

    azimuth_step_deg: tuple[float, float] = drawn_range((0.33, 2.0), lo=1e-3, hi=90.0)
    """Horizontal angular resolution (deg between firings on a ring). Paper: 0.33-2."""
    elevation_step_deg: tuple[float, float] = drawn_range((0.1, 0.4), lo=1e-3, hi=90.0)
    """Vertical angular resolution (deg between rings). Paper: 0.1-0.4."""
    fov_lower_deg: tuple[float, float] = drawn_range((-30.0, -10.0), lo=-89.0, hi=89.0)
    """Lowest ring elevation (deg, sensor frame, up positive). Paper: FoV within -30..30."""
    fov_upper_deg: tuple[float, float] = drawn_range((10.0, 30.0), lo=-89.0, hi=89.0)
    """Highest ring elevation (deg)."""
    range_noise_rel: tuple[float, float] = drawn_range((0.0, 0.001), lo=0.0)
    """Standard deviation of Gaussian range noise as a fraction of the range. Paper: up to 0.001."""
    offset_m: tuple[float, float, float] = (0.1, 0.2, 0.2)
    """Largest |offset| of the sensor from the camera centre along camera x, y, z (metres)."""
    tilt_deg: float = 5.0
    """Largest |pitch| and |roll| of the sensor's horizontal plane relative to the camera (deg)."""
    beam_halfwidth_px: float = 0.75
    """Beam footprint half-width in camera pixels (capped at half the angular step): the
    angular window within which a ground-truth point can answer a beam."""
    max_range_m: float = 120.0
    """Returns beyond this range are dropped (VLP-16: 100 m, VLP-32C: 200 m)."""

    def __post_init__(self):
        check_drawn_ranges(self)
        if self.fov_lower_deg[1] > self.fov_upper_deg[0]:
            raise ConfigError(
                f"fov_lower_deg {self.fov_lower_deg} overlaps fov_upper_deg {self.fov_upper_deg}"
            )
        if len(self.offset_m) != 3 or min(self.offset_m) < 0:
            raise ConfigError(f"offset_m must be 3 non-negative numbers, got {self.offset_m!r}")
        if not self.beam_halfwidth_px > 0:
            raise ConfigError(f"beam_halfwidth_px must be > 0, got {self.beam_halfwidth_px}")


PAPER_ROTATING = RotatingConfig()
VELODYNE_ROTATING = RotatingConfig(
    azimuth_step_deg=(0.1, 0.4),  # VLP-16 at 5-20 Hz
    elevation_step_deg=(0.33, 2.0),  # VLP-32C finest ring spacing .. VLP-16's 2 deg
    fov_lower_deg=(-30.0, -15.0),  # HDL-32E -30.67, VLP-32C -25, VLP-16 -15
    fov_upper_deg=(10.0, 15.0),  # HDL-32E +10.67, VLP-16/32C +15
    range_noise_rel=(0.0, 0.003),  # +-3 cm at 10 m
)


@dataclasses.dataclass(frozen=True)
class ScanParams:
    """One drawn scan configuration."""

    camera_from_sensor: np.ndarray
    """4x4 rigid transform, sensor frame (x right, y down, z forward at zero tilt) -> camera."""
    elevations_rad: np.ndarray
    """Ring elevations (radians, up positive), ascending."""
    azimuth_step_rad: float
    """Angle between firings on a ring (radians)."""
    azimuth_phase_rad: float
    """Azimuth of firing j is phase + j * step (radians, 0 = sensor z axis, positive to +x)."""
    range_noise_rel: float
    """Relative standard deviation of the range noise."""


@dataclasses.dataclass(frozen=True)
class ScanPoints:
    """The returns of one scan that land in the camera image, before rasterisation."""

    u_px: np.ndarray
    """Column of the reprojected return (float, sub-pixel)."""
    v_px: np.ndarray
    """Row of the reprojected return (float, sub-pixel)."""
    z_depth_m: np.ndarray
    """Planar depth of the return in the camera (metres)."""
    range_m: np.ndarray
    """Measured range from the sensor (metres, with noise)."""
    ring: np.ndarray
    """Ring index into ``params.elevations_rad``."""
    azimuth_index: np.ndarray
    """Firing index j (azimuth = phase + j * step)."""
    params: ScanParams
    """The scan configuration."""


def _rotation(pitch: float, roll: float, yaw: float) -> np.ndarray:
    """Rotation about camera x (pitch), then z (roll), then y (yaw); radians."""
    cx, sx = np.cos(pitch), np.sin(pitch)
    cz, sz = np.cos(roll), np.sin(roll)
    cy, sy = np.cos(yaw), np.sin(yaw)
    rx = np.array([[1, 0, 0], [0, cx, -sx], [0, sx, cx]])
    rz = np.array([[cz, -sz, 0], [sz, cz, 0], [0, 0, 1]])
    ry = np.array([[cy, 0, sy], [0, 1, 0], [-sy, 0, cy]])
    return ry @ rz @ rx


@dataclasses.dataclass(frozen=True)
class RotatingScan(Step):
    """Stochastic rotating-LiDAR scan of the scene seen by the camera."""

    config: RotatingConfig = PAPER_ROTATING
    """Parameter ranges."""

    def draw_params(self, rng: np.random.Generator) -> ScanParams:
        c = self.config
        d_el = np.deg2rad(sample_range(rng, c.elevation_step_deg))
        lower = np.deg2rad(sample_range(rng, c.fov_lower_deg))
        upper = np.deg2rad(sample_range(rng, c.fov_upper_deg))
        n_rings = int(np.floor((upper - lower) / d_el + 1e-9)) + 1
        elevations = lower + d_el * np.arange(n_rings)
        d_az = np.deg2rad(sample_range(rng, c.azimuth_step_deg))
        phase = float(rng.uniform(0.0, d_az))
        tilt = np.deg2rad(c.tilt_deg)
        pitch, roll = rng.uniform(-tilt, tilt, size=2)
        offset = rng.uniform(-1.0, 1.0, size=3) * np.asarray(c.offset_m, dtype=float)
        T = np.eye(4)
        T[:3, :3] = _rotation(pitch, roll, 0.0)
        T[:3, 3] = offset
        return ScanParams(T, elevations, float(d_az), phase, sample_range(rng, c.range_noise_rel))

    def scan(
        self, z: np.ndarray, K: np.ndarray, rng: np.random.Generator, params: ScanParams | None = None
    ) -> ScanPoints:
        """Simulate one scan of the cleaned depth ``z`` (0 = invalid); ``params`` drawn if None."""
        if params is None:
            params = self.draw_params(rng)
        h, w = z.shape
        n_rings = params.elevations_rad.size
        el0 = float(params.elevations_rad[0])
        d_el = float(params.elevations_rad[1] - el0) if n_rings > 1 else np.pi
        d_az, phase = params.azimuth_step_rad, params.azimuth_phase_rad
        pitch_rad = float(np.arctan(1.0 / min(K[0, 0], K[1, 1])))
        tol_el = min(0.5 * d_el, self.config.beam_halfwidth_px * pitch_rad)
        tol_az = min(0.5 * d_az, self.config.beam_halfwidth_px * pitch_rad)
        if not (z > 0).any():
            return self._empty(params)
        # Sensor-frame coordinates of every pixel's 3D point: s = R^T (p - t), one BLAS product.
        # Invalid pixels (z = 0) are carried along and dropped by the final validity test.
        xs, ys = normalised_rays(z.shape, K)
        R = params.camera_from_sensor[:3, :3]
        t = params.camera_from_sensor[:3, 3]
        p = np.empty((3, h, w), dtype=np.float32)
        np.multiply(xs[None, :], z, out=p[0])
        np.multiply(ys[:, None], z, out=p[1])
        p[2] = z
        p = p.reshape(3, -1)
        p -= t.astype(np.float32)[:, None]
        s = R.T.astype(np.float32) @ p
        sx, sy, sz = s[0], s[1], s[2]
        zflat = z.ravel()

        def by_elevation(sel):
            a, b, c = (sx, sy, sz) if sel is None else (sx[sel], sy[sel], sz[sel])
            el = np.arctan2(-b, np.sqrt(a * a + c * c))
            k = np.rint((el - el0) / d_el)
            ok = (np.abs(el - (el0 + k * d_el)) <= tol_el) & (k >= 0) & (k < n_rings)
            return ok, k

        def by_azimuth(sel):
            a, c = (sx, sz) if sel is None else (sx[sel], sz[sel])
            az = np.arctan2(a, c)
            j = np.rint((az - phase) / d_az)
            return np.abs(az - (phase + j * d_az)) <= tol_az, j

        # Filter on the more selective angle first so the second test runs on fewer points.
        first, second = (
            (by_elevation, by_azimuth) if tol_el / d_el <= tol_az / d_az else (by_azimuth, by_elevation)
        )
        ok, a = first(None)
        ok &= zflat > 0
        sel = np.flatnonzero(ok)
        a = a[sel]
        ok, b = second(sel)
        sel, a, b = sel[ok], a[ok], b[ok]
        ring, az_j = (a, b) if first is by_elevation else (b, a)
        ring = ring.astype(np.intp)
        az_j = az_j.astype(np.intp)
        if sel.size == 0:
            return self._empty(params)
        sx, sy, sz = sx[sel], sy[sel], sz[sel]
        rng_m = np.sqrt(sx * sx + sy * sy + sz * sz)
        # z-buffer in the sensor's angular grid: each beam is answered by its nearest point.
        j_min = int(az_j.min())
        n_az = int(az_j.max()) - j_min + 1
        bins = ring * n_az + (az_j - j_min)
        r_min = np.full(n_rings * n_az, np.inf, dtype=np.float32)
        np.minimum.at(r_min, bins, rng_m)
        winner = rng_m == r_min[bins]
        pix_hit = np.zeros(n_rings * n_az, dtype=np.intp)
        pix_hit[bins[winner]] = sel[winner]  # flat pixel index of each beam's answering point
        hit = np.flatnonzero(np.isfinite(r_min))
        ring, az_j = np.divmod(hit, n_az)
        az_j = az_j + j_min
        el = params.elevations_rad[ring]
        az = phase + az_j * d_az
        ce = np.cos(el)
        dirs = np.stack([ce * np.sin(az), -np.sin(el), ce * np.cos(az)])  # (3, n) sensor frame
        dc = params.camera_from_sensor[:3, :3] @ dirs  # beam directions in the camera frame
        tc = params.camera_from_sensor[:3, 3]
        r = self._intersect(z, K, tc, dc, pix_hit[hit], r_min[hit].astype(np.float64))
        if params.range_noise_rel > 0:
            r = r * (1.0 + params.range_noise_rel * rng.standard_normal(r.size))
        pc = dc * r + tc[:, None]
        zc = pc[2]
        with np.errstate(divide="ignore", invalid="ignore"):
            u = K[0, 0] * pc[0] / zc + K[0, 2]
            v = K[1, 1] * pc[1] / zc + K[1, 2]
        ok = (r > 0) & (r <= self.config.max_range_m) & (zc > 1e-6)
        ok &= (u >= -0.5) & (u < w - 0.5) & (v >= -0.5) & (v < h - 0.5)
        return ScanPoints(u[ok], v[ok], zc[ok], r[ok], ring[ok], az_j[ok], params)

    @staticmethod
    def _intersect(
        z: np.ndarray,
        K: np.ndarray,
        tc: np.ndarray,
        dc: np.ndarray,
        pix: np.ndarray,
        r_fallback: np.ndarray,
        max_change_rel: float = 0.25,
    ) -> np.ndarray:
        """Range at which each beam meets the surface of its answering pixel.

        The answering point lies up to a beam half-width off the beam, so its own range is off on
        oblique surfaces. Inverse depth is affine in (u, v) on any 3D plane, so the surface at
        pixel (r, c) with inverse depth q and one-sided gradients (gu, gv) (the side with the
        smaller change, so a neighbouring surface across an edge is not used) is the camera-frame
        plane ``n . p = 1`` with ``n = (gu fx, gv fy, q + gu (cx - c) + gv (cy - r))``; the beam
        ``t + r d`` meets it at ``r = (1 - n . t) / (n . d)``. Exact on planar patches; where the
        plane would move the range by more than ``max_change_rel`` (grazing or broken geometry)
        the answering point's own range is kept.
        """
        h, w = z.shape
        rows, cols = np.divmod(pix, w)
        zf = z.ravel()

        def inv_depth(flat_index, inside):
            zz = zf[np.where(inside, flat_index, pix)].astype(np.float64)
            with np.errstate(divide="ignore"):
                return np.where(inside & (zz > 0), 1.0 / zz, 0.0)

        q0 = 1.0 / zf[pix].astype(np.float64)

        def one_sided(step, inside_f, inside_b):
            qf = inv_depth(pix + step, inside_f)
            qb = inv_depth(pix - step, inside_b)
            df = np.where(qf > 0, qf - q0, np.inf)
            db = np.where(qb > 0, q0 - qb, np.inf)
            g = np.where(np.abs(df) <= np.abs(db), df, db)
            return np.where(np.isfinite(g), g, 0.0)

        gu = one_sided(1, cols + 1 < w, cols >= 1)
        gv = one_sided(w, rows + 1 < h, rows >= 1)
        n = np.stack([gu * K[0, 0], gv * K[1, 1], q0 + gu * (K[0, 2] - cols) + gv * (K[1, 2] - rows)])
        with np.errstate(divide="ignore", invalid="ignore"):
            r = (1.0 - tc @ n) / np.einsum("ij,ij->j", n, dc)
        good = np.isfinite(r) & (r > 0) & (np.abs(r - r_fallback) <= max_change_rel * r_fallback)
        return np.where(good, r, r_fallback)

    @staticmethod
    def _empty(params: ScanParams) -> ScanPoints:
        f, i = np.zeros(0), np.zeros(0, np.intp)
        return ScanPoints(f, f, f, f, i, i, params)

    @staticmethod
    def rasterise(points: ScanPoints, shape: tuple[int, int]) -> np.ndarray:
        """HxW float32 z-depth map of the returns; the nearest return wins per pixel."""
        h, w = shape
        iu = np.clip(np.rint(points.u_px).astype(np.intp), 0, w - 1)
        iv = np.clip(np.rint(points.v_px).astype(np.intp), 0, h - 1)
        return scatter_min(shape, iv * w + iu, points.z_depth_m)

    def apply(self, sparse, gt, rng):
        if sparse.shape != gt.shape:
            raise ConfigError(
                "RotatingScan needs the map at the camera resolution; put it before any "
                f"resampling step (got {sparse.shape}, camera {gt.shape})"
            )
        if abs(gt.K[0, 1]) > 1e-9:
            raise FrameError(
                "RotatingScan needs K without skew (camera.json key 'K': K[0][1] = 0), "
                f"got K[0,1]={gt.K[0, 1]}"
            )
        return self.rasterise(self.scan(sparse, gt.K, rng), sparse.shape)
