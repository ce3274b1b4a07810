"""What the indoor layouts (room, office, kitchen) share, not a layout itself: the room shell's
``[room]`` table (:data:`ROOM_SHELL`) and :func:`indoor`, the generator around a layout's contents
(floor, ceiling and walls with windows and the exterior behind them, user models, decoration,
lights and a pose sampler that mostly looks at furniture), and clutter on surfaces.
"""

from __future__ import annotations

import math

import numpy as np

from scenes.builder import (
    Builder,
    Footprints,
    Frame,
    asset_models,
    r9,
    split_rect,
    sun_lights,
    v9,
    world_spec,
)
from scenes.furniture import Shell, bevel, wall_point
from scenes.schema import SAME, F, Field, I, M, S, Table
from scenes.spec import LightSpec

ROOM_SHELL: dict[str, Field] = {
    "width_m": F(1.5, 30.0, doc="room extent along x, metres"),
    "depth_m": F(1.5, 30.0, doc="room extent along y, metres"),
    "height_m": F(2.0, 10.0, doc="floor to ceiling, metres"),
    "wall_thickness_m": F(0.01, 1.0, 0.1, "metres"),
    "open_side_probability": F(0.0, 1.0, 0.0, "chance that one wall is missing (sun and sky get in)"),
    "floor_material": M(doc="material class of the floor"),
    "wall_material": M(doc="material class of each wall"),
    "ceiling_material": M(doc="material class of the ceiling"),
    "windows": I(0, 10, doc="windows: glass pane and frame in a hole of a wall, exterior behind"),
    "window_material": M(doc="class of window panes (e.g. a glass class)"),
    "window_frame_material": SAME("wall_material", "class of window frames and sills"),
    "exterior_probability": F(0.0, 1.0, 1.0, "chance that a wall with windows faces a facade (else sky)"),
    "exterior_distance_m": F(1.0, 500.0, {"uniform": [4.0, 30.0]}, "window wall to the facade outside, m"),
    "exterior_material": SAME("wall_material", "class of the facade seen through windows"),
    "ground_material": SAME("floor_material", "class of the ground outside"),
    "curtain_probability": F(0.0, 1.0, 0.0, "chance that a window has curtains (folded, displaced)"),
    "curtain_material": SAME("wall_material", "class of curtains"),
    "skirting_probability": F(0.0, 1.0, 0.0, "chance that the walls have skirting boards"),
    "skirting_height_m": F(0.01, 0.5, {"uniform": [0.05, 0.12]}, "skirting board height, metres"),
    "skirting_material": SAME("wall_material", "class of skirting boards"),
    "pictures": I(0, 20, 0, "framed pictures on walls (frame + printed picture)"),
    "picture_material": SAME("wall_material", "class of the pictures (e.g. a print class)"),
    "doors": I(0, 4, 0, "doors on the floor against walls: leaf (plain or panelled), architrave, handle"),
    "door_material": SAME("window_frame_material", "class of door leaves and architraves"),
    "door_handle_material": SAME("window_frame_material", "class of door handles (e.g. a metal class)"),
    "wall_fixtures": I(0, 20, 0, "light switches (beside doors when there are any) and sockets"),
    "fixture_material": SAME("window_frame_material", "class of switch and socket plates"),
    "radiator_probability": F(0.0, 1.0, 0.0, "chance of a ribbed panel radiator under each window"),
    "radiator_material": SAME("window_frame_material", "class of radiators (e.g. a white paint class)"),
    "rugs": I(0, 10, 0, "rugs on the floor (thin bevelled slabs)"),
    "rug_material": SAME("floor_material", "class of rugs"),
    "wall_shelves": I(0, 10, 0, "wall shelves (a board, floating or on two brackets) with objects on them"),
    "wall_shelf_material": SAME("door_material", "class of wall shelf boards and brackets"),
    "wall_shelf_items": I(0, 20, 3, "objects tried on each wall shelf (fewer where it is full)"),
    "wall_shelf_item_shapes": S("shape of each wall shelf object (as clutter_shapes)"),
    "wall_shelf_item_material": SAME("pot_material", "class of the objects on wall shelves"),
    "plants": I(0, 20, 0, "potted plants (pot, soil, displaced foliage)"),
    "plant_material": SAME("floor_material", "class of foliage (e.g. a foliage class)"),
    "pot_material": SAME("wall_material", "class of plant pots"),
    "plant_trunk_material": SAME("plant_material", "class of potted trees' trunks (e.g. a wood class)"),
    "bevel_m": F(0.0, 0.05, {"uniform": [0.002, 0.008]}, "edge bevel of furniture boxes, metres"),
    "ceiling_lights": I(0, 20, 2, "area lights under the ceiling"),
    "lamp_fixture_probability": F(0.0, 1.0, 0.0, "chance that a ceiling light has a fixture (disc/pendant)"),
    "lamp_fixture_material": SAME("ceiling_material", "class of ceiling lamp fixtures"),
    "light_power_w": F(0.0, 5000.0, 200.0, "power of each ceiling light, W"),
    "light_nir_intensity": F(0.0, 1.0, 0.0, "NIR radiant intensity of each lamp, W sr^-1 nm^-1"),
}
"""The room shell of every indoor layout (room, office, kitchen): walls with windows, decoration
and ceiling lights, in the ``[room]`` table."""


