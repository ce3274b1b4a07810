"""Furniture with parts, against the walls of a room or free on its floor: tables and chairs on thin
legs, cabinets with doors or drawers and handles, bookcases full of books, sofas, beds, desks with
monitors, floor lamps, office chairs and glass partitions; and the room they stand in
(:class:`Shell`, :func:`wall_point`, :func:`wall_slot`). Every piece draws from the builder's
layout stream, so a layout that places the same pieces in the same order samples the same scene.
"""

from __future__ import annotations

import math

from scenes.builder import Builder, Footprints, Frame, r9

# --------------------------------------------------------------------------- the room


class Shell:
    """The sampled room shell: extents (metres), the open side (-1 = none) and the windows
    (side, centre along the wall, width, sill z, top z)."""

    def __init__(self, W, D, H, t, open_side, windows):
        self.W, self.D, self.H, self.t, self.open_side, self.windows = W, D, H, t, open_side, windows

    def sides(self) -> list[int]:
        return [k for k in range(4) if k != self.open_side]

    def length(self, side: int) -> float:
        return self.W if side in (0, 1) else self.D


def wall_point(side: int, a: float, off: float, W: float, D: float):
    """(x, y, yaw) of the point ``off`` metres into the room from the inner face of wall ``side``
    (0: y = -D/2, 1: y = +D/2, 2: x = -W/2, 3: x = +W/2) at ``a`` along it (x for 0/1, y for 2/3);
    a composition there with that yaw has its back (+y) to the wall."""
    if side in (0, 1):
        return a, (-1 if side == 0 else 1) * (D / 2 - off), 180.0 if side == 0 else 0.0
    return (-1 if side == 2 else 1) * (W / 2 - off), a, 90.0 if side == 2 else -90.0


def wall_slot(b: Builder, W, D, width, depth, open_side: int = -1):
    """A position against a random wall (never the open side): (x, y, yaw), local -y facing the room."""
    side = int(b.rng.integers(4))
    if side == open_side:
        side = (side + 1 + int(b.rng.integers(3))) % 4
    length = W if side in (0, 1) else D
    a = b.u(-length / 2 + width / 2, length / 2 - width / 2) if length > width else 0.0
    return wall_point(side, a, depth / 2 + 0.01, W, D)


def bevel(b: Builder) -> float:
    """The edge bevel of this frame's furniture boxes (``room.bevel_m``), metres."""
    return r9(b.draw("room", "bevel_m"))


# --------------------------------------------------------------------------- pieces


def _four_legs(b: Builder, x, y, yaw, inset_x_m, inset_y_m, r_leg, height_m, leg_mat, g) -> None:
    """Four vertical cylinder legs (radius ``r_leg``, from the floor up to ``height_m``) at
    (+-inset_x_m, +-inset_y_m) in the furniture's frame, rotated by ``yaw`` degrees about (x, y)."""
    c, s = math.cos(math.radians(yaw)), math.sin(math.radians(yaw))
    for sx in (-1, 1):
        for sy in (-1, 1):
            lx, ly = sx * inset_x_m, sy * inset_y_m
            b.add(
                "cylinder",
                (x + c * lx - s * ly, y + s * lx + c * ly, height_m / 2),
                (2 * r_leg, 2 * r_leg, height_m),
                leg_mat,
                g,
                "leg",
            )


def table(b: Builder, x, y, yaw, mat, leg_mat, top_z=None):
    g = b.group("table")
    w, d = b.u(0.8, 1.6), b.u(0.6, 1.0)
    top_z = top_z if top_z is not None else b.u(0.70, 0.78)
    th = b.u(0.025, 0.05)
    b.add(
        "box",
        (x, y, top_z - th / 2),
        (w, d, th),
        mat,
        g,
        "table_top",
        (0, 0, yaw),
        bevel_m=r9(b.u(0.002, 0.01)),
    )
    r_leg = b.u(0.012, 0.03)
    _four_legs(b, x, y, yaw, w / 2 - 0.06, d / 2 - 0.06, r_leg, top_z - th, leg_mat, g)
    return top_z, w, d


