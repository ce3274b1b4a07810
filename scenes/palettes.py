"""Measured colour palettes: a material class with ``palette = "<name>"`` draws its base colour from
the real-world distribution of that material family instead of a uniform RGB box (plain numpy).

A palette is a weighted table of swatches, each a region of CIELAB (D65): a lightness range
``L*``, a chroma range ``C*ab`` and a hue-angle range ``h`` (degrees). A draw picks a swatch by
weight, then L*, C* and h uniformly inside it, and converts to linear sRGB (chroma is reduced,
at the same L*, until the colour is inside the sRGB gamut). Lightness fixes the luminance albedo
(CIE Y, what paint makers publish as LRV / 100): ``Y = ((L* + 16) / 116)^3``. Every draw takes the
same number of random numbers, whatever the palette.

Sources of the ranges (values read from them and rounded; not copied tables):

- Wall paint: paint makers publish the light reflectance value (LRV = Y x 100) of each colour;
  real paints span LRV ~5 (deepest black) to ~92-95 (the whitest whites), "safe" white walls
  ~70-90, and the colours sold and painted most are whites, off-whites, greys and greige (LRV
  60-90); saturated accent colours are a small share (LRV charts of Benjamin Moore, Sherwin-
  Williams, PPG as summarised by e.g. e-designcompany.com/what-is-light-reflectance-value-of-colour,
  villepaintersinc.com/light-reflective-value-of-paint). Chroma of real surface colours is bounded
  by Pointer's gamut (Pointer 1980, Color Res. Appl. 5:145); muted tones are C* < 25.
- Ceiling paint: ceilings are painted white or off-white ("ceiling white", LRV 80-93), and
  lighting design asks them to be: the IES (ANSI/IES RP-1, office lighting) recommends ceiling
  reflectances of 80 % or more and CIBSE (SLL Code for Lighting) 0.7-0.9, against 0.5-0.7 for
  walls. So the ceiling palette is the wall palette's whites and light greys, with muted tones a
  small share and no deep or saturated colours.
- Concrete, asphalt, stone, soil: the DONTNOD albedo chart (linear albedo; reproduced at
  docs.studio-397.com "PBR authoring"): new asphalt 0.04-0.05, aged 0.10-0.18, new concrete
  0.40-0.55, aged concrete 0.20-0.30, white cement 0.70-0.80, rock 0.30-0.40, red/brown roof
  tiles 0.10-0.35. Asphalt here spans fresh (Y 0.04-0.08) to aged (0.10-0.20) with C* < 3.
- Wood: CIELAB measurements of wood species (24 central European species: Eur. J. Wood Wood
  Prod. 2016, doi:10.1007/s00107-016-1108-0; beech: Liu et al. 2005, Ann. For. Sci. 62:625; oak:
  Defoirdt et al. 2012, Ann. For. Sci. 69:939; 60 species: J. Wood Sci. 2020,
  doi:10.1186/s10086-020-01883-2): spruce/pine/maple/birch L* 72-85, beech 68-75, oak 60-70,
  cherry/teak 50-62, walnut 38-50, dark-stained/wenge 25-35; a* 3-12, b* 15-28 (C* 15-30, hue
  55-80 deg). Varnish and age darken and warm them (the lower ends).
- Metals: the specular colour (F0, linear) of the usual metals (Hoffman, "Physics and Math of
  Shading", SIGGRAPH 2015 course; the same values in physicallybased.info): aluminium
  (0.91, 0.92, 0.92), silver (0.97, 0.96, 0.91), chromium (0.55, 0.56, 0.55), iron/steel
  (0.53, 0.51, 0.50), nickel (0.66, 0.61, 0.53), titanium (0.54, 0.50, 0.45), brass
  (0.91, 0.78, 0.42), copper (0.96, 0.64, 0.54), gold (1.0, 0.77, 0.34).
- Car paint: colour shares of new cars (Axalta Global Automotive Colour Popularity Report, 2021-2023:
  white ~35 %, black ~19 % (the recipes' black-paint class), grey ~18 %, silver ~8 %, blue ~8 %,
  red ~6 %, brown/beige ~3 %, green ~2 %, yellow/orange/other ~1-2 %).
- Fabrics, leather, plastics, tiles, brick: albedo ranges of the DONTNOD chart and the Pointer
  bound above, with the share of neutral/muted colours of upholstery, flooring and household
  plastics estimated (not measured here) from product catalogues: the weights of those palettes
  are estimates, the L* ranges are in the measured albedo ranges.

The NIR reflectance of a palette colour (when the class gives no ``nir_reflectance``) follows the
visible->NIR relations of :data:`scenes.materials.VISIBLE_TO_NIR` (USGS v7 / ECOSTRESS spectra) for
the palette's family; a swatch may name another relation or an absolute NIR range (carbon-black
plastics and textiles: dark in NIR whatever the dye).
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np

from scenes.materials import VISIBLE_TO_NIR

# --------------------------------------------------------------------------- colour conversions

_M_XYZ_TO_RGB = np.array(
    [
        [3.2404542, -1.5371385, -0.4985314],
        [-0.9692660, 1.8760108, 0.0415560],
        [0.0556434, -0.2040259, 1.0572252],
    ]
)
_M_RGB_TO_XYZ = np.linalg.inv(_M_XYZ_TO_RGB)
_MX = _M_XYZ_TO_RGB.tolist()
_WHITE = np.array([0.95047, 1.0, 1.08883])  # D65
_LUMA = np.array([0.2126, 0.7152, 0.0722])


def luminance(rgb) -> float:
    """CIE Y (the luminance albedo) of a linear sRGB colour."""
    return float(np.dot(np.asarray(rgb, dtype=np.float64), _LUMA))


def lightness_from_y(y: float) -> float:
    """CIE L* of a luminance Y (0..1)."""
    y = min(max(float(y), 0.0), 1.0)
    return 116.0 * y ** (1.0 / 3.0) - 16.0 if y > 216.0 / 24389.0 else y * 24389.0 / 27.0


def y_from_lightness(lstar: float) -> float:
    """CIE Y of a lightness L* (0..100)."""
    f = (float(lstar) + 16.0) / 116.0
    return f**3 if f**3 > 216.0 / 24389.0 else float(lstar) * 27.0 / 24389.0


def lab_to_linear_rgb(lstar: float, a: float, b: float) -> np.ndarray:
    """Linear sRGB (D65) of a CIELAB colour, unclipped."""
    return np.array(_lab_rgb(lstar, a, b))


def _lab_rgb(lstar: float, a: float, b: float) -> tuple[float, float, float]:
    fy = (lstar + 16.0) / 116.0
    eps = 6.0 / 29.0

    def inv(f: float) -> float:
        return f * f * f if f > eps else 3 * eps * eps * (f - 4.0 / 29.0)

    x, y, z = inv(fy + a / 500.0) * 0.95047, inv(fy), inv(fy - b / 200.0) * 1.08883
    m = _MX
    return (
        m[0][0] * x + m[0][1] * y + m[0][2] * z,
        m[1][0] * x + m[1][1] * y + m[1][2] * z,
        m[2][0] * x + m[2][1] * y + m[2][2] * z,
    )


def linear_rgb_to_lch(rgb) -> tuple[float, float, float]:
    """(L*, C*ab, h degrees) of a linear sRGB colour."""
    xyz = _M_RGB_TO_XYZ @ np.asarray(rgb, dtype=np.float64) / _WHITE
    eps = 216.0 / 24389.0
    f = np.where(xyz > eps, np.cbrt(np.maximum(xyz, 0.0)), (24389.0 / 27.0 * xyz + 16.0) / 116.0)
    lstar, a, b = 116.0 * f[1] - 16.0, 500.0 * (f[0] - f[1]), 200.0 * (f[1] - f[2])
    return float(lstar), float(math.hypot(a, b)), float(math.degrees(math.atan2(b, a)) % 360.0)


def _in_gamut_rgb(lstar: float, chroma: float, hue_deg: float) -> np.ndarray:
    """The colour at (L*, h) with the largest chroma <= ``chroma`` inside the sRGB cube."""
    ch, sh = math.cos(math.radians(hue_deg)), math.sin(math.radians(hue_deg))

    def inside(c: float) -> bool:
        rgb = _lab_rgb(lstar, c * ch, c * sh)
        return min(rgb) >= 0.0 and max(rgb) <= 1.0

    lo = chroma
    if not inside(chroma):
        lo, hi = 0.0, chroma  # bisection on chroma (grey at L* <= 100 is always inside)
        for _ in range(12):
            mid = 0.5 * (lo + hi)
            lo, hi = (mid, hi) if inside(mid) else (lo, mid)
    return np.clip(np.array(_lab_rgb(lstar, lo * ch, lo * sh)), 0.0, 1.0)


# --------------------------------------------------------------------------- palettes


@dataclasses.dataclass(frozen=True)
class Swatch:
    """One weighted region of CIELAB in a palette."""

    name: str
    """What it stands for (``warm off-white``, ``oak``)."""
    lightness: tuple[float, float]
    """L* range, 0..100."""
    chroma: tuple[float, float]
    """C*ab range, >= 0."""
    hue_deg: tuple[float, float]
    """Hue-angle range, degrees (may wrap past 360)."""
    weight: float
    """Relative frequency in the palette."""
    nir: str | tuple[float, float] = ""
    """NIR rule: "" = the palette's relation, a VISIBLE_TO_NIR family, or an absolute range."""