SHELL = Table("room", ROOM_SHELL, part="the shell")
"""The shell's table, part of the ``[room]`` section of every indoor layout."""

_SHELL_GROUPS = ("room", "exterior")
_NOT_TARGETS = (
    "ceiling_lamp",
    "lamp_cord",
    "skirting",
    "rug",
    "curtain",
    "door_leaf",
    "door_panel",
    "architrave",
    "door_handle",
    "switch",
    "socket",
    "radiator",
)


_WALL_HUNG = ("picture_", "wall_shelf_")
"""Groups a camera does not aim at: pictures and wall shelves are seen in passing; aimed at, a
picture or a shelf 15 cm deep frames mostly the bare wall round it (with them as targets, frames
0-19 of indoor_room at 640x480 had flat blocks 0.362, two of them a shelf on a bare wall; without,
0.309, the same scenes with sunlight through glass added: tools/measure_flatness.py, 2026-12-25)."""


_OPEN_SIDE_OUTWARD_DEG = {0: -90.0, 1: 90.0, 2: 180.0, 3: 0.0}
"""Camera yaw (deg, 0 = +x, 90 = +y) that looks straight out of each wall side (furniture.wall_point)."""
OPEN_SIDE_AVOID_DEG = 70.0
"""A view centred within this angle of an open side's outward direction is turned round: with a
60-70 deg field of view it would frame mostly sky and the ground outside."""
AIM_PITCH_DEG = (-30.0, 10.0)
"""Pitch range (deg) of a camera aimed at a composition: the elevation of its centre from the
camera, plus :data:`AIM_PITCH_SIGMA_DEG` of aiming error, clipped here (the phone capture model's
"mostly -30..+10 deg"). People photograph things, so a capture aimed at a cabinet 0.5 m high looks
down at it instead of at the bare wall above it (before 2026-12-24 the pitch came from the capture
model's prior whatever the target: bare walls and ceiling were 0.48-0.50 of the room and office
views by a 32x24 ray grid over seeds 0-99)."""
AIM_PITCH_SIGMA_DEG = 6.0
"""Aiming error of that pitch, deg (standard deviation)."""


def indoor(b: Builder, contents):
    """Every indoor layout: the shell (walls with windows and the exterior behind them), the
    layout's ``contents(b, shell, foot) -> tops`` (the (x, y, z, w, d, yaw) surfaces clutter and
    user table-top models may stand on), the user models of ``[assets]``, decoration and lights;
    returns the generator triple (pose sampler, world, lights)."""
    shell = _room_shell(b)
    W, D, H = shell.W, shell.D, shell.H
    foot = Footprints(b.rng)
    tops = contents(b, shell, foot)
    asset_models(b, [(foot, (-W / 2, W / 2), (-D / 2, D / 2), 0.0)], tops)
    _room_decor(b, shell, foot)
    lights = _room_lights(b, shell)

    # one look-at point per composition (a bookcase of 60 books is one target, like a chair)
    members: dict[str, list] = {}
    for o in b.objects:
        if o.group not in _SHELL_GROUPS and o.role not in _NOT_TARGETS and not o.group.startswith(_WALL_HUNG):
            members.setdefault(o.group, []).append(o.location_m)
    targets = [tuple(np.mean(locs, axis=0)) for locs in members.values()]

    def pose(rng: np.random.Generator):
        margin = min(0.5, W / 4, D / 4)  # a person or robot stands clear of the walls
        x, y = rng.uniform(-W / 2 + margin, W / 2 - margin), rng.uniform(-D / 2 + margin, D / 2 - margin)
        z = min(b.recipe.draw("camera", "height_m", rng), H - 0.15)
        aim = None
        if targets and rng.uniform() < 0.8:  # mostly look at furniture/clutter, not at bare walls
            tx, ty, tz = targets[int(rng.integers(len(targets)))]
            yaw = math.degrees(math.atan2(ty - y, tx - x)) + rng.uniform(-20.0, 20.0)
            elevation = math.degrees(math.atan2(tz - z, max(math.hypot(tx - x, ty - y), 0.3)))
            aim = float(np.clip(elevation + rng.normal(0.0, AIM_PITCH_SIGMA_DEG), *AIM_PITCH_DEG))
        else:  # into the room: towards its far side, not at the nearest wall
            yaw = math.degrees(math.atan2(-y, -x)) + rng.uniform(-60.0, 60.0)
        if shell.open_side >= 0:  # cameras look into the room, not out of its open side at the sky
            outward = _OPEN_SIDE_OUTWARD_DEG[shell.open_side]
            if abs((yaw - outward + 180.0) % 360.0 - 180.0) < OPEN_SIDE_AVOID_DEG:
                yaw += 180.0
                aim = None  # turned away from its target: the capture model's pitch
        return ((x, y, z), yaw) if aim is None else ((x, y, z), yaw, aim)

    return pose, world_spec(b), lights