def chair(b: Builder, x, y, yaw, mat, leg_mat):
    g = b.group("chair")
    w = b.u(0.38, 0.5)
    seat_z, th = b.u(0.42, 0.48), 0.03
    b.add("box", (x, y, seat_z - th / 2), (w, w, th), mat, g, "seat", (0, 0, yaw), bevel_m=0.005)
    c, s = math.cos(math.radians(yaw)), math.sin(math.radians(yaw))
    r_leg = b.u(0.008, 0.018)
    _four_legs(b, x, y, yaw, w / 2 - 0.03, w / 2 - 0.03, r_leg, seat_z - th, leg_mat, g)
    back_h = b.u(0.35, 0.5)
    bx, by = -s * (-w / 2 + 0.015), c * (-w / 2 + 0.015)
    b.add(
        "box",
        (x + bx, y + by, seat_z + back_h / 2),
        (w, 0.03, back_h),
        mat,
        g,
        "chair_back",
        (0, 0, yaw),
        bevel_m=0.005,
    )


def fronts(b: Builder, f: Frame, w, h, z0, front_y, mat, handle_mat, kind: str) -> None:
    """Doors or drawers covering the front of a carcass (width ``w``, height ``h`` from ``z0``;
    front face at local y = ``front_y``), each with a handle: bar pulls or knobs. ``kind``:
    ``doors`` (1 or 2 leaves), ``drawers`` (2-5 rows) or ``mixed`` (a drawer above doors)."""
    gap, ft, bev = 0.003, 0.018, bevel(b)
    y = front_y - ft / 2
    hy = front_y - ft - 0.011
    knob = b.rng.uniform() < 0.25
    hl = b.u(0.08, min(0.3, 0.6 * w))
    rows = []  # (z bottom, height, is drawer)
    if kind == "drawers":
        n = int(b.rng.integers(2, 6))
        rows = [(z0 + k * h / n, h / n, True) for k in range(n)]
    elif kind == "mixed" and h > 0.5:
        dh = b.u(0.14, 0.22)
        rows = [(z0, h - dh, False), (z0 + h - dh, dh, True)]
    else:
        rows = [(z0, h, False)]
    for zb, rh, drawer in rows:
        leaves = 1 if drawer or w < 0.55 else 2
        lw = w / leaves
        for k in range(leaves):
            lx = -w / 2 + lw * (k + 0.5)
            f.box(lx, y, zb + rh / 2, (lw - gap, ft, rh - gap), mat, "drawer" if drawer else "door", bev)
            if drawer:
                hx, hz, hs = lx, zb + rh * (0.5 if rh < 0.3 else 0.8), (min(hl, lw * 0.6), 0.022, 0.012)
            else:  # a vertical pull at the opening edge, near the top (base) or bottom (wall units)
                hs = (0.012, 0.022, min(hl, rh * 0.6))
                hx = lx + (1 if k == 0 else -1) * (lw / 2 - 0.05)
                hz = (
                    zb + rh / 2
                    if rh < 0.3
                    else zb + rh - 0.1 - hs[2] / 2
                    if zb < 1.0
                    else zb + 0.1 + hs[2] / 2
                )
            if knob:
                f.add("cylinder", hx, hy, hz, (0.025, 0.025, 0.022), handle_mat, "handle", (90.0, 0.0, 0.0))
            else:
                f.box(hx, hy, hz, hs, handle_mat, "handle", 0.002)


SIDEBOARD_MAX_H_M = 1.3
"""Cabinets up to this height (sideboards, dressers, chests of drawers; metres) are surfaces that
clutter stands on, as tables and desks are; taller ones (wardrobes) are not."""


def sideboard_top(x, y, yaw, w, d, h) -> tuple[float, float, float, float, float, float] | None:
    """The surface (x, y, z, w, d, yaw) that clutter may stand on of a cabinet of width ``w``,
    depth ``d`` and height ``h`` (metres) placed at (x, y, yaw), inset from its edges; None for a
    cabinet taller than :data:`SIDEBOARD_MAX_H_M`."""
    return (x, y, h, w * 0.9, d * 0.8, yaw) if h <= SIDEBOARD_MAX_H_M else None


