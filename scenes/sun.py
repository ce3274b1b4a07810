"""Where the sun is and how much of it gets through the atmosphere (plain numpy, no Blender).

- :func:`solar_position`: elevation and compass azimuth of the sun from the day of the year, the
  local apparent solar time and the latitude. Declination from the Astronomical Almanac's
  low-precision solar coordinates (error < 0.01 deg) in a nominal year (2025; other years differ
  by up to ~0.2 deg through the leap-year cycle), hour angle 15 deg per hour from solar noon, then
  the standard spherical triangle (e.g. Duffie & Beckman, "Solar Engineering of Thermal
  Processes", eqs. 1.6.5-1.6.6). Refraction is ignored (0.5 deg at the horizon, < 0.1 deg above 10).
- :func:`air_mass`: relative optical air mass, Kasten & Young, "Revised optical air mass tables
  and approximation formula", Applied Optics 28(22), 1989 (finite at the horizon: 38).
- :func:`optical_depth`: vertical optical depth of a clear, dry atmosphere, Rayleigh scattering
  (Hansen & Travis, Space Sci. Rev. 16, 1974, eq. 2.29: 0.008569 lambda^-4 (1 + 0.0113 lambda^-2
  + 0.00013 lambda^-4), lambda in um, sea level) plus aerosol with Angstrom exponent 1.3 scaled
  to the aerosol optical depth at 550 nm. Water vapour and ozone absorption are not modelled
  (the NIR reference irradiance already carries AM1.5's water band, ``sensors/solar.py``).
- :func:`sun_at_elevation`: a sun given at the reference air mass 1.5 (ASTM G173's condition,
  elevation 41.81 deg) moved to another elevation: direct-beam strength, colour and NIR
  irradiance times ``T(m) / T(1.5)`` per channel (Beer-Lambert), so a low sun is weak and warm.
  The cosine of incidence is not in these figures: sun strengths are irradiances normal to the
  beam, and the renderers apply the cosine on every surface (on flat ground: ``sin(elevation)``).
- :func:`diffuse_sky_factor`: the clear-sky diffuse irradiance on the ground relative to AM1.5,
  single scattering with half of the scattered beam reaching the ground:
  ``sin(h) (1 - T(m)) / (sin(h_ref) (1 - T(1.5)))``; 0 with the sun below the horizon.
"""

from __future__ import annotations

import math

import numpy as np

REFERENCE_AIR_MASS = 1.5
"""Air mass of the reference sun (ASTM G173-03 AM1.5: solar zenith 48.19 deg)."""
REFERENCE_ELEVATION_DEG = 90.0 - math.degrees(math.acos(1.0 / REFERENCE_AIR_MASS))
"""Elevation of the reference sun, 41.81 deg (plane-parallel air mass 1.5)."""
RGB_WAVELENGTHS_UM = (0.61, 0.55, 0.465)
"""Effective wavelengths of the linear Rec.709 R, G, B channels, um."""
NIR_WAVELENGTH_UM = 0.92
"""Wavelength at which the NIR irradiance is attenuated, um (between 905 and 940 nm sensors)."""
ANGSTROM_EXPONENT = 1.3
"""Aerosol optical depth ~ lambda^-1.3 (continental aerosol)."""


NOMINAL_YEAR_JD = 2460676.5
"""Julian date of 1 January 2025, 0h UT: the year that ``day_of_year`` is taken in (the middle of
the leap-year cycle, so that any year is within ~0.4 day of it: <= 0.2 deg of declination)."""


def solar_declination_deg(day_of_year, solar_time_h=12.0) -> np.ndarray:
    """Solar declination, degrees, for day 1..366 of the nominal year at ``solar_time_h`` (local
    solar time taken as UT: the equation of time, <= 16 min, moves the declination < 0.01 deg).
    Low-precision solar coordinates of the Astronomical Almanac (mean longitude and anomaly,
    ecliptic longitude with the equation of centre, obliquity of date; error < 0.01 deg)."""
    n = (
        NOMINAL_YEAR_JD
        + np.asarray(day_of_year, dtype=float)
        - 1.0
        + np.asarray(solar_time_h, dtype=float) / 24.0
        - 2451545.0
    )
    mean_lon = np.radians((280.460 + 0.9856474 * n) % 360.0)
    anomaly = np.radians((357.528 + 0.9856003 * n) % 360.0)
    ecl_lon = mean_lon + np.radians(1.915) * np.sin(anomaly) + np.radians(0.020) * np.sin(2 * anomaly)
    obliquity = np.radians(23.439 - 4e-7 * n)
    return np.degrees(np.arcsin(np.sin(obliquity) * np.sin(ecl_lon)))


