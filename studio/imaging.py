"""The camera after the render (numpy only, no bpy): lens distortion and the photo pipeline.

Lens distortion (``CameraSpec.distortion``, OpenCV ``k1, k2, p1, p2, k3``; ``frameio.lens``):
Cycles renders a pinhole image with the frame's focal length and a margin wide enough that every
pixel of the distorted image has its ray inside it (:func:`render_geometry`); then every pass is
resampled at the undistorted position of each distorted pixel centre (:func:`lens_map`):

- the linear RGB render bilinearly (:func:`warp_bilinear`);
- the ground truth with an edge-preserving rule (:func:`warp_ground_truth`): where the four render
  pixels around the sample belong to one object and their depths agree within
  :data:`SAME_SURFACE_DEPTH_RATIO`, inverse depth (exact on planes), normals (renormalised),
  albedo and NIR are interpolated bilinearly; everywhere else every map takes the nearest render
  pixel, so no depth is ever blended across an edge. Ids and masks are always nearest.
  ``ray_distance = z_depth * |(x, y, 1)|`` with the pixel's undistorted ray (x, y).

Photo pipeline (``PhotoSpec``, :func:`develop`), on linear Rec.709 radiance in this order: the
optics (:func:`optics`: residual vignetting, defocus and motion blur, all linear in the light),
auto exposure (metered on the linear, distorted image the sensor sees), shot + read noise
(seeded), white-balance error (per-channel gains), then Blender's view transform (done by the
caller), then the camera's edge enhancement (:func:`sharpen`, on the 8-bit display image), then an
optional JPEG round trip (:func:`jpeg_roundtrip`, a baseline JPEG codec in numpy: YCbCr 4:2:0, 8x8 DCT, IJG
quality-scaled Annex K tables). numpy only: the studio runs inside Blender's own Python too.
The ground truth is never touched by the photo pipeline.
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np

from frameio.errors import ConfigError
from frameio.lens import (
    as_coeffs,
    fold_problem,
    is_distorted,
    normalized_to_pixel,
    pixel_rays,
    pixel_to_normalized,
    undistort_normalized,
)

MAX_RENDER_AREA_RATIO = 4.0
"""A distortion needing a pinhole render of more than this many times the image's pixels is refused."""
SAME_SURFACE_DEPTH_RATIO = 1.05
"""Four render pixels count as one surface when max/min of their depths is at most this."""
LUMA = np.array([0.2126, 0.7152, 0.0722])
"""Rec.709 luminance weights of linear RGB."""
BT601_LUMA = np.array([0.299, 0.587, 0.114])
"""BT.601 luma weights of 8-bit display RGB (JPEG's Y, and the luma the sharpening works on)."""
NEUTRAL_KELVIN = 6504.0
"""The render's white point (D65): white balance for it changes nothing."""


@dataclasses.dataclass(frozen=True)
class RenderGeometry:
    """The pinhole image Cycles renders for a (possibly distorted) frame camera."""

    width: int
    """Render width in pixels (the frame's width plus 2 * pad_x)."""
    height: int
    """Render height in pixels."""
    K: np.ndarray
    """3x3 intrinsics of the render: the frame's focal length, principal point shifted by the pads."""
    pad_x: int
    """Margin columns on each side, pixels."""
    pad_y: int
    """Margin rows on each side, pixels."""

    @property
    def hfov_deg(self) -> float:
        """Horizontal field of view of the render, degrees."""
        return math.degrees(2.0 * math.atan(self.width / (2.0 * self.K[0, 0])))