def cabinet(b: Builder, f: Frame, w, d, h, mat, handle_mat, kind: str, z0: float = 0.0) -> None:
    """A closed cabinet: bevelled body (its back at local y = +d/2) with fronts (see :func:`fronts`)."""
    body_d = d - 0.018
    f.box(0, d / 2 - body_d / 2, z0 + h / 2, (w, body_d, h), mat, "cabinet", bevel(b))
    fronts(b, f, w - 0.006, h - 0.006, z0 + 0.003, d / 2 - body_d, mat, handle_mat, kind)


def _shelf_fill(b: Builder, f: Frame, x0, x1, z, gap, d, books, item_mat, shapes) -> None:
    """Books (spines of varied height, thickness and colour from the ``books`` materials), storage
    boxes and the odd ornament (``item_mat``) along one shelf board from local x0 to x1, standing on ``z``."""
    x = x0 + b.u(0.0, 0.1)
    end = x0 + (x1 - x0) * b.u(0.3, 0.95)
    while x < end - 0.02:
        r = b.rng.uniform()
        if r < 0.78:  # a run of books
            for _ in range(int(b.rng.integers(3, 12))):
                th = b.u(0.02, 0.06)
                if x + th > x1:
                    break
                bh, bd = min(gap * 0.95, b.u(0.15, 0.38)), d * b.u(0.6, 0.95)
                mat = books[int(b.rng.integers(len(books)))]
                f.box(x + th / 2, d / 2 - bd / 2 - 0.01, z + bh / 2, (th, bd, bh), mat, "book", 0.0015)
                x += th + b.u(0.0, 0.003)
        elif r < 0.92:  # a storage box / binder box
            bw, bh, bd = b.u(0.12, 0.35), gap * b.u(0.5, 0.9), d * b.u(0.7, 0.95)
            if x + bw <= x1:
                f.box(
                    x + bw / 2,
                    d / 2 - bd / 2 - 0.01,
                    z + bh / 2,
                    (bw, bd, bh),
                    item_mat,
                    "storage_box",
                    0.004,
                )
            x += bw + b.u(0.01, 0.05)
        else:  # an ornament
            size = min(b.u(0.06, 0.2), gap * 0.9, d * 0.9)
            if x + size <= x1:
                b.primitive(
                    f.at(x + size / 2, 0.0, 0),
                    size,
                    item_mat,
                    f.g,
                    "shelf_item",
                    on_surface_z=z,
                    shapes=shapes,
                    max_height_m=gap * 0.9,
                )
            x += size + b.u(0.02, 0.1)
        x += b.u(0.0, 0.15) if b.rng.uniform() < 0.3 else 0.0


def shelf(
    b: Builder, shell: Shell, mat, book_section: tuple[str, str], item_mat, shapes, foot: Footprints
) -> None:
    """A bookcase against a wall: sides, top, optional back, boards filled with books and boxes
    (``book_section``: the (section, key) of the book material class, 2-5 instances per shelf);
    its footprint goes into ``foot``, so later pieces (doors, plants) keep off it."""
    w, d, h = b.u(0.6, 1.6), b.u(0.25, 0.45), b.u(1.0, min(2.2, shell.H - 0.1))
    x, y, yaw = wall_slot(b, shell.W, shell.D, w, d, shell.open_side)
    foot.discs.append((x, y, max(w, d) / 2))
    f = Frame(b, x, y, yaw, b.group("shelf"))
    t, bev = 0.02, bevel(b)
    for sx in (-1, 1):
        f.box(sx * (w / 2 - t / 2), 0, h / 2, (t, d, h), mat, "shelf_side", bev)
    if b.rng.uniform() < 0.5:
        f.box(0, d / 2 - 0.004, h / 2, (w - 2 * t, 0.008, h), mat, "shelf_back")
    books = sorted({b.shared(*book_section, n=4) for _ in range(int(b.rng.integers(2, 6)))})
    boards = int(b.rng.integers(3, 6))
    step = (h - t) / (boards - 1)
    for k in range(boards):
        z = t / 2 + k * step
        f.box(0, 0, z, (w - 2 * t, d, t), mat, "shelf_board", bev)
        if k < boards - 1:
            _shelf_fill(b, f, -w / 2 + t, w / 2 - t, z + t / 2, step - t, d, books, item_mat, shapes)