def _room_shell(b: Builder) -> Shell:
    """Floor, ceiling and walls (one side open with ``open_side_probability``), windows cut into
    the walls, and the exterior seen through them."""
    W, D, H = b.draw("room", "width_m"), b.draw("room", "depth_m"), b.draw("room", "height_m")
    t = b.draw("room", "wall_thickness_m")
    g = "room"
    b.add("box", (0, 0, -t / 2), (W + 2 * t, D + 2 * t, t), b.material("room", "floor_material"), g, "floor")
    b.add(
        "box",
        (0, 0, H + t / 2),
        (W + 2 * t, D + 2 * t, t),
        b.material("room", "ceiling_material"),
        g,
        "ceiling",
    )
    wall_mat = b.material("room", "wall_material")
    # An open side (patio door, glass front) lets sunlight and sky in.
    open_side = int(b.rng.integers(4)) if b.rng.uniform() < b.draw("room", "open_side_probability") else -1
    shell = Shell(W, D, H, t, open_side, [])
    _sample_windows(b, shell)
    for side in shell.sides():
        holes = [(a - w / 2, a + w / 2, z0, z1) for s, a, w, z0, z1 in shell.windows if s == side]
        _wall(b, shell, side, holes, wall_mat)
    for window in shell.windows:
        _window(b, shell, *window)
    _exterior(b, shell)
    return shell


def _sample_windows(b: Builder, shell: Shell) -> None:
    """Window openings on the closed walls, 0.25 m from the corners and 0.3 m apart."""
    sides = shell.sides()
    for _ in range(b.draw("room", "windows")):
        w, h = b.u(0.6, 2.0), b.u(0.6, 1.5)
        side = int(sides[int(b.rng.integers(len(sides)))])
        half = shell.length(side) / 2 - 0.25 - w / 2
        if half <= 0:
            continue
        a = b.u(-half, half)
        zc = b.u(0.9 + h / 2, max(0.9 + h / 2, shell.H - h / 2 - 0.1))
        if any(s == side and abs(a - a2) < (w + w2) / 2 + 0.3 for s, a2, w2, _, _ in shell.windows):
            continue
        shell.windows.append((side, a, w, zc - h / 2, min(zc + h / 2, shell.H - 0.05)))


def _wall(b: Builder, shell: Shell, side: int, holes, mat: int) -> None:
    """Wall ``side`` as boxes around its window ``holes`` (a0, a1, z0, z1); the pieces share one
    texture placement, so the wall's pattern runs on across them."""
    W, D, H, t = shell.W, shell.D, shell.H, shell.t
    along_y = side in (2, 3)  # walls 2/3 run along y, between the walls 0/1
    half = D / 2 if along_y else W / 2 + t
    off = v9(b.texture_rng.uniform(0.0, 100.0, size=2))
    normal = (-1 if side in (0, 2) else 1) * ((W if along_y else D) / 2 + t / 2)
    for a0, a1, z0, z1 in split_rect(-half, half, 0.0, H, holes):
        a, z = (a0 + a1) / 2, (z0 + z1) / 2
        loc = (normal, a, z) if along_y else (a, normal, z)
        size = (t, a1 - a0, z1 - z0) if along_y else (a1 - a0, t, z1 - z0)
        b.add("box", loc, size, mat, "room", "wall", uv_offset_m=v9((off[0] + a, off[1] + z - H / 2)))


def _window(b: Builder, shell: Shell, side, a, w, z0, z1) -> None:
    """A window in its wall opening: frame, glass pane (in the wall's mid plane), optional
    mullion, an inner sill and, with ``curtain_probability``, two curtains."""
    t = shell.t
    f = Frame(b, *wall_point(side, a, -t / 2, shell.W, shell.D), b.group("window"))
    h, fw, fd = z1 - z0, b.u(0.04, 0.07), min(t, b.u(0.06, 0.1))
    frame = b.shared("room", "window_frame_material")
    bev = bevel(b)
    for z in (z0 + fw / 2, z1 - fw / 2):
        f.box(0, 0, z, (w, fd, fw), frame, "window_frame", bev)
    for sx in (-1, 1):
        f.box(sx * (w / 2 - fw / 2), 0, (z0 + z1) / 2, (fw, fd, h - 2 * fw), frame, "window_frame", bev)
    if w > 1.2:  # two casements
        f.box(0, 0, (z0 + z1) / 2, (fw * 0.8, fd, h - 2 * fw), frame, "window_frame", bev)
    f.box(
        0, 0, (z0 + z1) / 2, (w - 2 * fw, 0.012, h - 2 * fw), b.material("room", "window_material"), "window"
    )
    sill_d = b.u(0.04, 0.2)
    f.box(0, -t / 2 - sill_d / 2, z0 - 0.015, (w + 0.1, sill_d, 0.03), frame, "window_sill", bev)
    if b.rng.uniform() < b.draw("room", "curtain_probability"):
        mat = b.shared("room", "curtain_material")
        top = min(z1 + 0.15, shell.H - 0.02)
        bottom = 0.02 if b.rng.uniform() < 0.6 else max(0.02, z0 - 0.1)
        for sx in (-1, 1):
            cw = b.u(0.25, 0.5) * w
            f.box(
                sx * (w / 2 + 0.1 - cw / 2),
                -t / 2 - 0.08,
                (top + bottom) / 2,
                (cw, 0.03, top - bottom),
                mat,
                "curtain",
                displacement_m=r9(b.u(0.02, 0.04)),
                displacement_seed=int(b.rng.integers(0, 2**31 - 1)),
            )


