"""The ``options`` of a format (``dtof import --option KEY=VALUE``, ``--intrinsics``): the reader
that records which keys a format's ``scan`` looked at (so an unread key is refused for every
format) and the parsers of the shared options (intrinsics, choices, depth range)."""

from __future__ import annotations

import dataclasses
from collections.abc import Sequence
from typing import ClassVar

import numpy as np

from frameio.camera import intrinsics
from frameio.errors import ConfigError


class _OptionsRead(dict):
    """The ``options`` a format's ``scan`` is handed, recording which keys it looked at, so that
    :func:`plan_import` refuses a key no format code read (a typo such as ``eigen_crop`` spelt
    ``eigencrop``, ``--intrinsics`` for a calibrated format) for every format, declared or not."""

    def __init__(self, *args):
        super().__init__(*args)
        self.keys_read: set[str] = set()

    def __getitem__(self, key):
        self.keys_read.add(key)
        return super().__getitem__(key)

    def get(self, key, default=None):
        self.keys_read.add(key)
        return super().get(key, default)

    def __contains__(self, key):
        self.keys_read.add(key)
        return super().__contains__(key)


def option_intrinsics(options: dict, default: np.ndarray) -> tuple[np.ndarray, str]:
    """``options["intrinsics"]`` (``"fx,fy,cx,cy"`` or a 3x3 list) or ``default``; and its origin.
    A malformed value is a :class:`ConfigError` naming the flag (not a data file): four finite
    numbers, focal lengths > 0."""
    value = options.get("intrinsics")
    if value is None:
        return default, "default"
    if isinstance(value, str):
        try:
            fx, fy, cx, cy = (float(x) for x in value.split(","))
        except ValueError:
            raise ConfigError(
                f"--intrinsics {value}: expected fx,fy,cx,cy (four numbers, pixels), found {value!r}"
            ) from None
        K = intrinsics(fx, fy, cx, cy)
    else:
        try:
            K = np.asarray(value, dtype=np.float64)
        except (TypeError, ValueError):
            K = np.zeros(0)
        if K.shape != (3, 3):
            raise ConfigError(f"--intrinsics: expected fx,fy,cx,cy or a 3x3 matrix, found {value!r}")
    if not np.isfinite(K).all() or K[0, 0] <= 0 or K[1, 1] <= 0:
        raise ConfigError(
            f"--intrinsics {value if isinstance(value, str) else K.tolist()}: expected finite values with "
            f"focal lengths fx, fy > 0 pixels, found fx={K[0, 0]:g}, fy={K[1, 1]:g}"
        )
    return K, "option"


def check_options(fmt: str, options: dict, allowed: dict[str, str]) -> dict:
    """``options`` when every key is one the format reads; ``allowed`` maps each key to what it
    means (quoted in the error). An unknown key (a typo, ``--intrinsics`` for a calibrated
    format) is a :class:`ConfigError` naming it, never silently ignored."""
    if isinstance(options, _OptionsRead):
        options.keys_read.update(allowed)  # declared: read when set
    unknown = sorted(set(options) - set(allowed))
    if unknown:
        reads = "; ".join(f"{k}: {v}" for k, v in allowed.items()) or "no options"
        raise ConfigError(f"{fmt}: unknown option {', '.join(unknown)} (this format reads {reads})")
    return options


def option_choice(fmt: str, options: dict, key: str, choices: Sequence, default):
    """``options[key]`` (or ``default``) when it is one of ``choices``; a :class:`ConfigError`
    naming the key, the value and the choices otherwise. Booleans also accept ``"true"`` /
    ``"false"`` (``--option KEY=VALUE`` as typed)."""
    value = options.get(key, default)
    if isinstance(value, str) and value.lower() in ("true", "false") and True in choices:
        value = value.lower() == "true"
    if value not in choices or (isinstance(value, bool) != any(isinstance(c, bool) for c in choices)):
        want = ", ".join(str(c).lower() if isinstance(c, bool) else str(c) for c in choices)
        raise ConfigError(f"{fmt}: option {key}={value!r} is not one of {want}")
    return value