def solar_position(day_of_year, solar_time_h, latitude_deg) -> tuple[np.ndarray, np.ndarray]:
    """Sun elevation above the horizon (-90..90 deg) and compass azimuth (0..360 deg: 0 north,
    90 east, clockwise) for a day of the year (1..366), local apparent solar time (0..24 h, 12 =
    solar noon) and latitude (-90..90 deg, north positive). Arrays broadcast."""
    lat = np.radians(np.asarray(latitude_deg, dtype=float))
    dec = np.radians(solar_declination_deg(day_of_year, solar_time_h))
    hour_angle = np.radians(15.0 * (np.asarray(solar_time_h, dtype=float) - 12.0))  # west positive
    sin_el = np.sin(lat) * np.sin(dec) + np.cos(lat) * np.cos(dec) * np.cos(hour_angle)
    el = np.arcsin(np.clip(sin_el, -1.0, 1.0))
    # azimuth from north, clockwise: east component and north component of the sun direction
    east = -np.cos(dec) * np.sin(hour_angle)
    north = np.cos(lat) * np.sin(dec) - np.sin(lat) * np.cos(dec) * np.cos(hour_angle)
    az = np.degrees(np.arctan2(east, north)) % 360.0
    return np.degrees(el), az


def air_mass(elevation_deg) -> np.ndarray:
    """Relative optical air mass (Kasten & Young 1989): 1 at the zenith, 38 at the horizon; inf
    below -1 deg (no direct sun)."""
    h = np.asarray(elevation_deg, dtype=float)
    hc = np.maximum(h, 0.0)
    m = 1.0 / (np.sin(np.radians(hc)) + 0.50572 * (hc + 6.07995) ** -1.6364)
    return np.where(h < -1.0, np.inf, m)


def optical_depth(wavelength_um, aerosol_optical_depth: float = 0.1) -> np.ndarray:
    """Vertical optical depth of Rayleigh scattering plus aerosol (AOD at 550 nm, Angstrom 1.3)."""
    lam = np.asarray(wavelength_um, dtype=float)
    rayleigh = 0.008569 * lam**-4 * (1.0 + 0.0113 * lam**-2 + 0.00013 * lam**-4)
    aerosol = aerosol_optical_depth * (lam / 0.55) ** -ANGSTROM_EXPONENT
    return rayleigh + aerosol


def relative_transmittance(elevation_deg, wavelength_um, aerosol_optical_depth: float = 0.1) -> np.ndarray:
    """Direct-beam transmittance at ``elevation_deg`` relative to the AM1.5 reference sun
    (``exp(-tau (m - 1.5))``; >1 above 41.8 deg, 0 below the horizon)."""
    m = air_mass(elevation_deg)
    tau = optical_depth(wavelength_um, aerosol_optical_depth)
    with np.errstate(invalid="ignore", over="ignore"):
        t = np.exp(-tau * (m - REFERENCE_AIR_MASS))
    return np.where(np.isfinite(m), t, 0.0)


def sun_at_elevation(
    elevation_deg: float,
    strength: float,
    color: tuple[float, float, float],
    nir_irradiance: float,
    aerosol_optical_depth: float = 0.1,
) -> tuple[float, tuple[float, float, float], float]:
    """(strength, colour, NIR irradiance) at ``elevation_deg`` of a sun given at air mass 1.5.

    ``strength``: Blender sun strength (W/m^2, normal to the beam) at AM1.5; ``color``: its linear
    RGB tint at AM1.5 (0..1); ``nir_irradiance``: W m^-2 nm^-1 at AM1.5. The colour is multiplied
    by the per-channel transmittance ratio and renormalised to a maximum of 1 (the scale moves
    into the strength). Below the horizon all three are 0."""
    t_rgb = relative_transmittance(elevation_deg, RGB_WAVELENGTHS_UM, aerosol_optical_depth)
    c = np.asarray(color, dtype=float) * t_rgb
    peak = float(c.max())
    if peak <= 0.0:
        return 0.0, (0.0, 0.0, 0.0), 0.0
    t_nir = float(relative_transmittance(elevation_deg, NIR_WAVELENGTH_UM, aerosol_optical_depth))
    return float(strength * peak), tuple(float(x) for x in c / peak), float(nir_irradiance * t_nir)


def diffuse_sky_factor(elevation_deg, wavelength_um=NIR_WAVELENGTH_UM, aerosol_optical_depth=0.1):
    """Clear-sky diffuse irradiance on the ground relative to the AM1.5 sun (see the module
    docstring): about 1 from 15 to 90 deg, falling towards the horizon, 0 below it."""
    h = np.asarray(elevation_deg, dtype=float)
    tau = optical_depth(wavelength_um, aerosol_optical_depth)
    m = air_mass(h)
    with np.errstate(invalid="ignore"):
        scattered = np.sin(np.radians(np.maximum(h, 0.0))) * (1.0 - np.exp(-tau * m))
    m_ref = air_mass(REFERENCE_ELEVATION_DEG)
    ref = math.sin(math.radians(REFERENCE_ELEVATION_DEG)) * (1.0 - np.exp(-tau * m_ref))
    return np.where(h > 0.0, scattered / ref, 0.0)