@dataclasses.dataclass(frozen=True)
class Palette:
    """A measured colour distribution of one material family."""

    name: str
    nir_family: str
    """The :data:`scenes.materials.VISIBLE_TO_NIR` relation for NIR reflectance."""
    swatches: tuple[Swatch, ...]

    def albedo_span(self) -> tuple[float, float]:
        """Smallest and largest luminance albedo Y the palette can draw."""
        return (
            y_from_lightness(min(s.lightness[0] for s in self.swatches)),
            y_from_lightness(max(s.lightness[1] for s in self.swatches)),
        )


def _rgb_swatch(name, rgb, weight, dl=3.0, dc=0.15, dh=4.0, nir="") -> Swatch:
    """A swatch around a measured linear RGB colour: L* +- dl, C* +- dc (relative), h +- dh."""
    lstar, c, h = linear_rgb_to_lch(rgb)
    return Swatch(
        name,
        (lstar - dl, min(lstar + dl, 100.0)),
        (c * (1 - dc), c * (1 + dc)),
        (h - dh, h + dh),
        weight,
        nir,
    )


ANY = (0.0, 360.0)
_CARBON = (0.02, 0.06)  # carbon-black pigment: dark at 905-940 nm (USGS v7 / ECOSTRESS)

PALETTES: dict[str, Palette] = {
    "wall_paint": Palette(
        "wall_paint",
        "plaster",
        (
            Swatch("white", (93.0, 97.0), (0.0, 3.0), ANY, 0.30),  # LRV 83-93
            Swatch("warm off-white", (88.0, 95.0), (3.0, 10.0), (60.0, 100.0), 0.22),
            Swatch("cool off-white", (88.0, 95.0), (2.0, 7.0), (180.0, 280.0), 0.07),
            Swatch("greige / beige", (70.0, 88.0), (4.0, 14.0), (55.0, 95.0), 0.14),
            Swatch("light grey", (72.0, 90.0), (0.0, 5.0), ANY, 0.10),
            Swatch("mid grey / taupe", (45.0, 72.0), (0.0, 8.0), ANY, 0.05),
            Swatch("muted colour", (55.0, 88.0), (8.0, 25.0), ANY, 0.09),
            Swatch("deep muted", (30.0, 55.0), (5.0, 25.0), ANY, 0.01),
            Swatch("saturated accent", (35.0, 75.0), (30.0, 60.0), ANY, 0.02),
        ),
    ),
    "ceiling_paint": Palette(
        "ceiling_paint",
        "plaster",
        (
            Swatch("white", (93.0, 97.0), (0.0, 3.0), ANY, 0.62),  # LRV 83-93
            Swatch("warm off-white", (91.0, 95.0), (3.0, 8.0), (60.0, 100.0), 0.2),  # LRV 79-88
            Swatch("cool off-white", (91.0, 95.0), (2.0, 6.0), (180.0, 280.0), 0.06),
            Swatch("light grey", (88.0, 92.0), (0.0, 4.0), ANY, 0.08),  # LRV 72-80
            Swatch("muted colour", (86.0, 91.0), (5.0, 15.0), ANY, 0.04),  # LRV 68-78
        ),
    ),
    "wood": Palette(
        "wood",
        "wood",
        (
            Swatch("spruce / pine / maple / birch", (72.0, 85.0), (18.0, 30.0), (70.0, 82.0), 0.25),
            Swatch("beech", (66.0, 75.0), (18.0, 26.0), (60.0, 72.0), 0.15),
            Swatch("oak", (58.0, 70.0), (20.0, 30.0), (68.0, 78.0), 0.25),
            Swatch("cherry / teak / mahogany", (45.0, 62.0), (22.0, 34.0), (50.0, 65.0), 0.15),
            Swatch("walnut", (36.0, 50.0), (12.0, 22.0), (58.0, 72.0), 0.12),
            Swatch("dark stained / wenge", (25.0, 36.0), (5.0, 14.0), (50.0, 70.0), 0.08),
        ),
    ),
    "tiles": Palette(
        "tiles",
        "generic",
        (
            Swatch("white glazed", (88.0, 95.0), (0.0, 5.0), ANY, 0.30),
            Swatch("cream / beige", (75.0, 88.0), (6.0, 16.0), (65.0, 90.0), 0.20),
            Swatch("grey porcelain", (45.0, 80.0), (0.0, 5.0), ANY, 0.25),
            Swatch("terracotta", (45.0, 60.0), (25.0, 38.0), (40.0, 55.0), 0.10),
            Swatch("anthracite / black", (20.0, 35.0), (0.0, 4.0), ANY, 0.08),
            Swatch("coloured glaze", (40.0, 75.0), (15.0, 40.0), ANY, 0.07),
        ),
    ),
    "stone": Palette(
        "stone",
        "stone",
        (
            Swatch("white marble / limestone", (80.0, 92.0), (1.0, 8.0), (60.0, 95.0), 0.30),
            Swatch("grey granite", (45.0, 70.0), (0.0, 5.0), ANY, 0.30),
            Swatch("sandstone / travertine", (65.0, 80.0), (10.0, 22.0), (65.0, 85.0), 0.20),
            Swatch("black granite / slate", (20.0, 35.0), (0.0, 4.0), ANY, 0.20),
        ),
    ),
    "brick": Palette(
        "brick",
        "brick",
        (
            Swatch("red brick", (38.0, 55.0), (22.0, 35.0), (35.0, 50.0), 0.55),
            Swatch("brown brick", (32.0, 48.0), (12.0, 24.0), (45.0, 65.0), 0.25),
            Swatch("yellow / buff brick", (55.0, 72.0), (18.0, 30.0), (65.0, 85.0), 0.20),
        ),
    ),
    "concrete": Palette(
        "concrete",
        "concrete",
        (  # DONTNOD: aged 0.2-0.3 (L* 52-62), new 0.4-0.55 (L* 69-79), white cement 0.7-0.8
            Swatch("aged concrete", (51.0, 62.0), (0.0, 5.0), (60.0, 100.0), 0.45),
            Swatch("new concrete", (69.0, 79.0), (0.0, 5.0), (60.0, 100.0), 0.45),
            Swatch("white cement", (87.0, 91.5), (0.0, 4.0), (60.0, 100.0), 0.10),
        ),
    ),
    "asphalt": Palette(
        "asphalt",
        "asphalt",
        (  # fresh Y 0.04-0.08 (L* 24-34), aged 0.10-0.20 (L* 38-52)
            Swatch("fresh asphalt", (24.0, 34.0), (0.0, 2.5), ANY, 0.45),
            Swatch("aged asphalt", (38.0, 51.8), (0.0, 3.0), (50.0, 110.0), 0.55),
        ),
    ),
    "fabric": Palette(
        "fabric",
        "fabric",
        (
            Swatch("grey", (35.0, 75.0), (0.0, 5.0), ANY, 0.25),
            Swatch("beige / cream / oatmeal", (65.0, 88.0), (6.0, 18.0), (60.0, 90.0), 0.22),
            Swatch("brown / taupe", (30.0, 55.0), (6.0, 20.0), (45.0, 75.0), 0.12),
            Swatch("navy / denim", (20.0, 45.0), (12.0, 30.0), (255.0, 290.0), 0.10),
            Swatch("charcoal / black", (12.0, 28.0), (0.0, 4.0), ANY, 0.10, _CARBON),
            Swatch("muted colour", (35.0, 70.0), (10.0, 28.0), ANY, 0.15),
            Swatch("saturated colour", (30.0, 65.0), (30.0, 55.0), ANY, 0.06),
        ),
    ),
    "leather": Palette(
        "leather",
        "leather",
        (
            Swatch("tan / cognac", (40.0, 58.0), (25.0, 38.0), (50.0, 65.0), 0.35),
            Swatch("dark brown", (22.0, 38.0), (10.0, 22.0), (45.0, 65.0), 0.30),
            Swatch("black", (12.0, 22.0), (0.0, 3.0), ANY, 0.25),
            Swatch("cream / grey", (65.0, 85.0), (2.0, 12.0), (60.0, 95.0), 0.10),
        ),
    ),
    "plastic": Palette(
        "plastic",
        "plastic",
        (
            Swatch("white", (85.0, 95.0), (0.0, 5.0), ANY, 0.25),
            Swatch("black", (12.0, 25.0), (0.0, 3.0), ANY, 0.25, _CARBON),
            Swatch("grey", (40.0, 75.0), (0.0, 5.0), ANY, 0.20),
            Swatch("muted colour", (40.0, 80.0), (10.0, 30.0), ANY, 0.15),
            Swatch("saturated colour", (35.0, 70.0), (35.0, 70.0), ANY, 0.15),
        ),
    ),
    "metal": Palette(
        "metal",
        "metal",
        (
            _rgb_swatch("aluminium", (0.91, 0.92, 0.92), 0.30),
            _rgb_swatch("stainless / chromium", (0.55, 0.56, 0.55), 0.30),
            _rgb_swatch("iron / steel", (0.53, 0.51, 0.50), 0.15),
            _rgb_swatch("nickel", (0.66, 0.61, 0.53), 0.05),
            _rgb_swatch("titanium", (0.54, 0.50, 0.45), 0.04),
            _rgb_swatch("silver", (0.97, 0.96, 0.91), 0.04, dl=2.0),
            _rgb_swatch("brass", (0.91, 0.78, 0.42), 0.05),
            _rgb_swatch("copper", (0.96, 0.64, 0.54), 0.04),
            _rgb_swatch("gold", (1.0, 0.77, 0.34), 0.03, dl=2.0),
        ),
    ),
    "car_paint": Palette(
        "car_paint",
        "plaster",  # TiO2/primer-backed paints: bright in NIR whatever the dye
        (
            Swatch("white", (88.0, 95.0), (0.0, 4.0), ANY, 0.35),
            Swatch("grey", (35.0, 60.0), (0.0, 4.0), ANY, 0.18),
            Swatch("silver", (65.0, 80.0), (0.0, 3.0), ANY, 0.08),
            Swatch("blue", (20.0, 45.0), (20.0, 45.0), (255.0, 290.0), 0.08),
            Swatch("red", (30.0, 45.0), (40.0, 65.0), (25.0, 40.0), 0.06),
            Swatch("brown / beige", (35.0, 70.0), (8.0, 25.0), (50.0, 80.0), 0.03),
            Swatch("green", (25.0, 50.0), (15.0, 35.0), (130.0, 170.0), 0.02),
            Swatch("yellow / orange", (60.0, 80.0), (50.0, 75.0), (55.0, 90.0), 0.01),
        ),
    ),
}
"""name -> palette (module docstring for the sources)."""