def floor_lamp(b: Builder, x, y, pole_mat, shade_mat) -> None:
    lg = b.group("lamp")
    h = b.u(1.3, 1.8)
    b.add("cylinder", (x, y, 0.01), (0.3, 0.3, 0.02), pole_mat, lg, "lamp_base", bevel_m=0.004)
    b.add("cylinder", (x, y, h / 2), (0.024, 0.024, h), pole_mat, lg, "pole")
    b.add("cone", (x, y, h + 0.1), (0.35, 0.35, 0.25), shade_mat, lg, "lamp_shade")


def sofa(b: Builder, shell: Shell, foot: Footprints):
    """A sofa against a wall: base, arms and back frame, seat and back cushions (bevelled and
    subdivided, the back cushions leaning), in one upholstery material."""
    w, d = b.u(1.4, 2.2), b.u(0.8, 0.95)
    x, y, yaw = wall_slot(b, shell.W, shell.D, w, d, shell.open_side)
    foot.discs.append((x, y, max(w, d) / 2))
    f = Frame(b, x, y, yaw, b.group("sofa"))
    mat = b.material("room", "upholstery_material")
    seat_h, arm_w, back_d = b.u(0.38, 0.46), b.u(0.12, 0.25), b.u(0.15, 0.22)
    cush_t = b.u(0.1, 0.16)
    soft = {"bevel_m": r9(b.u(0.02, 0.04)), "subdivision": 1}
    base_h = seat_h - cush_t
    inner = w - 2 * arm_w
    f.add("box", 0, -back_d / 2, base_h / 2, (inner, d - back_d, base_h), mat, "sofa_base", bevel_m=0.01)
    back_h = b.u(0.7, 0.9)
    f.add("box", 0, d / 2 - back_d / 2, back_h / 2, (w, back_d, back_h), mat, "sofa_back", **soft)
    arm_h = seat_h + b.u(0.12, 0.25)
    for sx in (-1, 1):
        f.add(
            "box",
            sx * (w / 2 - arm_w / 2),
            -back_d / 2,
            arm_h / 2,
            (arm_w, d - back_d, arm_h),
            mat,
            "sofa_arm",
            **soft,
        )
    n = 2 if inner < 1.5 else 3
    cw = inner / n
    for k in range(n):
        lx = -inner / 2 + cw * (k + 0.5)
        f.add(
            "box",
            lx,
            -back_d / 2 - 0.01,
            base_h + cush_t / 2,
            (cw - 0.01, d - back_d - 0.02, cush_t),
            mat,
            "cushion",
            **soft,
        )
        bh = min(back_h - seat_h + 0.05, b.u(0.35, 0.5))
        f.add(
            "box",
            lx,
            d / 2 - back_d - 0.06,
            seat_h + bh / 2 - 0.02,
            (cw - 0.02, 0.12, bh),
            mat,
            "back_cushion",
            rot=(b.u(-14.0, -6.0), 0.0, 0.0),
            **soft,
        )


