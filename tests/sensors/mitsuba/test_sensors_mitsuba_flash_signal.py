"""Rendered flash zones get the calibrated signal: a fronto-parallel Lambertian plane rendered with
every flash preset returns, in every zone, the photons of the analytic radiometry the datasheet
calibration is done with (within 2 %). The reference is computed here by quadrature over each
zone, independently of the renderer and of ``sensors.spad``'s per-zone approximations."""

from __future__ import annotations

import math

import numpy as np
import pytest

pytestmark = pytest.mark.mitsuba

PLANE_Z_M = 1.5
RHO = 0.5


def _flash_presets() -> list[str]:
    from sensors.preset import get_preset, list_presets

    return [n for n in list_presets() if get_preset(n).geometry.kind == "flash"]


def _plane(mi, z_m: float, rho: float, size_m: float = 20.0) -> dict:
    T = mi.ScalarTransform4f().translate([0.0, 0.0, z_m]).rotate([1, 0, 0], 180).scale(size_m / 2)
    return {
        "type": "rectangle",
        "to_world": T,
        "bsdf": {"type": "diffuse", "reflectance": {"type": "rgb", "value": rho}},
    }


def _analytic_zone_photons(preset, z_m: float, rho: float, m: int = 48) -> np.ndarray:
    """Expected signal photons per cycle in each zone, (zones_y, zones_x).

    The pulse energy E is spread uniformly per sr over the zone grid (times the preset's flash
    profile); a Lambertian plane at depth z returns radiance rho/pi * I cos(theta) / r^2 with
    r = z / cos(theta); the aperture A collects it foreshortened by cos(theta). Over a zone:
    N = E / Omega_grid * w_zone * g_zone * rho / (pi z^2) * A * eta * PDE / (h c / lambda) * int cos^4 dOmega,
    integrated on the tangent plane (dOmega = cos^3 dx dy) with m x m midpoints per zone."""
    g, b = preset.geometry, preset.budget
    tx, ty = math.tan(math.radians(g.fov_x_deg) / 2), math.tan(math.radians(g.fov_y_deg) / 2)
    ex, ey = np.linspace(-tx, tx, g.zones_x + 1), np.linspace(-ty, ty, g.zones_y + 1)
    q = (np.arange(m) + 0.5) / m
    cos4 = np.zeros((g.zones_y, g.zones_x))
    omega_grid = 0.0
    for i in range(g.zones_y):
        for j in range(g.zones_x):
            X, Y = np.meshgrid(ex[j] + (ex[j + 1] - ex[j]) * q, ey[i] + (ey[i + 1] - ey[i]) * q)
            cos = 1.0 / np.sqrt(1.0 + X * X + Y * Y)
            d_omega = cos**3 * (ex[j + 1] - ex[j]) * (ey[i + 1] - ey[i]) / m**2
            omega_grid += d_omega.sum()
            cos4[i, j] = (cos**4 * d_omega).sum()
    from sensors.spad import flash_profile  # the preset's declared emitter profile (1 = uniform)

    w = np.asarray(flash_profile(preset), float)
    # the preset's receiver relative illumination: cos^(q - 4) of the zone centre's angle
    xc, yc = (ex[:-1] + ex[1:]) / 2, (ey[:-1] + ey[1:]) / 2
    Xc, Yc = np.meshgrid(xc, yc)
    gain = (1.0 / np.sqrt(1.0 + Xc * Xc + Yc * Yc)) ** (g.receiver_cos_power - 4.0)
    per_j = b.aperture_area_m2 * b.optics_efficiency * b.pde / b.photon_energy_j
    return b.pulse_energy_j / omega_grid * w * gain * rho / (math.pi * z_m**2) * cos4 * per_j


@pytest.mark.parametrize("preset_name", _flash_presets())
@pytest.mark.parametrize("mode", ["ray", "transient"])
def test_rendered_flat_target_gets_the_calibrated_signal_in_every_zone(mi, preset_name, mode):
    from sensors.mitsuba.returns import RenderSettings, render_returns
    from sensors.preset import get_preset
    from sensors.simulate import measure_signal

    preset = get_preset(preset_name)
    # the preset's own emitter baseline and flash margin, as `dtof simulate` renders them
    settings = RenderSettings(mode=mode, subpixels=6, spp=2, max_depth=2, seed=3)
    returns = render_returns([_plane(mi, PLANE_Z_M, RHO)], preset, np.eye(4), settings)
    rendered = measure_signal(returns, preset).sum(axis=-1)
    expected = _analytic_zone_photons(preset, PLANE_Z_M, RHO)
    ratio = rendered / expected
    worst = np.unravel_index(np.argmax(np.abs(ratio - 1.0)), ratio.shape)
    assert np.all(np.abs(ratio - 1.0) <= 0.02), (
        f"{preset_name} ({mode}): rendered / analytic signal per zone in "
        f"[{ratio.min():.4f}, {ratio.max():.4f}], worst zone {worst}"
    )
