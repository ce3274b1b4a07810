"""Believable small objects for clutter: mugs, bottles, cans, books, sheets of paper, coiled cables
and balls, each a few of the studio's primitives in the proportions of real products.

A recipe names them among its clutter shapes (``clutter_shapes`` / ``object_shapes``, beside the
bare primitives of ``scenes.schema.PRIMITIVES``); :func:`parts` lays one out in its own frame
(x, y on the surface it stands on, z up from it, metres), and ``scenes.builder.Builder.primitive``
places the parts, all of the object's one material, as separate instances of one group.

Sizes are drawn from catalogue ranges (the ranges below: a mug holds 0.25-0.35 l, a drinks can is
ISO 53-66 mm across, books are A5 to A4 hardbacks and paperbacks, paper is A4 or US letter) and
scaled down uniformly only when the object's footprint would exceed ``cap_m``, the room the
caller has for it (a shelf's depth, a desk top).
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np

OBJECTS = ("mug", "bottle", "can", "book", "papers", "cable", "ball")
"""Object kinds :func:`parts` builds, in the vocabulary of clutter shapes."""


class Part(NamedTuple):
    """One primitive of an object, in the object's frame."""

    shape: str
    centre_m: tuple[float, float, float]
    """(x, y, z) of its centre; z measured up from the surface the object stands on."""
    size_m: tuple[float, float, float]
    rotation_deg: tuple[float, float, float] = (0.0, 0.0, 0.0)
    """Its own XYZ rotation, before the object's yaw."""


def _mug(rng) -> list[Part]:
    d, h = rng.uniform(0.075, 0.09), rng.uniform(0.085, 0.105)
    ring, t = rng.uniform(0.5, 0.65) * h, rng.uniform(0.009, 0.013)
    return [
        Part("cylinder", (0.0, 0.0, h / 2), (d, d, h)),
        # the handle: a ring standing in the x-z plane, half of it inside the body
        Part("torus", (d / 2 + ring / 2 - 1.5 * t, 0.0, 0.55 * h), (ring, ring, t), (90.0, 0.0, 0.0)),
    ]


def _bottle(rng) -> list[Part]:
    d, h = rng.uniform(0.06, 0.09), rng.uniform(0.2, 0.32)
    body, shoulder = 0.62 * h, 0.22 * h
    neck_d = rng.uniform(0.28, 0.38) * d
    cap_h = rng.uniform(0.015, 0.025)
    neck_h = h - body - cap_h
    return [
        Part("cylinder", (0.0, 0.0, body / 2), (d, d, body)),
        Part("cone", (0.0, 0.0, body + shoulder / 2), (d, d, shoulder)),
        Part("cylinder", (0.0, 0.0, body + neck_h / 2), (neck_d, neck_d, neck_h)),
        Part("cylinder", (0.0, 0.0, h - cap_h / 2), (1.15 * neck_d, 1.15 * neck_d, cap_h)),
    ]


def _can(rng) -> list[Part]:
    d, h = rng.uniform(0.053, 0.066), rng.uniform(0.115, 0.168)
    rim = 0.004
    return [
        Part("cylinder", (0.0, 0.0, (h - rim) / 2), (d, d, h - rim)),
        Part("torus", (0.0, 0.0, h - rim / 2), (0.93 * d, 0.93 * d, rim)),
    ]


def _book(rng, z0: float = 0.0, dx: float = 0.0, dy: float = 0.0, yaw: float = 0.0) -> list[Part]:
    """A closed book lying flat: a spine of the full thickness on its left edge, two boards from the
    spine to the fore-edge, and a page block between them set back 3-5 mm (no two outer faces are
    coplanar: a ray tracer would pick either surface of a coplanar pair by rounding)."""
    w, length, t = rng.uniform(0.13, 0.21), rng.uniform(0.19, 0.30), rng.uniform(0.012, 0.05)
    board = min(0.0025, t / 6)
    c, s = math.cos(math.radians(yaw)), math.sin(math.radians(yaw))

    def at(x, y):
        return (dx + c * x - s * y, dy + s * x + c * y)

    rot = (0.0, 0.0, yaw)
    cover_x = board / 2  # the boards run from the spine's inner face to the fore-edge
    pages_w = w - board - 0.005
    return [
        Part("box", (*at(cover_x, 0.0), z0 + board / 2), (w - board, length, board), rot),
        Part("box", (*at(cover_x, 0.0), z0 + t - board / 2), (w - board, length, board), rot),
        Part("box", (*at(-w / 2 + board / 2, 0.0), z0 + t / 2), (board, length, t), rot),
        Part(
            "box",
            (*at(-w / 2 + board + pages_w / 2, 0.0), z0 + t / 2),
            (pages_w, length - 0.006, t - 2 * board),
            rot,
        ),
    ]


