"""Measured colour palettes (scenes/palettes.py): the samplers draw from their documented
distributions, recipes that use them validate their ranges, and the shipped recipes use them."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from scenes.palettes import (
    PALETTES,
    lab_to_linear_rgb,
    lightness_from_y,
    linear_rgb_to_lch,
    luminance,
    sample_palette,
    y_from_lightness,
)
from scenes.recipe import load_recipe
from scenes.sample import sample
from scenes.schema import RecipeError

pytestmark = pytest.mark.core

ROOT = Path(__file__).resolve().parents[2]
N = 2000


def _draws(name: str, albedo=(0.0, 1.0), seed: int = 0):
    rng = np.random.default_rng(seed)
    out = [sample_palette(name, rng, albedo) for _ in range(N)]
    rgb = np.array([c for c, _ in out])
    lch = np.array([linear_rgb_to_lch(c) for c in rgb])
    return rgb, lch, np.array([n for _, n in out])


def test_colour_conversions_round_trip():
    for lab in [(50.0, 20.0, -30.0), (90.0, 2.0, 8.0), (30.0, 0.0, 0.0)]:
        lstar, c, _ = linear_rgb_to_lch(lab_to_linear_rgb(*lab))
        assert abs(lstar - lab[0]) < 1e-6 and abs(c - np.hypot(lab[1], lab[2])) < 1e-6
    for y in (0.005, 0.05, 0.18, 0.9):
        assert abs(y_from_lightness(lightness_from_y(y)) - y) < 1e-9
    assert abs(lightness_from_y(0.18) - 49.5) < 0.1  # mid grey


@pytest.mark.parametrize("name", sorted(PALETTES))
def test_every_palette_stays_in_gamut_and_its_albedo_span(name):
    rgb, _, nir = _draws(name)
    assert rgb.min() >= 0.0 and rgb.max() <= 1.0 and nir.min() >= 0.0 and nir.max() <= 1.0
    lo, hi = PALETTES[name].albedo_span()
    y = rgb @ np.array([0.2126, 0.7152, 0.0722])
    assert y.min() >= lo - 1e-3 and y.max() <= hi + 1e-3


def test_wall_paint_is_mostly_white_and_muted():
    rgb, lch, nir = _draws("wall_paint")
    y = np.array([luminance(c) for c in rgb])
    assert np.mean(lch[:, 1] > 30.0) < 0.05  # saturated colours rare (documented 2 %)
    assert np.mean(lch[:, 1] < 15.0) > 0.8  # whites, off-whites, greys, muted tones
    assert 0.65 < np.median(y) < 0.85  # median LRV ~76 (white and off-white walls)
    assert np.mean(y > 0.6) > 0.7 and np.mean(y < 0.1) < 0.02
    assert np.median(nir) > 0.8  # TiO2 emulsion paint is NIR-bright


def test_ceiling_paint_is_white_as_lighting_standards_ask():
    """IES RP-1 asks 80 % or more of a ceiling, CIBSE 70-90 %: no dark or coloured ceilings."""
    rgb, lch, _ = _draws("ceiling_paint")
    y = np.array([luminance(c) for c in rgb])
    assert y.min() >= 0.65 and np.mean(y >= 0.7) > 0.95 and np.median(y) > 0.8
    assert lch[:, 1].max() <= 15.0 + 1e-6 and np.mean(lch[:, 1] < 8.0) > 0.9


def test_asphalt_is_dark_grey_fresh_to_aged():
    rgb, lch, nir = _draws("asphalt")
    y = np.array([luminance(c) for c in rgb])
    assert y.min() >= 0.04 - 1e-3 and y.max() <= 0.2 + 1e-3
    assert 0.06 < np.median(y) < 0.14 and lch[:, 1].max() < 3.5  # no green or purple roads
    assert nir.max() < 0.25


@pytest.mark.parametrize(
    "name,median_lo,median_hi",
    [
        ("wood", 0.2, 0.45),
        ("concrete", 0.3, 0.5),
        ("brick", 0.1, 0.25),
        ("fabric", 0.1, 0.3),
        ("leather", 0.05, 0.2),
        ("plastic", 0.15, 0.4),
        ("metal", 0.5, 0.7),
        ("stone", 0.25, 0.5),
        ("tiles", 0.4, 0.65),
    ],
)
def test_palette_luminance_medians(name, median_lo, median_hi):
    rgb, lch, _ = _draws(name)
    y = np.array([luminance(c) for c in rgb])
    assert median_lo < np.median(y) < median_hi, np.median(y)
    if name == "wood":  # yellow-orange to red-brown hues, never green or blue
        assert np.all((lch[:, 2] > 40) & (lch[:, 2] < 90))


def test_carbon_black_swatches_are_dark_in_nir():
    rgb, _, nir = _draws("plastic")
    y = np.array([luminance(c) for c in rgb])
    black = y < 0.05
    assert black.any() and nir[black].max() <= 0.06 + 1e-9 and np.median(nir[~black]) > 0.5


def test_albedo_range_restricts_the_draws():
    rgb, _, _ = _draws("wall_paint", (0.2, 0.5))
    y = np.array([luminance(c) for c in rgb])
    assert y.min() >= 0.2 - 1e-3 and y.max() <= 0.5 + 1e-3


def _recipe(tmp_path, material: str) -> Path:
    text = (ROOT / "scenes" / "tabletop.toml").read_text()
    start = text.index("[materials.paint]")
    end = text.index("[materials.", start + 1)
    path = tmp_path / "r.toml"
    path.write_text(text[:start] + "[materials.paint]\n" + material + "\n\n" + text[end:])
    return path


@pytest.mark.parametrize(
    "material,key,words",
    [
        ('palette = "wall_paint"\npalette_albedo = [0.6, 0.2]', "palette_albedo", "exceeds upper bound"),
        ('palette = "wall_paint"\npalette_albedo = [0.2, 1.5]', "palette_albedo", "within [0, 1]"),
        ('palette = "wall_paint"\npalette_albedo = [-0.1, 0.5]', "palette_albedo", "within [0, 1]"),
        ('palette = "asphalt"\npalette_albedo = [0.5, 0.9]', "palette_albedo", "no colour of palette"),
        ('palette = "wall_paint"\npalette_albedo = [0.2]', "palette_albedo", "expected [lo, hi]"),
        ('palette = "lavender"', "palette", "must be one of"),
        ('palette = "wood"\nbase_color = [0.5, 0.4, 0.3]', "base_color", "not both"),
        (
            "base_color = [0.5, 0.4, 0.3]\nnir_reflectance = 0.5\npalette_albedo = [0.1, 0.2]",
            "palette_albedo",
            "only goes with a palette",
        ),
    ],
)
def test_bad_palette_input_names_the_key(tmp_path, material, key, words):
    path = _recipe(tmp_path, material)
    with pytest.raises(RecipeError) as info:
        load_recipe(path)
    msg = str(info.value)
    assert msg.startswith(f"{path}: materials.paint.{key}:"), msg
    assert words in msg, msg


def test_palette_class_draws_colour_and_nir(tmp_path):
    path = _recipe(tmp_path, 'palette = "wall_paint"\npalette_albedo = [0.3, 0.9]\nroughness = 0.8')
    recipe = load_recipe(path)
    mats = [m for i in range(10) for m in sample(recipe, 0, i).materials if m.kind == "paint"]
    assert mats
    for m in mats:
        assert 0.3 - 1e-3 <= luminance(m.base_color) <= 0.9 + 1e-3 and 0.7 < m.nir_reflectance <= 1.0
    fixed = _recipe(tmp_path, 'palette = "wall_paint"\nnir_reflectance = 0.42')
    m = next(m for m in sample(load_recipe(fixed), 0, 0).materials if m.kind == "paint")
    assert m.nir_reflectance == 0.42


@pytest.mark.parametrize("name", ["indoor_room", "office", "kitchen", "street", "tabletop"])
def test_shipped_recipes_draw_walls_and_roads_from_palettes(name):
    recipe = load_recipe(ROOT / "scenes" / f"{name}.toml")
    assert any(m.get("palette") for m in recipe.materials.values())
    if name == "street":
        assert recipe.materials["asphalt"]["palette"] == "asphalt"
    else:
        assert recipe.materials["paint"]["palette"] == "wall_paint"
