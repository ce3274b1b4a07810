"""The sun from the clock, its attenuation by the atmosphere, the physical sky's spec fields, the
street's parts, and the recipe keys that drive them (numpy only)."""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import pytest

from scenes.recipe import load_recipe
from scenes.sample import SamplingError, sample
from scenes.schema import RecipeError
from scenes.spec import rotation_matrix_deg, spec_from_json, spec_to_json
from scenes.sun import (
    REFERENCE_ELEVATION_DEG,
    air_mass,
    diffuse_sky_factor,
    solar_position,
    sun_at_elevation,
)

pytestmark = pytest.mark.core

ROOT = Path(__file__).resolve().parents[2]
STREET = ROOT / "scenes" / "street.toml"


def _reference_position(year: int, day_of_year, solar_time_h, latitude_deg):
    """Sun elevation and compass azimuth from Meeus, "Astronomical Algorithms" (2nd ed.), ch. 7
    (Julian day) and ch. 25 (solar coordinates of higher accuracy: equation of centre to third
    order, apparent longitude with nutation and aberration, true obliquity), at the real date of
    ``year``; an implementation independent of ``scenes.sun`` (another algorithm, other constants)."""
    y, m = year - 1, 13  # January of `year` counts as month 13 of the year before
    a = y // 100
    jd0 = math.floor(365.25 * (y + 4716)) + math.floor(30.6001 * (m + 1)) + 1 + 2 - a + a // 4 - 1524.5
    jd = jd0 + np.asarray(day_of_year, float) - 1 + np.asarray(solar_time_h, float) / 24.0
    T = (jd - 2451545.0) / 36525.0
    L0 = 280.46646 + 36000.76983 * T + 0.0003032 * T**2
    M = np.radians(357.52911 + 35999.05029 * T - 0.0001537 * T**2)
    C = (
        (1.914602 - 0.004817 * T - 0.000014 * T**2) * np.sin(M)
        + (0.019993 - 0.000101 * T) * np.sin(2 * M)
        + 0.000289 * np.sin(3 * M)
    )
    omega = np.radians(125.04 - 1934.136 * T)
    lam = np.radians(L0 + C - 0.00569 - 0.00478 * np.sin(omega))
    eps0 = 23.0 + (26.0 + (21.448 - 46.815 * T - 0.00059 * T**2 + 0.001813 * T**3) / 60.0) / 60.0
    eps = np.radians(eps0 + 0.00256 * np.cos(omega))
    dec = np.arcsin(np.sin(eps) * np.sin(lam))
    lat = np.radians(latitude_deg)
    H = np.radians(15.0 * (np.asarray(solar_time_h, float) - 12.0))
    # horizontal coordinates from the hour angle: x east, y north, z up
    v = np.stack(
        [
            -np.cos(dec) * np.sin(H),
            np.cos(lat) * np.sin(dec) - np.sin(lat) * np.cos(dec) * np.cos(H),
            np.sin(lat) * np.sin(dec) + np.cos(lat) * np.cos(dec) * np.cos(H),
        ]
    )
    el = np.degrees(np.arcsin(np.clip(v[2], -1, 1)))
    az = np.degrees(np.arctan2(v[0], v[1])) % 360
    return el, az


def _angle_between(el1, az1, el2, az2):
    def vec(el, az):
        el, az = np.radians(el), np.radians(az)
        return np.stack([np.cos(el) * np.sin(az), np.cos(el) * np.cos(az), np.sin(el)])

    dot = np.clip((vec(el1, az1) * vec(el2, az2)).sum(0), -1, 1)
    return np.degrees(np.arccos(dot))


@pytest.mark.parametrize("year", [2023, 2024, 2025, 2026, 2027])
def test_solar_position_matches_the_almanac_within_half_a_degree(year):
    days, hours, lats = np.meshgrid(
        np.arange(1, 366, 7), np.arange(5.0, 19.5, 1.25), np.arange(-80.0, 81.0, 20.0), indexing="ij"
    )
    el, az = solar_position(days, hours, lats)
    el_ref, az_ref = _reference_position(year, days, hours, lats)
    assert np.abs(el - el_ref).max() < 0.5
    # the full direction (azimuth is ill-defined near the zenith, so compare unit vectors)
    assert _angle_between(el, az, el_ref, az_ref).max() < 0.5