_NIR_EXTRA: dict[str, tuple[float, float]] = {
    # dyed or TiO2-filled plastics 0.5-0.9 at 905-940 nm whatever the visible colour (the module
    # docstring of scenes/materials.py); carbon-black swatches carry their own range.
    "plastic": (0.5, 0.4),
}


def palette_nir(palette: str, swatch: Swatch, rgb, u: float) -> float:
    """NIR reflectance of a palette colour: the swatch's absolute range at ``u`` (0..1), else the
    family's visible->NIR relation at the colour's luminance."""
    if isinstance(swatch.nir, tuple):
        lo, hi = swatch.nir
        return float(lo + (hi - lo) * u)
    family = swatch.nir or PALETTES[palette].nir_family
    a, b = _NIR_EXTRA.get(family) or VISIBLE_TO_NIR.get(family, VISIBLE_TO_NIR["generic"])
    return float(min(max(a + b * luminance(rgb), 0.0), 1.0))


def albedo_problem(palette: str, lo: float, hi: float) -> str:
    """Why the luminance-albedo range [lo, hi] cannot restrict ``palette`` ("" when it can)."""
    if not 0.0 <= lo <= 1.0 or not 0.0 <= hi <= 1.0:
        return f"albedo must be within [0, 1], got [{lo:g}, {hi:g}]"
    if lo > hi:
        return f"lower bound {lo:g} exceeds upper bound {hi:g}"
    if not _eligible(PALETTES[palette], lo, hi):
        a, b = PALETTES[palette].albedo_span()
        return (
            f"no colour of palette {palette!r} has an albedo in [{lo:g}, {hi:g}] (it spans {a:.3g}..{b:.3g})"
        )
    return ""