def _exterior(b: Builder, shell: Shell) -> None:
    """What the windows look out on: the ground around the room and, per wall with windows and
    with ``exterior_probability``, a facade across the street (else the sky shows)."""
    sides = sorted({w[0] for w in shell.windows})
    if not sides and shell.open_side < 0:
        return
    W, D, t = shell.W, shell.D, shell.t
    ground = b.material("room", "ground_material")
    b.add("box", (0, 0, -t - 0.11), (W + 200.0, D + 200.0, 0.2), ground, "exterior", "ground")
    for side in sides:
        if b.rng.uniform() >= b.draw("room", "exterior_probability"):
            continue
        dist = b.draw("room", "exterior_distance_m")
        depth, height = b.u(4.0, 12.0), b.u(6.0, 30.0)
        width = shell.length(side) + 4.0 * dist
        x, y, yaw = wall_point(side, 0.0, -(t + dist + depth / 2), W, D)
        b.add(
            "box",
            (x, y, height / 2 - t - 0.01),
            (width, depth, height),
            b.shared("room", "exterior_material", 2),
            "exterior",
            "facade",
            (0.0, 0.0, yaw),
        )


def _wall_free(shell: Shell, taken: list, side: int, a: float, w: float, gap: float) -> bool:
    """Whether ``w`` metres of wall ``side`` centred at ``a`` keep ``gap`` from its windows and from
    the ``taken`` (side, centre, width) spans."""
    spans = [(s, a2, w2) for s, a2, w2, _, _ in shell.windows] + taken
    return not any(s == side and abs(a - a2) < (w + w2) / 2 + gap for s, a2, w2 in spans)


def _room_decor(b: Builder, shell: Shell, foot: Footprints) -> None:
    """Skirting boards, doors, radiators, switches and sockets, rugs, potted plants, framed pictures
    and wall shelves with objects (``[room]`` decoration keys)."""
    W, D = shell.W, shell.D
    if b.rng.uniform() < b.draw("room", "skirting_probability"):
        mat, sh, sd = b.material("room", "skirting_material"), b.draw("room", "skirting_height_m"), 0.015
        for side in shell.sides():
            f = Frame(b, *wall_point(side, 0.0, sd / 2, W, D), "room")
            f.box(0, 0, sh / 2, (shell.length(side), sd, sh), mat, "skirting", 0.003)
    doors = _doors(b, shell, foot)
    _radiators(b, shell)
    _wall_fixtures(b, shell, doors)
    for _ in range(b.draw("room", "rugs")):
        w, d, th = b.u(1.0, min(3.0, W * 0.7)), b.u(0.7, min(2.2, D * 0.7)), b.u(0.006, 0.015)
        x, y = b.u(-W / 2 + w / 2, W / 2 - w / 2), b.u(-D / 2 + d / 2, D / 2 - d / 2)
        yaw = float(b.rng.choice([0.0, 90.0])) + b.u(-8.0, 8.0)
        b.add(
            "box",
            (x, y, th / 2),
            (w, d, th),
            b.shared("room", "rug_material"),
            b.group("rug"),
            "rug",
            (0.0, 0.0, yaw),
            bevel_m=r9(th * 0.4),
        )
    for _ in range(b.draw("room", "plants")):
        _plant(b, shell, foot)
    _pictures(b, shell, doors)  # wall things last: they keep clear of everything placed before
    _wall_shelves(b, shell, doors)


def _pictures(b: Builder, shell: Shell, doors: list[tuple[int, float, float]]) -> None:
    """``room.pictures`` framed pictures (25-120 x 25-90 cm, their lower edge about 1 m
    up or higher) on the walls where no window, door or object already placed is in the way."""
    W, D, H = shell.W, shell.D, shell.H
    for _ in range(b.draw("room", "pictures")):
        w, h = b.u(0.25, 1.2), b.u(0.25, 0.9)
        side = int(b.rng.choice(shell.sides()))
        half = shell.length(side) / 2 - w / 2 - 0.1
        a = b.u(-half, half) if half > 0 else 0.0
        fd, fw = b.u(0.015, 0.04), b.u(0.015, 0.07)
        z = b.u(min(1.0 + h / 2, H - h / 2 - 0.1), max(min(1.0 + h / 2, H - h / 2 - 0.1), H - h / 2 - 0.3))
        if not _wall_free(shell, doors, side, a, w, 0.05) or not _wall_clear(
            b, shell, side, a, w, fd + 0.004, z - h / 2, z + h / 2
        ):
            continue  # a window, a door or furniture against the wall (wall units, bookcases) is there
        f = Frame(b, *wall_point(side, a, fd / 2, W, D), b.group("picture"))
        f.box(0, 0, z, (w, fd, h), b.shared("room", "window_frame_material", 2), "picture_frame", bevel(b))
        art = (w - 2 * fw, 0.004, h - 2 * fw)
        f.box(0, -fd / 2 - 0.001, z, art, b.shared("room", "picture_material", 3), "picture")