def render_geometry(camera) -> RenderGeometry:
    """The render for ``camera`` (a ``scenes.spec.CameraSpec``): the frame itself when it has no
    distortion, else a wider pinhole image whose pixel centres cover the undistorted ray of every
    pixel edge of the frame plus one pixel for interpolation."""
    K = np.array(camera.K(), dtype=np.float64)
    W, H = camera.width, camera.height
    coeffs = as_coeffs(camera.distortion)
    if not is_distorted(coeffs):
        return RenderGeometry(W, H, K, 0, 0)
    problem = fold_problem(coeffs, K, W, H)
    if problem:
        raise ConfigError(f"camera.distortion {tuple(coeffs.tolist())}: {problem}")
    us = np.linspace(-0.5, W - 0.5, 4 * W + 1)
    vs = np.linspace(-0.5, H - 0.5, 4 * H + 1)
    border_u = np.concatenate([us, us, np.full_like(vs, -0.5), np.full_like(vs, W - 0.5)])
    border_v = np.concatenate([np.full_like(us, -0.5), np.full_like(us, H - 0.5), vs, vs])
    x, y, _ = undistort_normalized(*pixel_to_normalized(border_u, border_v, K), coeffs)
    half_x = K[0, 0] * np.abs(x).max()
    half_y = K[1, 1] * np.abs(y).max()
    pad_x = max(0, math.ceil((2.0 * half_x + 3.0 - W) / 2.0))
    pad_y = max(0, math.ceil((2.0 * half_y + 3.0 - H) / 2.0))
    Wr, Hr = W + 2 * pad_x, H + 2 * pad_y
    if Wr * Hr > MAX_RENDER_AREA_RATIO * W * H:
        raise ConfigError(
            f"camera.distortion {tuple(coeffs.tolist())}: the undistorted field of view needs a "
            f"{Wr}x{Hr} render for a {W}x{H} image (more than {MAX_RENDER_AREA_RATIO:g}x the pixels); "
            "use weaker barrel distortion or a narrower hfov_deg"
        )
    Kr = K.copy()
    Kr[0, 2] += pad_x
    Kr[1, 2] += pad_y
    return RenderGeometry(Wr, Hr, Kr, pad_x, pad_y)


def render_camera(camera, geometry: RenderGeometry | None = None):
    """The pinhole camera (a ``scenes.spec.CameraSpec``) that renders ``camera``'s frame: the
    camera itself without distortion, else the wider pinhole image of :func:`render_geometry`
    (same pose and focal length, no distortion). Both renderers render this one."""
    if not is_distorted(camera.distortion):
        return camera  # bit-identical pinhole frames: the spec's own hfov, not one recomputed from K
    geometry = render_geometry(camera) if geometry is None else geometry
    return dataclasses.replace(
        camera,
        width=geometry.width,
        height=geometry.height,
        hfov_deg=geometry.hfov_deg,
        distortion=(0.0,) * len(camera.distortion),
    )


def lens_map(camera, geometry: RenderGeometry) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """For every pixel centre of the distorted frame: its position ``(u, v)`` in the render and its
    undistorted normalised ray ``(x, y)`` (four HxW float64 arrays)."""
    K = np.array(camera.K(), dtype=np.float64)
    x, y = pixel_rays(K, camera.width, camera.height, camera.distortion)
    u, v = normalized_to_pixel(x, y, geometry.K)
    return u, v, x, y


def warp_bilinear(image: np.ndarray, u: np.ndarray, v: np.ndarray) -> np.ndarray:
    """Sample ``image`` (H x W or H x W x C) bilinearly at float pixel positions (pixel centres at
    integers), clamped to the image."""
    h, w = image.shape[:2]
    u = np.clip(u, 0.0, w - 1.0)
    v = np.clip(v, 0.0, h - 1.0)
    x0 = np.minimum(np.floor(u).astype(np.int64), w - 2) if w > 1 else np.zeros(u.shape, np.int64)
    y0 = np.minimum(np.floor(v).astype(np.int64), h - 2) if h > 1 else np.zeros(v.shape, np.int64)
    fx, fy = u - x0, v - y0
    x1, y1 = np.minimum(x0 + 1, w - 1), np.minimum(y0 + 1, h - 1)
    if image.ndim == 3:
        fx, fy = fx[..., None], fy[..., None]
    img = image.astype(np.float64)
    top = img[y0, x0] * (1 - fx) + img[y0, x1] * fx
    bottom = img[y1, x0] * (1 - fx) + img[y1, x1] * fx
    return top * (1 - fy) + bottom * fy