def _books(rng) -> list[Part]:
    """One to three books, stacked a little askew."""
    out: list[Part] = []
    z = 0.0
    for _ in range(int(rng.integers(1, 4))):
        book = _book(rng, z, rng.uniform(-0.01, 0.01), rng.uniform(-0.01, 0.01), rng.uniform(-12.0, 12.0))
        out += book
        z = book[1].centre_m[2] + book[1].size_m[2] / 2
    return out


def _papers(rng) -> list[Part]:
    """One to four stacks of A4 or US-letter sheets (0.1 mm a sheet), shuffled."""
    w, length = (0.210, 0.297) if rng.uniform() < 0.7 else (0.216, 0.279)
    out, z = [], 0.0
    for _ in range(int(rng.integers(1, 5))):
        t = 0.0001 * int(rng.integers(1, 60))
        yaw = rng.uniform(-15.0, 15.0)
        out.append(
            Part(
                "box",
                (rng.uniform(-0.03, 0.03), rng.uniform(-0.03, 0.03), z + t / 2),
                (w, length, t),
                (0, 0, yaw),
            )
        )
        z += t
    return out


def _cable(rng) -> list[Part]:
    """A coiled cable lying flat (2-4 loops) with a loose end."""
    d, t = rng.uniform(0.1, 0.22), rng.uniform(0.004, 0.008)
    out = []
    for k in range(int(rng.integers(2, 5))):
        dk = d * rng.uniform(0.9, 1.05)
        out.append(
            Part(
                "torus",
                (rng.uniform(-0.008, 0.008), rng.uniform(-0.008, 0.008), t / 2 + k * 0.8 * t),
                (dk, dk, t),
            )
        )
    tail = rng.uniform(0.08, 0.2)
    out.append(Part("cylinder", (d / 2 + tail / 2 - t, 0.0, t / 2), (t, t, tail), (0.0, 90.0, 0.0)))
    return out


def _ball(rng) -> list[Part]:
    d = float(np.exp(rng.uniform(np.log(0.04), np.log(0.22))))  # table-tennis ball to a football
    return [Part("sphere", (0.0, 0.0, d / 2), (d, d, d))]


_BUILDERS = {
    "mug": _mug,
    "bottle": _bottle,
    "can": _can,
    "book": _books,
    "papers": _papers,
    "cable": _cable,
    "ball": _ball,
}


def footprint_m(parts_: list[Part]) -> float:
    """Largest horizontal extent of an object's parts (metres), from their bounding spheres'
    horizontal radii about the object's origin: an upper bound whatever its yaw."""
    reach = 0.0
    for p in parts_:
        r = 0.5 * math.hypot(*p.size_m[:2]) if p.rotation_deg[:2] == (0.0, 0.0) else 0.5 * max(p.size_m)
        reach = max(reach, math.hypot(p.centre_m[0], p.centre_m[1]) + r)
    return 2.0 * reach


def height_m(parts_: list[Part]) -> float:
    """Height of an object's top above its surface (metres; rotated parts by their largest size)."""
    return max(
        p.centre_m[2] + 0.5 * (p.size_m[2] if p.rotation_deg[:2] == (0.0, 0.0) else max(p.size_m))
        for p in parts_
    )


def parts(kind: str, rng: np.random.Generator, cap_m: float, max_height_m: float = math.inf) -> list[Part]:
    """The parts of one object of ``kind`` (one of :data:`OBJECTS`), drawn from ``rng``, scaled down
    uniformly so that its :func:`footprint_m` is at most ``cap_m`` and its :func:`height_m` at most
    ``max_height_m`` (metres, > 0; a shelf's clearance)."""
    if kind not in _BUILDERS:
        raise ValueError(f"unknown object {kind!r}; valid: {', '.join(OBJECTS)}")
    out = _BUILDERS[kind](rng)
    scale = min(1.0, cap_m / footprint_m(out), max_height_m / height_m(out))
    if scale < 1.0:
        out = [
            p._replace(
                centre_m=tuple(c * scale for c in p.centre_m), size_m=tuple(s * scale for s in p.size_m)
            )
            for p in out
        ]
    return out