def test_solar_position_known_cases():
    # equinox (20 March = day 79), noon: elevation 90 - |latitude|, due south in the north
    el, az = solar_position(79, 12.0, 48.0)
    assert abs(el - 42.0) < 0.5 and abs(az - 180.0) < 1e-6
    el, az = solar_position(79, 12.0, -30.0)
    assert abs(el - 60.0) < 0.5 and abs(az % 360.0) < 1e-6  # due north in the south
    # June solstice noon at 48 N: 90 - 48 + 23.44; morning sun in the east, afternoon in the west
    assert abs(solar_position(172, 12.0, 48.0)[0] - 65.44) < 0.3
    assert 30 < solar_position(172, 8.0, 48.0)[1] < 120
    assert 240 < solar_position(172, 16.0, 48.0)[1] < 330
    # symmetric about solar noon up to the declination's change in 6 h; night at midnight
    assert abs(solar_position(100, 9.0, 40.0)[0] - solar_position(100, 15.0, 40.0)[0]) < 0.1
    assert solar_position(100, 0.0, 40.0)[0] < 0


def test_air_mass_and_attenuation():
    assert abs(air_mass(90.0) - 1.0) < 1e-3
    assert abs(air_mass(REFERENCE_ELEVATION_DEG) - 1.5) < 0.01
    assert 36 < air_mass(0.0) < 40 and np.isinf(air_mass(-5.0))
    color = (1.0, 0.96, 0.9)
    ref = sun_at_elevation(REFERENCE_ELEVATION_DEG, 5.0, color, 0.8)
    assert abs(ref[0] - 5.0) < 0.02 and abs(ref[2] - 0.8) < 0.005
    assert np.allclose(ref[1], color, atol=0.01)
    low, high = sun_at_elevation(5.0, 5.0, color, 0.8), sun_at_elevation(80.0, 5.0, color, 0.8)
    assert low[0] < ref[0] < high[0] and low[2] < ref[2] < high[2]
    # warm at low sun: blue falls further than red (Rayleigh ~ lambda^-4)
    assert low[1][2] / low[1][0] < 0.6 * color[2] / color[0]
    assert sun_at_elevation(-2.0, 5.0, color, 0.8) == (0.0, (0.0, 0.0, 0.0), 0.0)
    # diffuse sky: ~1 at the reference, lower near the horizon, 0 at night
    assert abs(diffuse_sky_factor(REFERENCE_ELEVATION_DEG) - 1.0) < 1e-9
    assert diffuse_sky_factor(2.0) < diffuse_sky_factor(20.0) and diffuse_sky_factor(-3.0) == 0.0


def _recipe(tmp_path, sun_lines: str, world_lines: str = 'sky = "physical"') -> Path:
    text = STREET.read_text()
    start, end = text.index("[sun]"), text.index("[street]")
    text = text[:start] + "[sun]\n" + sun_lines + "\n\n" + text[end:]
    start, end = text.index("[world]"), text.index("\n\n", text.index("[world]"))
    text = text[:start] + "[world]\n" + world_lines + "\n" + text[end:]
    path = tmp_path / "street_clock.toml"
    path.write_text(text)
    return path


def test_sun_light_and_sky_follow_the_clock(tmp_path):
    lines = (
        'position = "clock"\nday_of_year = 200\ntime_of_day_h = 15.5\nlatitude_deg = 40.0\n'
        "north_deg = 30.0\nphysical = true\nstrength = 5.0\nnir_irradiance = 0.8\n"
        "aerosol_optical_depth = {uniform = [0.05, 0.3]}\n"
    )
    spec = sample(_recipe(tmp_path, lines), seed=3, index=0)
    (sun,) = [light for light in spec.lights if light.kind == "sun"]
    to_sun = np.array(rotation_matrix_deg(sun.rotation_deg))[:, 2]  # the light shines along its -z
    el_ref, az_ref = _reference_position(2025, 200, 15.5, 40.0)
    # compass azimuth A (clockwise from north) -> scene angle north_deg - A from +x
    scene_az = math.radians(30.0 - float(az_ref))
    ref = np.array(
        [
            math.cos(math.radians(el_ref)) * math.cos(scene_az),
            math.cos(math.radians(el_ref)) * math.sin(scene_az),
            math.sin(math.radians(el_ref)),
        ]
    )
    assert math.degrees(math.acos(min(1.0, float(to_sun @ ref)))) < 0.5
    w = spec.world
    assert w.sky_model == "multiple_scattering"
    assert abs(w.sun_elevation_deg - el_ref) < 0.5
    assert abs(((w.sun_azimuth_deg - math.degrees(scene_az)) + 180) % 360 - 180) < 0.5
    # the light and the sky share one drawn aerosol optical depth (sky density = AOD / 0.1)
    aod = w.aerosol_density * 0.1
    assert 0.05 <= aod <= 0.3 and aod != 0.1
    expect = sun_at_elevation(w.sun_elevation_deg, 5.0, (1.0, 0.96, 0.9), 0.8, aod)
    assert sun.strength == pytest.approx(expect[0], rel=1e-6)
    assert sun.nir_strength == pytest.approx(expect[2], rel=1e-6)
    assert spec_from_json(spec_to_json(spec)) == spec