def warp_ground_truth(maps: dict[str, np.ndarray], u, v, x, y) -> dict[str, np.ndarray]:
    """The render's ground-truth maps (``studio.passes.ground_truth_maps``) resampled at ``(u, v)``
    with the edge-preserving rule of the module docstring; ``(x, y)`` are the pixels' undistorted
    rays (for ``ray_distance``)."""
    h, w = maps["z_depth"].shape
    u = np.clip(u, 0.0, w - 1.0)
    v = np.clip(v, 0.0, h - 1.0)
    nu = np.clip(np.floor(u + 0.5).astype(np.int64), 0, w - 1)
    nv = np.clip(np.floor(v + 0.5).astype(np.int64), 0, h - 1)
    x0 = np.clip(np.floor(u).astype(np.int64), 0, max(w - 2, 0))
    y0 = np.clip(np.floor(v).astype(np.int64), 0, max(h - 2, 0))
    x1, y1 = np.minimum(x0 + 1, w - 1), np.minimum(y0 + 1, h - 1)
    z, inst = maps["z_depth"].astype(np.float64), maps["instance"]
    corners = [(y0, x0), (y0, x1), (y1, x0), (y1, x1)]
    zc = np.stack([z[r, c] for r, c in corners])
    ic = np.stack([inst[r, c] for r, c in corners])
    smooth = (ic == ic[0]).all(axis=0) & (ic[0] > 0) & (zc.min(axis=0) > 0)
    smooth &= zc.max(axis=0) <= SAME_SURFACE_DEPTH_RATIO * np.where(smooth, zc.min(axis=0), 1.0)
    out = {}
    with np.errstate(divide="ignore"):
        inv_z = warp_bilinear(np.where(z > 0, 1.0 / np.maximum(z, 1e-30), 0.0), u, v)
    z_smooth = np.where(smooth, 1.0 / np.where(smooth, inv_z, 1.0), 0.0)
    z_out = np.where(smooth, z_smooth, z[nv, nu])
    out["z_depth"] = z_out.astype(np.float32)
    out["ray_distance"] = (z_out * np.sqrt(x * x + y * y + 1.0)).astype(np.float32)
    for name in ("normal", "albedo", "nir_reflectance"):
        near = maps[name][nv, nu].astype(np.float64)
        lin = warp_bilinear(maps[name], u, v)
        if name == "normal":
            lin /= np.maximum(np.linalg.norm(lin, axis=-1, keepdims=True), 1e-12)
        s = smooth[..., None] if near.ndim > smooth.ndim else smooth
        out[name] = np.where(s, lin, near).astype(np.float32)
    for name in ("instance", "material_id", "mask"):
        out[name] = maps[name][nv, nu]
    return out


# --------------------------------------------------------------------------- photo pipeline


def luminance(rgb_linear: np.ndarray) -> np.ndarray:
    """Rec.709 luminance of linear RGB (H x W x 3) -> H x W."""
    return np.asarray(rgb_linear, np.float64)[..., :3] @ LUMA


def meter(rgb_linear: np.ndarray, metering: str, percentile: float) -> float:
    """Metered luminance: ``mean_log`` = geometric mean (luminance floored at 1e-4), or the
    ``percentile`` (1..100) of the luminance."""
    Y = luminance(rgb_linear)
    if metering == "mean_log":
        return float(np.exp(np.mean(np.log(np.maximum(Y, 1e-4)))))
    if metering == "percentile":
        return float(np.percentile(Y, percentile))
    raise ConfigError(f"photo.exposure_metering {metering!r}: expected mean_log or percentile")


def exposure_scale(rgb_linear: np.ndarray, photo) -> tuple[float, dict]:
    """The linear gain of ``photo``'s exposure and its record for camera.json."""
    record: dict = {"exposure_compensation_ev": photo.exposure_compensation_ev}
    ev = 0.0
    if photo.auto_exposure:
        metered = meter(rgb_linear, photo.exposure_metering, photo.exposure_percentile)
        ev = math.log2(photo.exposure_target / metered) if metered > 0 else photo.exposure_max_ev
        ev = float(np.clip(ev, -photo.exposure_max_ev, photo.exposure_max_ev))
        record.update(
            metering=photo.exposure_metering,
            metered_luminance=metered,
            exposure_target=photo.exposure_target,
            auto_exposure_ev=ev,
        )
        if photo.exposure_metering == "percentile":
            record["exposure_percentile"] = photo.exposure_percentile
    ev += photo.exposure_compensation_ev
    record["exposure_ev"] = ev
    record["exposure_scale"] = 2.0**ev
    return 2.0**ev, record