def _world_box(o) -> tuple[np.ndarray, np.ndarray]:
    """The axis-aligned world bounding box (lo, hi corners, metres) of object ``o``'s rotated box."""
    half, R = o.bounds_axes()
    half = np.abs(np.array(R)) @ np.asarray(half)
    centre = np.asarray(o.location_m)
    return centre - half, centre + half


def _wall_clear(
    b: Builder, shell: Shell, side: int, a: float, w: float, d: float, z0: float, z1: float
) -> bool:
    """Whether the slab of wall ``side`` ``w`` metres wide centred at ``a``, ``d`` metres deep from
    the wall's face and from ``z0`` to ``z1`` metres high meets no object already placed (their
    rotated boxes' world bounding boxes; the shell itself and its skirting do not count)."""
    x0, y0, _ = wall_point(side, a - w / 2, 0.0, shell.W, shell.D)
    x1, y1, _ = wall_point(side, a + w / 2, d, shell.W, shell.D)
    lo = np.array([min(x0, x1), min(y0, y1), z0])
    hi = np.array([max(x0, x1), max(y0, y1), z1])
    for o in b.objects:
        if o.group in _SHELL_GROUPS:
            continue
        olo, ohi = _world_box(o)
        if np.all(olo < hi) and np.all(ohi > lo):
            return False
    return True


WALL_SHELF_LENGTH_M = (0.5, 1.2)
"""Wall shelf board lengths (furniture catalogues' floating shelves: 40-120 cm, most 60-100)."""
WALL_SHELF_DEPTH_M = (0.15, 0.26)
"""Wall shelf board depths, metres (catalogues: 15-25 cm; 25-26 cm for spice and book shelves)."""
WALL_SHELF_HEIGHT_M = (1.1, 1.9)
"""Height of a wall shelf's top face above the floor, metres (above worktops and desks)."""


def _wall_shelves(b: Builder, shell: Shell, doors: list[tuple[int, float, float]]) -> None:
    """``room.wall_shelves`` shelves on the walls where no window, door or object already placed is
    in the way (:func:`_wall_clear` of the board, its brackets and the room above it): a board,
    floating or on two bracket arms, with up to ``wall_shelf_items`` objects standing on it, side
    by side along it (``wall_shelf_item_shapes``; the objects of :mod:`scenes.objects` are scaled to
    the board's depth and the clearance above)."""
    n = b.draw("room", "wall_shelves")
    if not n:
        return
    shapes = b.recipe.get("room", "wall_shelf_item_shapes")
    for _ in range(n):
        w, d, t = b.u(*WALL_SHELF_LENGTH_M), b.u(*WALL_SHELF_DEPTH_M), b.u(0.018, 0.04)
        side = int(b.rng.choice(shell.sides()))
        half = shell.length(side) / 2 - w / 2 - 0.1
        a = b.u(-half, half) if half > 0 else 0.0
        z = b.u(WALL_SHELF_HEIGHT_M[0], min(WALL_SHELF_HEIGHT_M[1], shell.H - 0.5))  # the board's top
        clearance = b.u(0.25, 0.4)
        arm = b.u(0.1, 0.16) if b.rng.uniform() < 0.5 else 0.0  # bracket height below the board; 0: floating
        if (
            half <= 0
            or not _wall_free(shell, doors, side, a, w, 0.05)
            or not _wall_clear(b, shell, side, a, w, d, z - t - arm, z + clearance)
        ):
            continue
        mat = b.shared("room", "wall_shelf_material")
        f = Frame(b, *wall_point(side, a, 0.0, shell.W, shell.D), b.group("wall_shelf"))
        f.box(0, -d / 2, z - t / 2, (w, d, t), mat, "wall_shelf", bevel(b))
        if arm:  # L brackets: a plate on the wall and an arm under the board, 10-15 cm in from its ends
            for sx in (-1.0, 1.0):
                bx = sx * (w / 2 - b.u(0.1, 0.15))
                f.box(bx, -0.002, z - t - arm / 2, (0.025, 0.004, arm), mat, "wall_shelf_bracket")
                f.box(bx, -0.002 - 0.4 * d, z - t - 0.002, (0.025, 0.8 * d, 0.004), mat, "wall_shelf_bracket")
        cap = 0.9 * d
        taken: list[tuple[float, float]] = []  # (centre, half width) along the board
        for _ in range(b.draw("room", "wall_shelf_items")):
            s = cap * b.u(0.55, 1.0)
            for _try in range(TOP_PLACEMENT_TRIES):
                lx = b.u(-w / 2 + s / 2, w / 2 - s / 2)
                if all(abs(lx - c) >= s / 2 + r for c, r in taken):
                    break
            else:
                continue
            taken.append((lx, s / 2))
            b.primitive(
                f.at(lx, -d / 2, 0.0),
                s,
                b.shared("room", "wall_shelf_item_material", 4),
                f.g,
                "shelf_item",
                on_surface_z=z,
                shapes=shapes,
                max_height_m=0.9 * clearance,
            )


DOOR_WIDTH_M = (0.7, 0.95)
"""Door leaf widths (EN 14351 / DIN 18101 interior doors: 0.61-1.01 m, most 0.76-0.89)."""
DOOR_HEIGHT_M = (1.98, 2.11)
"""Door leaf heights (DIN 18101: 1.985 / 2.11 m; US interior doors 80 in = 2.03 m)."""


