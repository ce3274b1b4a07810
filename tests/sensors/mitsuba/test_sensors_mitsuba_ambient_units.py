"""Ambient light in the same units everywhere: a plane lit at the datasheet's illuminance, by a
rendered lamp (CIE illuminant A) or a rendered sun (ASTM G173), gives the ambient rate the
datasheet path uses for that row (within 10 %). The emitters are written per nm at the laser
wavelength, as the studio exports them; the conversion lux -> W m^-2 nm^-1 here uses only
V(lambda) and the two spectra (``sensors.illuminants``), the datasheet side only its in-band figure."""

from __future__ import annotations

import numpy as np
import pytest

pytestmark = pytest.mark.mitsuba

RHO = 0.88
PLANE_Z_M = 1.0
LAMP_DISTANCE_M = 60.0  # far: the plane's irradiance varies < 0.1 % across the field of view


def _scene_xml(path, emitter_xml: str) -> str:
    path.write_text(
        f"""<scene version="3.0.0">
  <integrator type="path"/>
  <shape type="rectangle">
    <transform name="to_world"><scale value="20"/><rotate x="1" angle="180"/>
      <translate z="{PLANE_Z_M}"/></transform>
    <bsdf type="diffuse"><float name="reflectance" value="{RHO}"/></bsdf>
  </shape>
  {emitter_xml}
</scene>"""
    )
    return str(path)


def _rendered_rate(mi, preset, scene_xml):
    from sensors.mitsuba import rig
    from sensors.mitsuba.returns import RenderSettings, render_returns
    from sensors.simulate import ambient_rate

    b = preset.budget
    amb = rig.load_ambient_scene(scene_xml, b.wavelength_m, b.filter_bandwidth_m)
    shapes = rig.load_scene_shapes(scene_xml)
    settings = RenderSettings(mode="ray", subpixels=4, ray_spp=4, seed=1)
    returns = render_returns(shapes, preset, np.eye(4), settings, ambient_scene=amb)
    return ambient_rate(returns, preset, None), returns.reflectance


@pytest.mark.parametrize("preset_name", ["vl53l5cx_8x8", "vl53l7cx_4x4"])
@pytest.mark.parametrize("source", ["lamp", "sun"])
def test_plane_at_the_datasheet_illuminance_gets_the_datasheet_ambient(mi, tmp_path, preset_name, source):
    from sensors import illuminants, spad
    from sensors.datasheet import ambient_illuminance_lux
    from sensors.preset import get_preset

    preset = get_preset(preset_name)
    ds = preset.datasheet
    lit = max(ds.ambient_w_m2)  # ST: the "5 kLux" rows, 2 W/m^2 in band
    lam_nm = preset.budget.wavelength_m * 1e9
    if source == "lamp":
        lux = ambient_illuminance_lux(preset, lit)
        assert ds.ambient_illuminant == "cie_a" and lux == pytest.approx(5000.0, rel=1e-3)
        # a point lamp behind the sensor; its spectral intensity gives lux * s(940) on the plane
        per_nm = lux * float(illuminants.spectral_irradiance_per_lux("cie_a", lam_nm))
        intensity = per_nm * (LAMP_DISTANCE_M + PLANE_Z_M) ** 2
        xml = (
            f'<emitter type="point"><point name="position" x="0" y="0" z="{-LAMP_DISTANCE_M}"/>'
            f'<float name="intensity" value="{intensity:.9g}"/></emitter>'
        )
    else:
        # the sunlit plane: the illuminance of daylight that puts the same irradiance in band
        lux = float(
            illuminants.illuminance_lux(
                lit, "sunlight", preset.budget.wavelength_m, preset.budget.filter_bandwidth_m
            )
        )
        assert lux > 20_000  # daylight carries far less 940 nm per lux than a lamp
        per_nm = lux * float(illuminants.spectral_irradiance_per_lux("sunlight", lam_nm))
        xml = (
            '<emitter type="directional"><vector name="direction" x="0" y="0" z="1"/>'
            f'<float name="irradiance" value="{per_nm:.9g}"/></emitter>'
        )
    rendered, reflectance = _rendered_rate(mi, preset, _scene_xml(tmp_path / "scene.xml", xml))
    assert np.allclose(reflectance, RHO, rtol=1e-3)
    expected = spad.ambient_rate_hz(preset, lit, np.full(rendered.shape, RHO))
    ratio = rendered / expected
    assert np.all(np.abs(ratio - 1.0) <= 0.10), (
        f"{preset_name} {source} at {lux:.0f} lux: rendered / datasheet ambient rate in "
        f"[{ratio.min():.3f}, {ratio.max():.3f}]"
    )


def test_lux_conversion_matches_published_figures():
    """CIE A's luminous efficacy (about 16.5 lm/W, CIE 15) and G173 in 930-950 nm at 5 klux
    of daylight (design notes: ~0.30 W m^-2 nm^-1 average of the band at 1000 W/m^2)."""
    from sensors import illuminants

    lam = np.arange(100.0, 100_000.0, 1.0)
    total = np.sum(illuminants.cie_a_relative_spd(lam))  # relative W/m^2 (1 nm steps)
    lux_per_unit = illuminants.K_M_LM_PER_W * np.sum(
        illuminants.cie_a_relative_spd(np.arange(380.0, 781.0, 1.0))
        * np.interp(np.arange(380.0, 781.0, 1.0), illuminants.V_WAVELENGTHS_NM, illuminants.V_PHOTOPIC)
    )
    assert lux_per_unit / total == pytest.approx(16.5, abs=0.3)
    sun = illuminants.in_band_irradiance_w_m2(5000.0, "sunlight", 940e-9, 20e-9)
    assert sun == pytest.approx(5000.0 / 107.0 * 0.304 * 20 / 1000.0, rel=0.02)
    with pytest.raises(ValueError, match="known spectra"):
        illuminants.in_band_irradiance_w_m2(1.0, "led", 940e-9, 20e-9)
    with pytest.raises(ValueError, match="illuminance_lux"):
        illuminants.in_band_irradiance_w_m2(-1.0, "cie_a", 940e-9, 20e-9)
