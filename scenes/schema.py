"""The vocabulary recipes are written in and validated into: a schema :class:`Field` and the short
constructors that field tables are written with, a validated distribution :class:`Dist`, the
validated :class:`Recipe`, :class:`RecipeError`, and how a layout declares its tables and its
generator (:class:`Table`, :class:`Layout`).

The common tables and the validation are in ``scenes/recipe.py``; each layout's tables stand with
its generator in ``scenes/layouts/<layout>.py``. The modules that validate or build a scene import
this one, and it imports none of them.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Callable, Mapping
from typing import Any

import numpy as np

from frameio.errors import UserError
from scenes.assets import AssetLibrary


class RecipeError(UserError):
    """A recipe file is invalid. The message names the file and the key path at fault."""


# --------------------------------------------------------------------------- distributions


@dataclasses.dataclass(frozen=True)
class Dist:
    """A validated distribution of one scalar (float or int), colour or material-class field."""

    kind: str
    """``const``, ``uniform``, ``loguniform``, ``normal``, ``choice``, ``int``."""
    params: tuple
    """Parameters of ``kind`` (the recipe syntax of each: ``scenes/recipe.py``)."""
    lo: float
    """Lower bound of the field (normal draws are clipped to it)."""
    hi: float
    """Upper bound of the field."""
    weights: tuple[float, ...] = ()
    """Normalised choice weights (empty = equal)."""
    integer: bool = False
    """Whether the field is an integer."""

    def sample(self, rng: np.random.Generator):
        k, p = self.kind, self.params
        if k == "const":
            return p[0]
        if k == "choice":
            i = int(rng.choice(len(p), p=np.asarray(self.weights) if self.weights else None))
            return p[i]
        if k == "int":
            return int(rng.integers(p[0], p[1] + 1))
        if k == "uniform":
            if isinstance(p[0], tuple):
                return tuple(float(rng.uniform(a, b)) for a, b in zip(p[0], p[1]))
            return float(rng.uniform(p[0], p[1]))
        if k == "loguniform":
            return float(math.exp(rng.uniform(math.log(p[0]), math.log(p[1]))))
        if k == "normal":
            return float(np.clip(rng.normal(p[0], p[1]), self.lo, self.hi))
        raise AssertionError(k)

    def support(self) -> tuple[float, float]:
        """Smallest and largest value a numeric distribution can produce."""
        if self.kind in ("const", "choice"):
            return min(self.params), max(self.params)
        if self.kind == "normal":
            return self.lo, self.hi
        return self.params[0], self.params[1]


# --------------------------------------------------------------------------- fields


@dataclasses.dataclass(frozen=True)
class Field:
    """Schema entry of one recipe key."""

    kind: str
    """``float``, ``int``, ``color``, ``material``, ``shape``, ``pattern``, ``str``, ``bool``, ``path``,
    ``range`` (a ``[lo, hi]`` pair within lo..hi)."""
    lo: float = -math.inf
    """Smallest allowed value (numbers)."""
    hi: float = math.inf
    """Largest allowed value (numbers)."""
    default: Any = None
    """Used when the key is absent; ``None`` = required."""
    doc: str = ""
    """Unit and meaning, shown in docs/studio.md."""
    choices: tuple[str, ...] = ()
    """Allowed strings for ``str`` fields."""


def F(lo, hi, default=None, doc=""):  # noqa: N802 - short schema constructors read like a table
    return Field("float", lo, hi, default, doc)


def I(lo, hi, default=None, doc=""):  # noqa: N802, E743
    return Field("int", lo, hi, default, doc)


def C(default=None, doc=""):  # noqa: N802
    return Field("color", 0.0, 1.0, default, doc)


def M(default=None, doc=""):  # noqa: N802
    return Field("material", default=default, doc=doc)


PRIMITIVES = ("box", "cylinder", "sphere", "cone", "torus", "blob")


ALL_PRIMITIVES = {"choice": list(PRIMITIVES)}


def S(doc=""):  # noqa: N802
    return Field("shape", default=ALL_PRIMITIVES, doc=doc)


def CHOICE(choices: tuple[str, ...], doc: str = "") -> Field:  # noqa: N802
    """A ``str`` key that takes one of ``choices``; the first is its default."""
    return Field("str", default=choices[0], choices=tuple(choices), doc=doc)


def SAME(key: str, doc: str = "") -> Field:  # noqa: N802
    """A material key that defaults to the class drawn for ``key`` of the same section."""
    return Field("material", default=f"@{key}", doc=doc)


# --------------------------------------------------------------------------- recipe


@dataclasses.dataclass(frozen=True)
class Recipe:
    """A validated recipe: sections of :class:`Dist` / plain values, plus material classes."""

    name: str
    """``[recipe] name``."""
    layout: str
    """A name of :data:`scenes.layouts.LAYOUTS` (room, office, kitchen, street, tabletop)."""
    path: str
    """The TOML file it came from."""
    sha256: str
    """SHA-256 of the file's bytes."""
    sections: Mapping[str, Mapping[str, Any]]
    """section -> key -> Dist or plain value (str/bool/path)."""
    materials: Mapping[str, Mapping[str, Dist]]
    """material class -> field -> Dist."""
    assets: AssetLibrary = AssetLibrary()
    """The scanned ``[assets]`` folders (empty when the recipe names none)."""

    def get(self, section: str, key: str):
        return self.sections[section][key]

    def draw(self, section: str, key: str, rng: np.random.Generator):
        value = self.sections[section][key]
        return value.sample(rng) if isinstance(value, Dist) else value


# --------------------------------------------------------------------------- layouts


@dataclasses.dataclass(frozen=True, eq=False)
class Table:
    """The fields of one recipe section that a layout reads (compared by identity: layouts that share
    a table, like the room shell, hold the same object)."""

    section: str
    """The ``[section]`` of the recipe."""
    fields: Mapping[str, Field]
    """key -> schema entry, in the order the keys are validated and documented."""
    part: str = ""
    """What of the section this table is, where a layout merges several into one section (``the
    shell``, ``contents``); the heading of its table in docs/studio.md names it."""


@dataclasses.dataclass(frozen=True)
class Layout:
    """A scene layout: its recipe tables and its generator (``scenes.layouts`` registers them)."""

    name: str
    """The ``[recipe] layout`` that selects it."""
    tables: tuple[Table, ...]
    """The layout's sections after the common ones; tables of one section are merged in order."""
    generate: Callable[[Any], tuple]
    """``generate(builder) -> (pose_sampler, world, lights)``: adds the materials and objects to the
    :class:`scenes.builder.Builder`; ``pose_sampler(rng)`` returns ``((x, y, z), yaw_deg)`` or,
    for look-at cameras that fix the pitch, ``((x, y, z), yaw_deg, pitch_deg)``."""
    camera: Mapping[str, Field] = dataclasses.field(default_factory=dict)
    """``[camera]`` keys of this layout only (appended after the common ones)."""
    camera_replaces: tuple[str, ...] = ()
    """Common ``[camera]`` keys this layout does not take (its ``camera`` keys replace them)."""