DOOR_CLEARANCE_M = 0.4
"""Floor in front of a door kept free of furniture (the footprints already placed), metres from the wall."""


def _doors(b: Builder, shell: Shell, foot: Footprints) -> list[tuple[int, float, float]]:
    """Doors standing on the floor against walls: a leaf (flush, or with two raised panels), an
    architrave round it standing proud of the leaf, and a lever handle at 1.0-1.05 m (DIN 18101:
    1.05 m), where neither a window nor a footprint already placed (furniture) is in the way;
    the floor in front is claimed so that later pieces (plants) keep off it. Returns the (side,
    centre, width) wall spans the doors take, architrave included."""
    taken: list[tuple[int, float, float]] = []
    n = b.draw("room", "doors")
    if not n:
        return taken
    mat = b.shared("room", "door_material")
    handle = b.shared("room", "door_handle_material")
    t = 0.03  # leaf thickness; the leaf stands against the wall face (the wall has no opening)
    for _ in range(n):
        w, h = b.u(*DOOR_WIDTH_M), min(b.u(*DOOR_HEIGHT_M), shell.H - 0.15)
        aw, ad = b.u(0.05, 0.09), b.u(0.035, 0.045)  # architrave width and depth
        side = int(b.rng.choice(shell.sides()))
        span = w + 2 * aw
        half = shell.length(side) / 2 - span / 2 - 0.15
        a = b.u(-half, half) if half > 0 else 0.0
        panelled = b.rng.uniform() < 0.5
        hand = 1.0 if b.rng.uniform() < 0.5 else -1.0
        if half <= 0 or not _wall_free(shell, taken, side, a, span, 0.3):
            continue
        # the floor in front of the door, as discs of radius r along the span (footprints are discs)
        r = DOOR_CLEARANCE_M / 2
        steps = max(2, int(math.ceil(span / r)))
        front = [
            wall_point(side, a - span / 2 + span * (k + 0.5) / steps, r, shell.W, shell.D)[:2]
            for k in range(steps)
        ]
        if any(math.hypot(x - fx, y - fy) < r + fr for x, y in front for fx, fy, fr in foot.discs):
            continue
        foot.discs.extend((x, y, r) for x, y in front)
        taken.append((side, a, span))
        f = Frame(b, *wall_point(side, a, t / 2, shell.W, shell.D), b.group("door"))
        f.box(0, 0, h / 2, (w, t, h), mat, "door_leaf", 0.002)
        back = t / 2 - ad / 2  # local +y is the wall: the architrave's back is on the wall too
        for side_x in (-1.0, 1.0):
            f.box(side_x * (w + aw) / 2, back, (h + aw) / 2, (aw, ad, h + aw), mat, "architrave")
        f.box(0, back, h + aw / 2, (span, ad, aw), mat, "architrave")
        if panelled:
            for z0, z1 in ((0.15, h * 0.45), (h * 0.5, h - 0.15)):
                f.box(0, -t / 2 - 0.004, (z0 + z1) / 2, (w - 0.24, 0.008, z1 - z0), mat, "door_panel", 0.003)
        hx, hz = hand * (w / 2 - 0.07), b.u(1.0, 1.05)
        out = (90.0, 0.0, 0.0)  # cylinders along local y, out of the leaf
        f.add("cylinder", hx, -t / 2 - 0.004, hz, (0.052, 0.052, 0.008), handle, "door_handle", out)
        f.add("cylinder", hx, -t / 2 - 0.03, hz, (0.018, 0.018, 0.052), handle, "door_handle", out)
        f.box(hx - hand * 0.055, -t / 2 - 0.052, hz, (0.13, 0.02, 0.018), handle, "door_handle", 0.004)
    return taken


def _radiators(b: Builder, shell: Shell) -> None:
    """A ribbed panel radiator 0.1-0.15 m above the floor, 4 cm off the wall, under each window
    (with ``radiator_probability``) whose sill leaves room for one."""
    p = b.draw("room", "radiator_probability")
    if p <= 0:
        return
    for side, a, ww, z0, _ in shell.windows:
        if b.rng.uniform() >= p or z0 < 0.5:
            continue
        w, bottom, d = min(ww, b.u(0.6, 1.6)), b.u(0.1, 0.15), b.u(0.06, 0.11)
        h = min(z0 - bottom - 0.08, b.u(0.3, 0.6))
        if h < 0.2:
            continue
        mat = b.shared("room", "radiator_material")
        f = Frame(b, *wall_point(side, a, 0.04 + d / 2, shell.W, shell.D), b.group("radiator"))
        f.box(0, d / 4, bottom + h / 2, (w, d / 2, h), mat, "radiator", 0.004)
        ribs = max(4, min(12, int(w / 0.08)))
        pitch = w / ribs
        for k in range(ribs):  # vertical convector ribs in front of the back panel
            f.box(
                -w / 2 + pitch * (k + 0.5),
                -d / 4,
                bottom + h / 2,
                (pitch * 0.55, d / 2, h * 0.96),
                mat,
                "radiator",
            )


