"""The RGB exporter's Principled -> Mitsuba mapping and the Mitsuba renderer's tone mapping, checked
against closed forms: white-furnace albedos of every BSDF family, the radiometry of the light
conversions (Blender watts -> Mitsuba), and the sRGB OETF."""

from __future__ import annotations

import math

import numpy as np
import pytest

from scenes.spec import LightSpec, MaterialSpec
from studio.mitsuba.camera_render import agx_approx, srgb_oetf, tone_map
from studio.mitsuba.scene_rgb import _light_xml, bsdf_family, rgb_bsdf_xml

pytestmark = pytest.mark.mitsuba


@pytest.fixture(scope="module")
def mi():
    from sensors.mitsuba.backend import use_variant

    use_variant("llvm_ad_rgb")
    import mitsuba

    return mitsuba


def _mat(**kw) -> MaterialSpec:
    base = dict(
        material_id=1,
        name="m",
        kind="k",
        base_color=(0.5, 0.5, 0.5),
        nir_reflectance=0.5,
        roughness=0.5,
        metallic=0.0,
        transmission=0.0,
        ior=1.5,
    )
    base.update(kw)
    return MaterialSpec(**base)


def _sensor(origin, target, up, fov=8.0, size=8):
    return (
        f'<sensor type="perspective"><float name="fov" value="{fov}"/><transform name="to_world">'
        f'<lookat origin="{origin}" target="{target}" up="{up}"/></transform><film type="hdrfilm">'
        f'<integer name="width" value="{size}"/><integer name="height" value="{size}"/>'
        '<rfilter type="box"/></film></sensor>'
    )


def _furnace(mi, bsdf_xml: str, spp: int = 512, shape: str = "rectangle") -> float:
    """Mean radiance leaving a square (or a 1 x 1 x 0.05 slab) seen head-on under a uniform white
    sky of radiance 1."""
    if shape == "slab":
        shape = "cube"
        bsdf_xml = '<transform name="to_world"><scale x="1" y="1" z="0.05"/></transform>' + bsdf_xml
    xml = (
        '<scene version="3.0.0">'
        + _sensor("0, 0, 3", "0, 0, 0", "0, 1, 0")
        + '<integrator type="path"><integer name="max_depth" value="16"/></integrator>'
        f'<shape type="{shape}">{bsdf_xml}</shape>'
        '<emitter type="constant"><rgb name="radiance" value="1, 1, 1"/></emitter></scene>'
    )
    return float(np.array(mi.render(mi.load_string(xml), spp=spp)).mean())


def test_families():
    assert bsdf_family(_mat()) == "principled"
    assert bsdf_family(_mat(roughness=0.0)) == "plastic"
    assert bsdf_family(_mat(metallic=1.0)) == "conductor"
    assert bsdf_family(_mat(transmission=1.0, roughness=0.0)) == "dielectric"
    assert bsdf_family(_mat(metallic=0.3)) == "blend"
    assert 'type="thindielectric"' in rgb_bsdf_xml(_mat(transmission=1.0), thin=True)
    assert 'type="roughdielectric"' in rgb_bsdf_xml(_mat(transmission=1.0, roughness=0.3))


@pytest.mark.parametrize("roughness", [0.3, 1.0])
def test_opaque_dielectric_keeps_its_albedo(mi, roughness):
    # Blender's Principled (energy-conserving layering) reflects about base_color under a white
    # furnace; the specular layer adds a few per cent.
    value = _furnace(mi, rgb_bsdf_xml(_mat(roughness=roughness)))
    assert 0.46 < value < 0.60, value


def test_mirror_and_metal_reflect_their_base_colour(mi):
    assert _furnace(mi, rgb_bsdf_xml(_mat(metallic=1.0, roughness=0.0, base_color=(0.8, 0.8, 0.8)))) == (
        pytest.approx(0.8, abs=2e-3)
    )
    rough = _furnace(mi, rgb_bsdf_xml(_mat(metallic=1.0, roughness=0.3, base_color=(0.8, 0.8, 0.8))))
    assert 0.70 < rough <= 0.81, rough  # microfacet single scattering loses a little energy


def test_clear_glass_conserves_energy(mi):
    # A smooth dielectric slab reflects or transmits everything: the sky shows through unchanged.
    slab = _furnace(
        mi, rgb_bsdf_xml(_mat(transmission=1.0, roughness=0.0, base_color=(1, 1, 1))), shape="slab"
    )
    assert slab == pytest.approx(1.0, abs=0.02)
    # A zero-thickness pane (thindielectric) loses nothing either
    assert _furnace(mi, rgb_bsdf_xml(_mat(transmission=1.0, base_color=(1, 1, 1)), thin=True)) == (
        pytest.approx(1.0, abs=0.02)
    )