def bed(b: Builder, shell: Shell, foot: Footprints):
    """A bed, head against a wall: frame, headboard, mattress, duvet (displaced) and pillows."""
    w, length = float(b.rng.choice([0.9, 1.4, 1.6, 1.8])) + b.u(0.0, 0.05), b.u(1.95, 2.1)
    x, y, yaw = wall_slot(b, shell.W, shell.D, w + 0.1, length + 0.05, shell.open_side)
    foot.discs.append((x, y, max(w, length) / 2 + 0.1))
    f = Frame(b, x, y, yaw, b.group("bed"))
    frame, linen = b.material("room", "furniture_material"), b.material("room", "upholstery_material")
    fh, mh, bev = b.u(0.2, 0.35), b.u(0.15, 0.25), bevel(b)
    f.box(0, 0, fh / 2, (w + 0.06, length, fh), frame, "bed_frame", bev)
    hb = b.u(0.5, 1.0)
    f.box(0, length / 2 + 0.03, hb / 2, (w + 0.1, 0.06, hb), frame, "headboard", bev)
    f.add("box", 0, 0, fh + mh / 2, (w, length - 0.04, mh), linen, "mattress", bevel_m=0.03, subdivision=1)
    cover = length * b.u(0.55, 0.8)
    f.add(
        "box",
        0,
        -length / 2 + cover / 2 - 0.02,
        fh + mh + 0.03,
        (w + 0.06, cover, 0.06),
        linen,
        "duvet",
        bevel_m=0.02,
        displacement_m=r9(b.u(0.01, 0.025)),
        displacement_seed=int(b.rng.integers(0, 2**31 - 1)),
    )
    pillow = linen
    n = 1 if w < 1.2 else 2
    for k in range(n):
        pw = w / n - 0.1
        f.add(
            "box",
            -w / 2 + (k + 0.5) * w / n,
            length / 2 - 0.3,
            fh + mh + 0.06,
            (pw, 0.4, 0.12),
            pillow,
            "pillow",
            bevel_m=0.04,
            subdivision=1,
        )


def desk(b: Builder, f: Frame, w, d, mats: dict, monitors: int, top_z: float | None = None) -> float:
    """A desk (bevelled top on 4 legs or 2 panel sides) with ``monitors`` monitors (housing,
    glossy screen, neck and foot), a keyboard and a mouse; returns the top's height, metres.
    ``mats``: material ids ``top``, ``leg``, ``screen``, ``device``."""
    z = top_z if top_z is not None else b.u(0.71, 0.76)
    th, bev = b.u(0.02, 0.035), bevel(b)
    f.box(0, 0, z - th / 2, (w, d, th), mats["top"], "desk_top", bev)
    if b.rng.uniform() < 0.5:
        _four_legs(
            b, f.x, f.y, f.yaw, w / 2 - 0.05, d / 2 - 0.05, b.u(0.012, 0.025), z - th, mats["leg"], f.g
        )
    else:
        for sx in (-1, 1):
            f.box(
                sx * (w / 2 - 0.0125),
                0,
                (z - th) / 2,
                (0.025, d - 0.04, z - th),
                mats["top"],
                "desk_side",
                bev,
            )
    mw = b.u(0.45, 0.7)
    mh, span = mw * b.u(0.56, 0.62), mw * monitors + 0.02 * (monitors - 1)
    neck = b.u(0.08, 0.2)
    for k in range(monitors):
        lx = -span / 2 + mw / 2 + k * (mw + 0.02)
        my = d / 2 - b.u(0.15, 0.25)
        mz = z + neck + mh / 2
        f.box(lx, my, mz, (mw, 0.025, mh), mats["device"], "monitor", 0.004)
        f.box(lx, my - 0.0135, mz, (mw - 0.02, 0.002, mh - 0.02), mats["screen"], "screen")
        f.box(
            lx,
            my + 0.025,
            z + (neck + mh / 2) / 2,
            (0.05, 0.025, neck + mh / 2),
            mats["device"],
            "monitor_neck",
            0.004,
        )
        f.box(lx, my + 0.01, z + 0.006, (0.22, 0.18, 0.012), mats["device"], "monitor_foot", 0.004)
    kw = b.u(0.35, 0.45)
    ky = -d / 2 + b.u(0.12, 0.22)
    f.box(
        b.u(-0.1, 0.1),
        ky,
        z + 0.012,
        (kw, 0.13, 0.024),
        mats["device"],
        "keyboard",
        0.003,
        rot=(b.u(2.0, 5.0), 0.0, b.u(-6.0, 6.0)),
    )
    f.add(
        "box",
        kw / 2 + 0.15,
        ky,
        z + 0.016,
        (0.062, 0.105, 0.032),
        mats["device"],
        "mouse",
        rot=(0.0, 0.0, b.u(-15.0, 15.0)),
        bevel_m=0.012,
        subdivision=1,
    )
    return z