def _wall_fixtures(b: Builder, shell: Shell, doors: list[tuple[int, float, float]]) -> None:
    """Light switches at 1.0-1.1 m, every other one 0.1-0.2 m beside a door frame when there are
    doors, and sockets at 0.25-0.35 m (DIN 18015-3's installation zones): 8x8 cm plates, sockets
    single or double."""
    n = b.draw("room", "wall_fixtures")
    if not n:
        return
    mat = b.shared("room", "fixture_material")
    for k in range(n):
        if doors and k % 2 == 0:
            side, a, span = doors[int(b.rng.integers(len(doors)))]
            a += (1.0 if b.rng.uniform() < 0.5 else -1.0) * (span / 2 + b.u(0.1, 0.2))
            z, role = b.u(1.0, 1.1), "switch"
        else:
            side = int(b.rng.choice(shell.sides()))
            half = shell.length(side) / 2 - 0.2
            a = b.u(-half, half) if half > 0 else 0.0
            z, role = (b.u(1.0, 1.1), "switch") if b.rng.uniform() < 0.3 else (b.u(0.25, 0.35), "socket")
        pw = 0.15 if role == "socket" and b.rng.uniform() < 0.3 else 0.08
        if abs(a) > shell.length(side) / 2 - 0.1 or not _wall_free(shell, doors, side, a, pw, 0.02):
            continue
        f = Frame(b, *wall_point(side, a, 0.006, shell.W, shell.D), b.group(role))
        f.box(0, 0, z, (pw, 0.012, 0.08), mat, role, 0.002)


PLANT_TREE_PROBABILITY = 0.3
"""Share of potted plants that are trees (a trunk with a crown: ficus, palms, olive trees in tubs);
the rest are bushes whose foliage rises from the pot (most house plants)."""


def _plant(b: Builder, shell: Shell, foot: Footprints) -> None:
    """A pot (radius 0.1-0.25 m, 0.2-0.5 m tall) on the floor with displaced foliage blobs: a bush
    of two to six blobs rising from inside the rim, each overlapping the one below and smaller, or
    (with :data:`PLANT_TREE_PROBABILITY`) a trunk (``plant_trunk_material``) of 0.3-1.2 m running
    into a crown of one to three blobs. The foliage stays within the footprint disc claimed (1.6 pot
    radii; displacement aside)."""
    r = b.u(0.1, 0.25)
    p = foot.place(r * 1.6, (-shell.W / 2, shell.W / 2), (-shell.D / 2, shell.D / 2))
    if not p:
        return
    g = b.group("plant")
    ph = b.u(0.2, 0.5)
    b.add(
        "cylinder",
        (p[0], p[1], ph / 2),
        (2 * r, 2 * r, ph),
        b.shared("room", "pot_material", 2),
        g,
        "pot",
        bevel_m=0.004,
    )
    leaves = b.shared("room", "plant_material")
    if b.rng.uniform() < PLANT_TREE_PROBABILITY:
        trunk_h, trunk_d = b.u(0.3, 1.2), b.u(0.025, 0.06)
        bark = b.shared("room", "plant_trunk_material")
        b.add("cylinder", (p[0], p[1], ph + trunk_h / 2), (trunk_d, trunk_d, trunk_h), bark, g, "stem")
        blobs = []
        for _ in range(int(b.rng.integers(1, 4))):  # the crown round the trunk's top: no gap under it
            s = r * b.u(1.5, 2.2)
            blobs.append((s, 0.4, ph + trunk_h - 0.5 * s))
    else:
        k = int(b.rng.integers(2, 7))
        blobs, z = [], ph
        # from inside the rim upwards, each well into the one below, smaller, nearer the axis
        for i in range(k):
            f = i / max(k - 1, 1)
            s = r * b.u(1.1, 1.6) * (1.0 - 0.35 * f)
            blobs.append((s, 0.5 * (1.0 - 0.5 * f), z - 0.3 * s))
            z += 0.45 * s * b.u(0.7, 1.0)
    for s, spread, z in blobs:  # a blob's centre at most spread * r off the axis, its radius s / 2
        off, turn = b.u(0.0, spread * r), b.u(0.0, 2.0 * math.pi)
        lx, ly = off * math.cos(turn), off * math.sin(turn)
        b.add(
            "blob",
            (p[0] + lx, p[1] + ly, z + s * b.u(0.3, 0.45)),
            (s, s * b.u(0.7, 1.0), s * b.u(0.6, 1.1)),
            leaves,
            g,
            "foliage",
            (0.0, 0.0, b.u(0, 360)),
            subdivision=1,
            displacement_m=r9(s * b.u(0.08, 0.18)),
            displacement_seed=int(b.rng.integers(0, 2**31 - 1)),
        )


_FLUSH_FIXTURES = (("cylinder", 0.1, 0.06, 0.01, 0.08), ("box", 0.05, 0.04, 0.005, 0.06))
"""The ceiling fixtures flush with the ceiling, the flush disc and the square panel: (shape, margin
beyond the light's size, thickness, bevel, depth of the light below the ceiling), metres."""