DEPTH_RANGE_OPTIONS = {
    "min_depth": "ground truth at or below this depth is invalid, metres (default: the benchmark's own)",
    "max_depth": "ground truth at or beyond this depth is invalid, metres or none (default: the benchmark's)",
}
"""The options of :func:`option_depth_range`, for a format's ``OPTIONS``."""


def option_depth_range(
    fmt: str, options: dict, default_min: float = 0.0, default_max: float | None = None
) -> tuple[float, float | None]:
    """The valid ground-truth range ``(min_depth, max_depth)`` in metres: ground truth counts where
    ``min_depth < z < max_depth`` (``max_depth`` None = no cap), both strict as the benchmarks'
    evaluation code compares. The defaults are the benchmark's published protocol (each format's
    docstring names it); ``--option min_depth=M`` / ``max_depth=M`` (``none`` for no cap) change
    them. A value that is not a number >= 0, or ``max_depth <= min_depth``, is a
    :class:`ConfigError` naming the option."""

    def value(key, default):
        raw = options.get(key, default)
        if raw is None or (key == "max_depth" and isinstance(raw, str) and raw.lower() in ("none", "inf")):
            return None
        try:
            v = float(raw)
        except (TypeError, ValueError):
            v = float("nan")
        if isinstance(raw, bool) or not (v >= 0) or (key == "min_depth" and v == float("inf")):
            want = "a depth in metres >= 0" + (" or none" if key == "max_depth" else "")
            raise ConfigError(f"{fmt}: option {key}={raw!r}: expected {want}")
        return None if v == float("inf") else v

    lo, hi = value("min_depth", default_min), value("max_depth", default_max)
    lo = 0.0 if lo is None else lo
    if hi is not None and hi <= lo:
        raise ConfigError(f"{fmt}: option max_depth={hi:g} must be greater than min_depth={lo:g} (metres)")
    return lo, hi


def depth_in_range(z: np.ndarray, depth_range: tuple[float, float | None]) -> np.ndarray:
    """HxW bool: ``min_depth < z < max_depth`` (finite z; no upper bound when ``max_depth`` is None)."""
    lo, hi = depth_range
    z = np.asarray(z)
    ok = np.isfinite(z) & (z > lo)
    return ok & (z < hi) if hi is not None else ok


@dataclasses.dataclass(frozen=True)
class DepthRange:
    """A valid ground-truth range in metres: ground truth counts where ``min_m < z < max_m``
    (``max_m`` None = no cap), both strict, as the benchmarks' evaluation code compares.

    A benchmark format declares the range of its published evaluation once (its ``VALID_RANGE``;
    the module docstring names the source); ``scan`` reads this import's range with
    :meth:`from_options` (``--option min_depth=M`` / ``max_depth=M``, the :attr:`OPTIONS`) into
    each frame's ``meta["depth_range_m"]``, and ``load`` hands it back with :meth:`of_frame` as
    ``FrameData.depth_range``, which masks the ground truth with :meth:`mask` and records
    :meth:`as_list` as ``spec.json``'s ``valid_depth_range_m``."""

    min_m: float = 0.0
    max_m: float | None = None

    OPTIONS: ClassVar[dict[str, str]] = DEPTH_RANGE_OPTIONS
    """The options :meth:`from_options` reads, for a format's ``OPTIONS``."""

    def from_options(self, fmt: str, options: dict) -> list[float | None]:
        """``[min_m, max_m]`` of this import (JSON-able, for ``meta["depth_range_m"]``): this range
        unless ``options`` change it (:func:`option_depth_range`; a bad value is a
        :class:`ConfigError` naming the option)."""
        return list(option_depth_range(fmt, options, self.min_m, self.max_m))

    def of_frame(self, meta: dict) -> DepthRange:
        """The range ``scan`` recorded in a frame's ``meta``; this one for a record without it."""
        return DepthRange(*meta.get("depth_range_m", (self.min_m, self.max_m)))

    def mask(self, z: np.ndarray) -> np.ndarray:
        """HxW bool: ``min_m < z < max_m`` (finite z), :func:`depth_in_range`."""
        return depth_in_range(z, (self.min_m, self.max_m))

    def as_list(self) -> list[float | None]:
        """``[min_m, max_m]``, as ``spec.json`` records it (``valid_depth_range_m``)."""
        return [self.min_m, self.max_m]