def office_chair(b: Builder, x, y, yaw, seat_mat, chrome_mat) -> None:
    """An office chair facing local +y: five-star base with casters, a polished gas-lift column,
    seat and back (bevelled, subdivided) on a back bar."""
    f = Frame(b, x, y, yaw, b.group("office_chair"))
    spoke = b.u(0.28, 0.34)
    for k in range(5):
        a = math.radians(72.0 * k + b.u(-3, 3))
        f.add(
            "box",
            math.cos(a) * spoke / 2,
            math.sin(a) * spoke / 2,
            0.07,
            (spoke, 0.04, 0.03),
            chrome_mat,
            "chair_base",
            rot=(0.0, 0.0, math.degrees(a)),
            bevel_m=0.006,
        )
        f.add(
            "sphere", math.cos(a) * spoke, math.sin(a) * spoke, 0.027, (0.05, 0.05, 0.05), seat_mat, "caster"
        )
    seat_z = b.u(0.44, 0.52)
    f.add(
        "cylinder",
        0,
        0,
        (0.085 + seat_z - 0.05) / 2,
        (0.05, 0.05, seat_z - 0.135),
        chrome_mat,
        "chair_column",
    )
    sw = b.u(0.44, 0.52)
    soft = {"bevel_m": r9(b.u(0.015, 0.03)), "subdivision": 1}
    f.add("box", 0, 0, seat_z, (sw, sw * b.u(0.9, 1.0), 0.08), seat_mat, "seat", **soft)
    bh = b.u(0.4, 0.65)
    f.add(
        "box",
        0,
        -sw / 2 - 0.05,
        seat_z + 0.12 + bh / 2,
        (sw * 0.95, 0.06, bh),
        seat_mat,
        "chair_back",
        rot=(b.u(-12.0, -4.0), 0.0, 0.0),
        **soft,
    )
    f.box(0, -sw / 2 - 0.02, seat_z + 0.06, (0.05, 0.1, 0.02), chrome_mat, "chair_back_bar", 0.004)


def glass_partition(b: Builder, shell: Shell, foot: Footprints, mats: dict) -> None:
    """A glass partition or glass door panel across part of the room: a clear pane in a thin metal
    frame (posts are 40 mm), full height or waist-high-plus; a door leaf gets a long pull bar."""
    W, D, H = shell.W, shell.D, shell.H
    along_x = b.rng.uniform() < 0.5
    span = W if along_x else D
    length = b.u(1.0, min(3.5, span * 0.8))
    full = b.rng.uniform() < 0.6
    h = H if full else b.u(1.2, min(2.2, H))
    a = b.u(-span / 2 + length / 2, span / 2 - length / 2)
    across = (D if along_x else W) / 2 - 0.8  # keep 0.8 m from the walls it runs along
    c = b.u(-across, across) if across > 0 else 0.0
    x, y = (a, c) if along_x else (c, a)
    f = Frame(b, x, y, 0.0 if along_x else 90.0, b.group("partition"))
    fw = 0.04
    for sx in (-1, 1):
        f.box(sx * (length / 2 - fw / 2), 0, h / 2, (fw, 0.05, h), mats["frame"], "partition_post", 0.002)
    for z in (fw / 2, h - fw / 2):
        f.box(0, 0, z, (length - 2 * fw, 0.05, fw), mats["frame"], "partition_rail", 0.002)
    f.box(0, 0, h / 2, (length - 2 * fw, 0.01, h - 2 * fw), mats["glass"], "glass_partition")
    if b.rng.uniform() < 0.4:  # a glass door leaf: a pull bar on both faces
        for sy in (-1, 1):
            f.add(
                "cylinder",
                length / 2 - 0.15,
                sy * 0.04,
                min(1.05, h / 2),
                (0.025, 0.025, min(0.8, h * 0.5)),
                mats["handle"],
                "door_handle",
            )
    for k in range(int(length / 0.4) + 1):
        px, py, _ = f.at(-length / 2 + k * 0.4, 0.0, 0.0)
        foot.discs.append((px, py, 0.25))