def add_noise(rgb_linear: np.ndarray, shot: float, read: float, seed: int) -> np.ndarray:
    """Shot + read noise in linear units: ``value + sqrt(shot^2 max(value, 0) + read^2) N(0, 1)``
    per pixel and channel (Gaussian approximation of Poisson-Gaussian sensor noise), clipped at 0;
    the same seed gives the same noise."""
    if shot <= 0 and read <= 0:
        return rgb_linear
    rng = np.random.default_rng(seed)
    x = np.asarray(rgb_linear, np.float64)
    sigma = np.sqrt(shot * shot * np.maximum(x, 0.0) + read * read)
    return np.maximum(x + sigma * rng.standard_normal(x.shape), 0.0)


_XYZ_TO_REC709 = np.array(
    [
        [3.2404542, -1.5371385, -0.4985314],
        [-0.9692660, 1.8760108, 0.0415560],
        [0.0556434, -0.2040259, 1.0572252],
    ]
)


def planckian_rgb(kelvin: float) -> np.ndarray:
    """Linear Rec.709 colour (luminance 1) of the Planckian locus at ``kelvin`` (1667..25000 K),
    from the cubic-spline chromaticity of Kim et al. (US patent 7,024,034; 2002)."""
    t = float(kelvin)
    if not 1667.0 <= t <= 25000.0:
        raise ConfigError(f"colour temperature {t} K: expected 1667..25000 K")
    if t <= 4000.0:
        xc = -0.2661239e9 / t**3 - 0.2343589e6 / t**2 + 0.8776956e3 / t + 0.179910
    else:
        xc = -3.0258469e9 / t**3 + 2.1070379e6 / t**2 + 0.2226347e3 / t + 0.240390
    if t <= 2222.0:
        yc = -1.1063814 * xc**3 - 1.34811020 * xc**2 + 2.18555832 * xc - 0.20219683
    elif t <= 4000.0:
        yc = -0.9549476 * xc**3 - 1.37418593 * xc**2 + 2.09137015 * xc - 0.16748867
    else:
        yc = 3.0817580 * xc**3 - 5.87338670 * xc**2 + 3.75112997 * xc - 0.37001483
    xyz = np.array([xc / yc, 1.0, (1.0 - xc - yc) / yc])
    return _XYZ_TO_REC709 @ xyz


def white_balance_gains(kelvin: float) -> np.ndarray:
    """Per-channel gains (luminance-preserving) of a camera that white-balances for ``kelvin`` while
    the render is neutral at :data:`NEUTRAL_KELVIN`: ``rgb(neutral) / rgb(kelvin)``; exactly 1 at
    the neutral temperature, bluer below it, more orange above."""
    if float(kelvin) == NEUTRAL_KELVIN:
        return np.ones(3)
    g = planckian_rgb(NEUTRAL_KELVIN) / planckian_rgb(kelvin)
    return g / float(g @ LUMA)


def vignetting_gain(
    K: np.ndarray, width: int, height: int, distortion, strength: float, rays=None
) -> np.ndarray:
    """HxW gain of residual vignetting: ``1 - strength * (1 - cos^4 theta)``, theta the angle of
    each pixel's (undistorted) ray to the optical axis. ``cos^4`` is the natural falloff of a
    thin lens; phone and webcam pipelines correct most of it (lens-shading correction), and
    ``strength`` (0..1) is the share left: 0 = none, 1 = the full cos^4 law (at a 70 degree
    diagonal field of view the corners then get 0.45 of the centre's light). ``rays``: the
    pixels' ``(x, y)`` when the caller has them (:func:`lens_map`), else computed from K."""
    if rays is None:
        rays = pixel_rays(np.asarray(K, np.float64), int(width), int(height), as_coeffs(distortion))
    x, y = rays
    cos2 = 1.0 / (1.0 + x * x + y * y)
    return 1.0 - float(strength) * (1.0 - cos2 * cos2)