def _eligible(p: Palette, lo: float, hi: float):
    """(swatch, L* range clipped to the albedo range) of the swatches that overlap it."""
    l_lo, l_hi = lightness_from_y(lo), lightness_from_y(hi)
    out = []
    for s in p.swatches:
        a, b = max(s.lightness[0], l_lo), min(s.lightness[1], l_hi)
        if a <= b and s.weight > 0:
            out.append((s, (a, b)))
    return out


def sample_palette(
    palette: str, rng: np.random.Generator, albedo: tuple[float, float] = (0.0, 1.0)
) -> tuple[tuple[float, float, float], float]:
    """A linear sRGB colour of ``palette`` whose luminance albedo lies in ``albedo``, and its NIR
    reflectance by the palette's relation. Draws five numbers from ``rng`` whatever the palette."""
    p = PALETTES[palette]
    u = rng.uniform(size=5)
    eligible = _eligible(p, *albedo)
    if not eligible:
        raise ValueError(albedo_problem(palette, *albedo))
    w = np.array([s.weight for s, _ in eligible])
    k = min(int(np.searchsorted(np.cumsum(w) / w.sum(), u[0], side="right")), len(eligible) - 1)
    s, (l_lo, l_hi) = eligible[k]
    lstar = l_lo + (l_hi - l_lo) * u[1]
    chroma = s.chroma[0] + (s.chroma[1] - s.chroma[0]) * u[2]
    hue = (s.hue_deg[0] + (s.hue_deg[1] - s.hue_deg[0]) * u[3]) % 360.0
    rgb = _in_gamut_rgb(lstar, chroma, hue)
    color = tuple(float(round(x, 9)) for x in rgb)
    return color, palette_nir(palette, s, rgb, float(u[4]))