def test_low_sun_gives_less_nir_ambient(tmp_path):
    def nir_on_ground(hour):
        lines = (
            f'position = "clock"\nday_of_year = 172\ntime_of_day_h = {hour}\nlatitude_deg = 45.0\n'
            "physical = true\nprobability = 1.0\nnir_irradiance = 0.8\n"
        )
        spec = sample(_recipe(tmp_path, lines, 'sky = "physical"\nnir_sky_radiance = 0.03'), seed=1, index=0)
        (sun,) = spec.lights[:1]
        el = spec.world.sun_elevation_deg
        # direct NIR irradiance on flat ground (the renderers apply the cosine) + the sky's
        return sun.nir_strength * math.sin(math.radians(el)), spec.world.nir_sky_radiance, el

    noon, evening = nir_on_ground(12.0), nir_on_ground(19.0)
    assert evening[2] < 15 < 60 < noon[2]
    assert evening[0] < 0.3 * noon[0]
    assert evening[1] < noon[1]


def test_street_spec_has_the_new_parts():
    roles: dict[str, int] = {}
    for i in range(6):
        spec = sample(STREET, seed=5, index=i)
        assert spec_to_json(spec) == spec_to_json(sample(STREET, seed=5, index=i))  # same seed, same spec
        groups: dict[str, list] = {}
        for o in spec.objects:
            groups.setdefault(o.group, []).append(o)
            roles[o.role] = roles.get(o.role, 0) + 1
        mats = {m.material_id: m for m in spec.materials}
        for g, parts in groups.items():
            rs = [o.role for o in parts]
            if g.startswith("car_"):
                assert rs.count("wheel") == 4 and rs.count("rim") == 4, g
                assert {"car_window", "windscreen", "rear_window"} <= set(rs), g
                glass = [mats[o.material_id] for o in parts if o.role in ("car_window", "windscreen")]
                assert all(m.transmission >= 0.5 for m in glass)
                tyres = [mats[o.material_id] for o in parts if o.role == "wheel"]
                assert all(m.nir_reflectance < 0.05 and m.base_color[0] < 0.05 for m in tyres)
                assert all(mats[o.material_id].metallic >= 0.5 for o in parts if o.role == "rim")
            if g.startswith("tree_"):
                assert rs.count("trunk") == 1 and 3 <= rs.count("canopy") <= 5, g
                assert all(mats[o.material_id].pattern == "foliage" for o in parts if o.role == "canopy")
            if g.startswith("person_"):
                assert rs.count("head") == 1 and rs.count("leg") == 2 and rs.count("torso") == 1
            if g.startswith("building_"):
                n = rs.count("window")
                assert rs.count("window_frame") == 3 * n and rs.count("window_sill") == n
    for role in ("kerb", "window_frame", "balcony", "sign", "lamp_head", "rim", "canopy", "head"):
        assert roles.get(role, 0) > 0, role


def test_street_windows_fill_whole_floors_of_the_facade_grid():
    """Real facades have rows of windows: every floor with windows has one in each column of the
    grid (the same lateral positions on every floor), never a window scattered alone."""
    buildings = 0
    for i in range(6):
        spec = sample(STREET, seed=3, index=i)
        by_building: dict[str, list] = {}
        for o in spec.objects:
            if o.role == "window":
                by_building.setdefault(o.group, []).append(o.location_m)
        for g, centres in by_building.items():
            rows: dict[float, set] = {}
            for _x, y, z in centres:
                rows.setdefault(round(z, 6), set()).add(round(y, 6))  # the street runs along y
            columns = set.union(*rows.values())
            assert all(r == columns for r in rows.values()), g
            buildings += len(rows) > 1
    assert buildings >= 3  # the check saw facades of several floors


def test_street_balconies_stack_in_columns_and_do_not_overlap():
    """Overlapping boxes with coplanar faces flicker between two instance ids (z-fighting): a
    balcony's side parapets stop at its front parapet, and side by side balconies keep apart; the
    balconies of a facade stack in columns, as on real blocks."""
    seen = 0
    for i in range(8):
        spec = sample(STREET, seed=1, index=i)
        parts: dict[str, list] = {}
        for o in spec.objects:
            if o.role in ("balcony", "balcony_parapet"):
                assert o.rotation_deg == (0.0, 0.0, 0.0)
                lo = np.subtract(o.location_m, np.divide(o.size_m, 2))
                parts.setdefault(o.group, []).append((lo, lo + o.size_m))
        for g, boxes in parts.items():
            seen += len(boxes)
            # the slabs stack in columns: the same lateral positions on every floor that has any
            slabs = [o for o in spec.objects if o.group == g and o.role == "balcony"]
            floors: dict[float, set] = {}
            for o in slabs:
                floors.setdefault(round(o.location_m[2], 6), set()).add(round(o.location_m[1], 6))
            assert len({frozenset(v) for v in floors.values()}) <= 1, g
            assert len({o.size_m for o in slabs}) <= 1, g  # alike, so their meshes are shared
            for k, (lo_a, hi_a) in enumerate(boxes):
                for lo_b, hi_b in boxes[k + 1 :]:
                    overlap = np.clip(np.minimum(hi_a, hi_b) - np.maximum(lo_a, lo_b), 0.0, None)
                    assert overlap.prod() < 1e-9, (lo_a, hi_a, lo_b, hi_b)
    assert seen > 20