def _correlate(image: np.ndarray, kernel: np.ndarray, anchor: tuple[int, int]) -> np.ndarray:
    """``sum_k kernel[k] image[p + k - anchor]`` for every pixel ``p`` of H x W (x C) ``image``
    (float64; ``kernel`` rows along v, columns along u; ``anchor`` its (u, v) origin), edge pixels
    repeated beyond the border (so a flat image stays flat). numpy only (the studio runs inside
    Blender's Python): one multiply-add of a shifted view of the padded image per non-zero tap."""
    img = np.asarray(image, np.float64)
    kh, kw = kernel.shape
    au, av = anchor
    h, w = img.shape[:2]
    pad = [(av, kh - 1 - av), (au, kw - 1 - au)] + [(0, 0)] * (img.ndim - 2)
    padded = np.pad(img, pad, mode="edge")
    out = np.zeros_like(img)
    for dv, du in zip(*np.nonzero(kernel)):
        out += kernel[dv, du] * padded[dv : dv + h, du : du + w]
    return out


def gaussian_blur(image: np.ndarray, sigma_px: float) -> np.ndarray:
    """Separable Gaussian blur of H x W (x C) ``image`` with std ``sigma_px`` pixels (0 = none),
    truncated at 3 sigma, edge pixels repeated beyond the border; a defocus point spread of a few
    pixels' width."""
    if sigma_px <= 0:
        return image
    r = max(1, int(math.ceil(3.0 * sigma_px)))
    t = np.arange(-r, r + 1, dtype=np.float64)
    kernel = np.exp(-0.5 * (t / sigma_px) ** 2)
    kernel /= kernel.sum()
    rows = _correlate(image, kernel[:, None], (0, r))
    return _correlate(rows, kernel[None, :], (r, 0))


def motion_kernel(length_px: float, angle_deg: float) -> tuple[np.ndarray, tuple[int, int]]:
    """The point spread of a straight motion streak and its anchor (u, v): the mean of
    ``n = ceil(length_px) + 1`` (at least 2) bilinear samples evenly spaced over ``length_px``
    pixels along ``angle_deg`` (0 = +u, 90 = +v), centred on the pixel; so samples are at most one
    pixel apart and the kernel sums to 1."""
    n = max(2, int(math.ceil(length_px)) + 1)
    t = np.linspace(-0.5 * length_px, 0.5 * length_px, n)
    su = t * math.cos(math.radians(angle_deg))
    sv = t * math.sin(math.radians(angle_deg))
    iu, iv = np.floor(su).astype(int), np.floor(sv).astype(int)
    fu, fv = su - iu, sv - iv
    u0, v0 = int(iu.min()), int(iv.min())
    kernel = np.zeros((int(iv.max()) - v0 + 2, int(iu.max()) - u0 + 2))
    for du, dv, weight in (
        (0, 0, (1 - fu) * (1 - fv)),
        (1, 0, fu * (1 - fv)),
        (0, 1, (1 - fu) * fv),
        (1, 1, fu * fv),
    ):
        np.add.at(kernel, (iv - v0 + dv, iu - u0 + du), weight / n)
    return kernel, (-u0, -v0)


def motion_blur(image: np.ndarray, length_px: float, angle_deg: float) -> np.ndarray:
    """A straight motion streak: the mean of ``image`` (H x W (x C)) shifted along the direction
    ``angle_deg`` (0 = +u, 90 = +v) over ``length_px`` pixels centred on each pixel (samples at
    most one pixel apart, bilinear, clamped at the border; :func:`motion_kernel`); 0 = none."""
    if length_px <= 0:
        return image
    kernel, anchor = motion_kernel(length_px, angle_deg)
    return _correlate(image, kernel, anchor)