def test_blend_is_the_principled_mix(mi):
    a = _furnace(mi, rgb_bsdf_xml(_mat(roughness=0.3)))
    b = _furnace(mi, rgb_bsdf_xml(_mat(roughness=0.3, metallic=1.0, base_color=(0.9, 0.9, 0.9))))
    mixed = _furnace(mi, rgb_bsdf_xml(_mat(roughness=0.3, metallic=0.25, base_color=(0.5, 0.5, 0.5))))
    b_half = _furnace(mi, rgb_bsdf_xml(_mat(roughness=0.3, metallic=1.0)))
    assert mixed == pytest.approx(0.75 * a + 0.25 * b_half, abs=0.01)
    assert b > b_half


def _irradiance_under(mi, light: LightSpec, distance_m: float) -> float:
    """Irradiance (W m^-2, channel mean) on a white Lambertian floor at z = 0 right under a light
    at height ``distance_m``, from the radiance the camera sees (L = E / pi for rho = 1)."""
    xml = (
        '<scene version="3.0.0">'
        + _sensor("0.0, 0.0001, 0.05", "0, 0, 0", "0, 1, 0", fov=2.0, size=4)
        + '<integrator type="path"><integer name="max_depth" value="2"/></integrator>'
        '<shape type="rectangle"><transform name="to_world"><scale value="50"/></transform>'
        '<bsdf type="diffuse"><rgb name="reflectance" value="1, 1, 1"/></bsdf></shape>'
        + _light_xml(light)
        + "</scene>"
    )
    return math.pi * float(np.array(mi.render(mi.load_string(xml), spp=256)).mean())


def test_light_conversions_match_blender_watts(mi):
    # Point: I = P / (4 pi) -> E = P / (4 pi r^2). Area (one-sided Lambertian square of side s,
    # facing down): L = P / (pi s^2) -> E = P / (pi r^2) for s << r. Sun: E = strength.
    r, P = 2.0, 100.0
    point = LightSpec("point", "p", (0.0, 0.0, r), (0.0, 0.0, 0.0), P, (1.0, 1.0, 1.0), 0.0, 0.0)
    area = LightSpec("area", "a", (0.0, 0.0, r), (0.0, 0.0, 0.0), P, (1.0, 1.0, 1.0), 0.05, 0.0)
    sun = LightSpec("sun", "s", (0.0, 0.0, 10.0), (0.0, 0.0, 0.0), 3.0, (1.0, 1.0, 1.0), 0.5, 0.0)
    assert _irradiance_under(mi, point, r) == pytest.approx(P / (4 * math.pi * r * r), rel=0.01)
    assert _irradiance_under(mi, area, r) == pytest.approx(P / (math.pi * r * r), rel=0.02)
    assert _irradiance_under(mi, sun, r) == pytest.approx(3.0, rel=0.01)


def test_srgb_oetf_and_tone_mapping():
    np.testing.assert_allclose(
        srgb_oetf(np.array([0.0, 0.0031308, 0.18, 1.0, 2.0])),
        [0.0, 0.04044994, 0.46135612, 1.0, 1.0],
        atol=1e-6,
    )
    x = np.linspace(0.0, 1.0, 10001)
    y = srgb_oetf(x)
    assert np.all(np.diff(y) > 0)
    knee = srgb_oetf(np.array([0.0031308 - 1e-9, 0.0031308 + 1e-9]))
    assert abs(knee[1] - knee[0]) < 1e-5  # the two branches meet
    img = tone_map(np.full((2, 2, 3), 0.18), "Standard")
    assert img.dtype == np.uint8 and np.all(img == round(0.46135612 * 255))
    grey = agx_approx(np.repeat(np.geomspace(1e-4, 100, 200)[:, None], 3, axis=1))
    assert np.all(np.diff(grey[:, 0]) >= 0) and grey.min() >= 0 and grey.max() <= 1
    assert 0.35 < agx_approx(np.array([[0.18, 0.18, 0.18]]))[0, 0] < 0.6  # mid-grey near the middle
    with pytest.raises(ValueError, match="Filmic"):
        tone_map(np.zeros((1, 1, 3)), "Filmic")