def test_legacy_sun_keeps_its_direction(tmp_path):
    lines = "elevation_deg = 30.0\nazimuth_deg = 120.0\nprobability = 1.0\nstrength = 4.0\n"
    spec = sample(_recipe(tmp_path, lines, world_lines="sky_strength = 1.0"), seed=0, index=0)
    (sun,) = spec.lights
    to_sun = np.array(rotation_matrix_deg(sun.rotation_deg))[:, 2]
    assert math.degrees(math.asin(to_sun[2])) == pytest.approx(30.0, abs=1e-6)
    assert math.degrees(math.atan2(to_sun[1], to_sun[0])) == pytest.approx(120.0, abs=1e-6)
    assert sun.strength == 4.0 and spec.world.sky_model == "uniform"


@pytest.mark.parametrize(
    "sun_lines, world_lines, key, words",
    [
        ('position = "clock"\ntime_of_day_h = 25.0', None, "sun.time_of_day_h", "out of range"),
        ("time_of_day_h = {uniform = [-1.0, 12.0]}", None, "sun.time_of_day_h.uniform[0]", "out of range"),
        ('position = "clock"\nlatitude_deg = 95.0', None, "sun.latitude_deg", "out of range"),
        ("latitude_deg = {uniform = [-91.0, 0.0]}", None, "sun.latitude_deg.uniform[0]", "out of range"),
        ("day_of_year = 0", None, "sun.day_of_year", "out of range"),
        ("day_of_year = 12.5", None, "sun.day_of_year", "expected an integer"),
        ('position = "gps"', None, "sun.position", "must be one of"),
        ("physical = 1", None, "sun.physical", "expected true/false"),
        ("aerosol_optical_depth = -0.1", None, "sun.aerosol_optical_depth", "out of range"),
        ("min_elevation_deg = 91.0", None, "sun.min_elevation_deg", "out of range"),
        ("", 'sky = "foggy"', "world.sky", "must be one of"),
    ],
)
def test_bad_sun_and_sky_keys_name_the_key(tmp_path, sun_lines, world_lines, key, words):
    path = _recipe(tmp_path, sun_lines, world_lines or 'sky = "physical"')
    with pytest.raises(RecipeError) as info:
        load_recipe(path)
    msg = str(info.value)
    assert msg.startswith(f"{path}: {key}:"), msg
    assert words in msg


def test_unreachable_sun_elevation_fails_clearly(tmp_path):
    # the polar night: at 80 N in December the sun never rises
    lines = 'position = "clock"\nday_of_year = 355\nlatitude_deg = 80.0\nmin_elevation_deg = 5.0'
    with pytest.raises(SamplingError, match="sun.min_elevation_deg"):
        sample(_recipe(tmp_path, lines), seed=0, index=0)


def test_material_key_defaults_to_another_key(tmp_path):
    text = STREET.read_text()
    for key in ("trunk_material", "kerb_material", "rim_material", "skin_material"):
        text = "\n".join(line for line in text.splitlines() if not line.startswith(key))
    path = tmp_path / "street_old.toml"
    path.write_text(text)
    recipe = load_recipe(path)
    assert recipe.get("street", "trunk_material") == recipe.get("street", "tree_material")
    assert recipe.get("street", "kerb_material") == recipe.get("street", "sidewalk_material")
    assert recipe.get("street", "rim_material") == recipe.get("street", "pole_material")
    assert recipe.get("street", "skin_material") == recipe.get("street", "clothing_material")


def test_hand_edited_sky_in_spec_json_is_refused():
    spec = sample(STREET, seed=0, index=0)
    good = spec_to_json(spec)
    assert '"sky_model": "multiple_scattering"' in good
    with pytest.raises(ValueError, match="spec.world.sky_model"):
        spec_from_json(good.replace('"sky_model": "multiple_scattering"', '"sky_model": "foggy"'))
    data = json.loads(good)
    data["world"]["sun_elevation_deg"] = 95.0
    with pytest.raises(ValueError, match="spec.world.sun_elevation_deg"):
        spec_from_json(json.dumps(data))