def optics(rgb_linear: np.ndarray, photo, camera=None, rays=None) -> tuple[np.ndarray, dict]:
    """What the lens does before the sensor: residual vignetting (needs ``camera``, a
    ``scenes.spec.CameraSpec`` of the image's size, for the ray angles; ``rays``, the pixels'
    undistorted ``(x, y)``, when the caller has them), then defocus, then motion blur, on the
    linear image; returns it and the record for camera.json (empty when none of them is on)."""
    out = np.asarray(rgb_linear, np.float64)[..., :3]
    h, w = out.shape[:2]
    record: dict = {}
    if photo.vignetting > 0:
        if camera is None:
            raise ConfigError("photo.vignetting needs the frame's camera (its intrinsics)")
        if (camera.width, camera.height) != (w, h):
            raise ConfigError(f"photo: a {w}x{h} image for a {camera.width}x{camera.height} camera")
        gain = vignetting_gain(camera.K(), w, h, camera.distortion, photo.vignetting, rays)
        out = out * gain[..., None]
        record["vignetting"] = photo.vignetting
    if photo.defocus_sigma_frac > 0:
        sigma_px = photo.defocus_sigma_frac * w
        out = gaussian_blur(out, sigma_px)
        record.update(defocus_sigma_frac=photo.defocus_sigma_frac, defocus_sigma_px=sigma_px)
    if photo.motion_blur_frac > 0:
        length_px = photo.motion_blur_frac * w
        out = motion_blur(out, length_px, photo.motion_blur_angle_deg)
        record.update(
            motion_blur_frac=photo.motion_blur_frac,
            motion_blur_px=length_px,
            motion_blur_angle_deg=photo.motion_blur_angle_deg,
        )
    return out, record


def develop(rgb_linear: np.ndarray, photo, camera=None, rays=None) -> tuple[np.ndarray, dict]:
    """Optics (:func:`optics`), exposure, noise and white balance of ``photo`` (a
    ``scenes.spec.PhotoSpec``) on the linear image (H x W x 3) of ``camera`` (the frame's
    ``CameraSpec``, needed for vignetting; ``rays`` its pixels' ``(x, y)`` if known); returns the
    linear result and the record written to camera.json ``photo``."""
    out, lens_record = optics(rgb_linear, photo, camera, rays)
    scale, record = exposure_scale(out, photo)
    record.update(lens_record)
    out = out * scale
    out = add_noise(out, photo.noise_shot, photo.noise_read, photo.noise_seed)
    gains = white_balance_gains(photo.white_balance_kelvin)
    out = out * gains
    record.update(
        noise_shot=photo.noise_shot,
        noise_read=photo.noise_read,
        noise_seed=photo.noise_seed,
        white_balance_kelvin=photo.white_balance_kelvin,
        white_balance_gains=[float(g) for g in gains],
        jpeg_quality=photo.jpeg_quality,
    )
    if photo.sharpen_amount > 0:  # applied by the caller, after the view transform (:func:`sharpen`)
        record.update(sharpen_amount=photo.sharpen_amount, sharpen_sigma_px=photo.sharpen_sigma_px)
    return out, record


def sharpen(rgb: np.ndarray, amount: float, sigma_px: float) -> np.ndarray:
    """A camera ISP's edge enhancement of the display image ``rgb`` (H x W x 3 uint8, after the
    view transform, before JPEG): an unsharp mask on luma, ``rgb + amount * (Y - G_sigma * Y)``
    added to all three channels alike (so edges gain contrast without colour fringes), rounded and
    clipped to 0..255; ``amount`` 0 returns ``rgb`` unchanged. Y is BT.601 luma (the JPEG's),
    ``G_sigma`` a Gaussian of ``sigma_px`` pixels (:func:`gaussian_blur`, edge pixels repeated).

    Every consumer camera pipeline has this stage between tone mapping and compression
    (R. Ramanath et al., "Color image processing pipeline", IEEE Signal Processing Magazine 22(1),
    2005; H. C. Karaimer and M. S. Brown, "A software platform for manipulating the camera imaging
    pipeline", ECCV 2016): it is what lifts the sensor noise and the fine texture of walls and
    floors in phone and RGB-D captures above the 8-bit steps."""
    if amount <= 0:
        return rgb
    x = np.asarray(rgb, np.float64)
    y = x @ BT601_LUMA
    detail = amount * (y - gaussian_blur(y, sigma_px))
    return np.clip(np.round(x + detail[..., None]), 0, 255).astype(np.uint8)