def _room_lights(b: Builder, shell: Shell) -> list[LightSpec]:
    """The sun (maybe) and the ceiling lights, each with a fixture (flush disc, square panel or
    pendant shade on a cord) with ``lamp_fixture_probability``; the light sits just below it."""
    W, D, H = shell.W, shell.D, shell.H
    lights = sun_lights(b)
    for i in range(b.draw("room", "ceiling_lights")):
        x, y, z = b.u(-W / 3, W / 3), b.u(-D / 3, D / 3), H - 0.02
        size = b.u(0.3, 0.8)
        if b.rng.uniform() < b.draw("room", "lamp_fixture_probability"):
            g, mat = b.group("ceiling_lamp"), b.shared("room", "lamp_fixture_material")
            kind = int(b.rng.integers(3))
            if kind < len(_FLUSH_FIXTURES):
                shape, margin, thick, bevel, below = _FLUSH_FIXTURES[kind]
                w = size + margin
                b.add(shape, (x, y, H - thick / 2), (w, w, thick), mat, g, "ceiling_lamp", bevel_m=bevel)
                z = H - below
            else:  # pendant: cord and a shade
                drop, sd, sh = b.u(0.2, max(0.25, H - 2.3)), b.u(0.2, 0.5), b.u(0.12, 0.3)
                b.add("cylinder", (x, y, H - drop / 2), (0.008, 0.008, drop), mat, g, "lamp_cord")
                shape = "cone" if b.rng.uniform() < 0.5 else "cylinder"
                b.add(shape, (x, y, H - drop - sh / 2), (sd, sd, sh), mat, g, "ceiling_lamp")
                z, size = H - drop - sh - 0.04, 0.8 * sd
        lights.append(
            LightSpec(
                kind="area",
                name=f"ceiling_light_{i}",
                location_m=v9((x, y, z)),
                rotation_deg=(0.0, 0.0, 0.0),
                strength=r9(b.draw("room", "light_power_w")),
                color=(1.0, 0.95, 0.88),
                size_m=r9(size),
                nir_strength=r9(b.draw("room", "light_nir_intensity")),
            )
        )
    return lights


def clutter_fields(where: str, count: int | None = None, size_m=None) -> dict[str, Field]:
    """The keys :func:`surface_clutter` reads, in a layout's table: ``clutter`` (0-200 loose
    objects on ``where``), ``clutter_size_m`` (0.02-2 m) and ``clutter_shapes``; ``count`` and
    ``size_m`` are their defaults (None: the recipe sets the key)."""
    return {
        "clutter": I(0, 200, count, f"loose objects on {where}"),
        "clutter_size_m": F(0.02, 2.0, size_m, "clutter object size, metres"),
        "clutter_shapes": S(
            "shape of each clutter object: a primitive (box/cylinder/sphere/cone/torus/blob) "
            "or an object of scenes/objects.py (mug/bottle/can/book/papers/cable/ball)"
        ),
    }


TOP_PLACEMENT_TRIES = 12
"""Positions tried on a top for one clutter object before it is left out (the top is full)."""


def surface_clutter(
    b: Builder,
    section: str,
    shell: Shell,
    foot: Footprints,
    tops,
    on_tops: float = 0.75,
    meshes: bool = False,
) -> None:
    """``section.clutter`` loose objects (:func:`clutter_fields`), each on one of the ``tops``
    (x, y, z, w, d in metres, yaw in degrees) with probability ``on_tops`` (0..1), else on the
    floor. With ``meshes``, a share ``section.mesh_probability`` of them are user meshes from
    ``section.mesh_dir``."""
    xlim, ylim = (-shell.W / 2, shell.W / 2), (-shell.D / 2, shell.D / 2)
    shapes = b.recipe.get(section, "clutter_shapes")
    mesh = (b.draw(section, "mesh_dir"), b.draw(section, "mesh_probability")) if meshes else ("", 0.0)
    placed: list[tuple[float, float, float, float]] = []  # (x, y, radius, top z) of what stands on tops
    for _ in range(b.draw(section, "clutter")):
        size = b.draw(section, "clutter_size_m")
        mat = b.material(section, "clutter_material")
        if tops and b.rng.uniform() < on_tops:
            x, y, z, w, d, yaw = tops[int(b.rng.integers(len(tops)))]
            s = min(size, 0.9 * w, 0.9 * d)  # desk tops leave a strip in front of the monitors
            f = Frame(b, x, y, yaw, "")
            for _try in range(TOP_PLACEMENT_TRIES):  # a free spot: clutter does not stand inside clutter
                loc = f.at(b.u(-w / 2 + s / 2, w / 2 - s / 2), b.u(-d / 2 + s / 2, d / 2 - s / 2), 0.0)
                if all(math.dist(loc[:2], q[:2]) >= s / 2 + q[2] for q in placed if abs(q[3] - z) < 0.05):
                    break
            else:
                continue
            placed.append((loc[0], loc[1], s / 2, z))
            b.primitive(loc, s, mat, b.group("clutter"), "clutter", *mesh, on_surface_z=z, shapes=shapes)
        else:
            p = foot.place(size * 0.75, xlim, ylim)
            if p:
                b.primitive(
                    (p[0], p[1], 0),
                    size,
                    mat,
                    b.group("clutter"),
                    "clutter",
                    *mesh,
                    on_surface_z=0.0,
                    shapes=shapes,
                )