# --------------------------------------------------------------------------- JPEG

_Q_LUMA = np.array(
    [
        [16, 11, 10, 16, 24, 40, 51, 61],
        [12, 12, 14, 19, 26, 58, 60, 55],
        [14, 13, 16, 24, 40, 57, 69, 56],
        [14, 17, 22, 29, 51, 87, 80, 62],
        [18, 22, 37, 56, 68, 109, 103, 77],
        [24, 35, 55, 64, 81, 104, 113, 92],
        [49, 64, 78, 87, 103, 121, 120, 101],
        [72, 92, 95, 98, 112, 100, 103, 99],
    ],
    dtype=np.float64,
)
_Q_CHROMA = np.full((8, 8), 99.0)
_Q_CHROMA[:4, :4] = [[17, 18, 24, 47], [18, 21, 26, 66], [24, 26, 56, 99], [47, 66, 99, 99]]

_DCT = np.array(
    [
        [math.sqrt((1 if k == 0 else 2) / 8.0) * math.cos((2 * n + 1) * k * math.pi / 16) for n in range(8)]
        for k in range(8)
    ]
)


def jpeg_tables(quality: int) -> tuple[np.ndarray, np.ndarray]:
    """Luma and chroma quantisation tables of IJG ``quality`` 1..100 (JPEG Annex K, scaled)."""
    if isinstance(quality, bool) or not isinstance(quality, int | np.integer) or not 1 <= quality <= 100:
        raise ConfigError(f"photo.jpeg_quality {quality!r}: expected an integer in 1..100")
    scale = 5000.0 / quality if quality < 50 else 200.0 - 2.0 * quality
    return tuple(np.clip(np.floor((q * scale + 50.0) / 100.0), 1, 255) for q in (_Q_LUMA, _Q_CHROMA))


def _code_plane(plane: np.ndarray, q: np.ndarray) -> np.ndarray:
    """Encode + decode one plane (level-shifted) through 8x8 DCT quantisation; same shape back."""
    h, w = plane.shape
    H8, W8 = -(-h // 8) * 8, -(-w // 8) * 8
    p = np.pad(plane, ((0, H8 - h), (0, W8 - w)), mode="edge") - 128.0
    blocks = p.reshape(H8 // 8, 8, W8 // 8, 8).transpose(0, 2, 1, 3)
    coef = _DCT @ blocks @ _DCT.T  # batched 8x8 matrix products (far faster than an einsum)
    coef = np.round(coef / q) * q
    back = _DCT.T @ coef @ _DCT
    return (back.transpose(0, 2, 1, 3).reshape(H8, W8) + 128.0)[:h, :w]


def jpeg_roundtrip(rgb: np.ndarray, quality: int) -> np.ndarray:
    """``rgb`` (H x W x 3 uint8) after baseline JPEG compression at ``quality`` and decoding:
    JFIF YCbCr, 2x2 chroma subsampling (box down, replicate up), 8x8 DCT quantisation."""
    q_luma, q_chroma = jpeg_tables(quality)
    x = np.asarray(rgb, np.float64)
    r, g, b = x[..., 0], x[..., 1], x[..., 2]
    Y = 0.299 * r + 0.587 * g + 0.114 * b
    cb = 128.0 - 0.168736 * r - 0.331264 * g + 0.5 * b
    cr = 128.0 + 0.5 * r - 0.418688 * g - 0.081312 * b
    h, w = Y.shape
    Y = _code_plane(Y, q_luma)
    chroma = []
    for c in (cb, cr):
        c2 = np.pad(c, ((0, h % 2), (0, w % 2)), mode="edge")
        small = c2.reshape(c2.shape[0] // 2, 2, c2.shape[1] // 2, 2).mean(axis=(1, 3))
        small = _code_plane(small, q_chroma)
        chroma.append(np.repeat(np.repeat(small, 2, axis=0), 2, axis=1)[:h, :w] - 128.0)
    cb, cr = chroma
    out = np.stack([Y + 1.402 * cr, Y - 0.344136 * cb - 0.714136 * cr, Y + 1.772 * cb], axis=-1)
    return np.clip(np.round(out), 0, 255).astype(np.uint8)
