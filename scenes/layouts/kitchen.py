"""The ``kitchen`` layout (``scenes/kitchen.toml``) in the indoor shell: one or two counter runs of
fitted units (base units with doors and drawers, sink and tap, oven, dishwasher, fridge) under a
worktop, a tiled backsplash, wall cabinets, dining tables with chairs and clutter (``[kitchen]``).
"""

from __future__ import annotations

from scenes.builder import Builder, Footprints, Frame, r9, split_rect, v9
from scenes.furniture import Shell, bevel, cabinet, chair, fronts, table, wall_point
from scenes.layouts.indoor import SHELL, clutter_fields, indoor, surface_clutter
from scenes.schema import Dist, F, Field, I, Layout, M, Table

KITCHEN: dict[str, Field] = {
    "counter_walls": I(1, 2, {"int": [1, 2]}, "walls with a counter run (2 = L-shaped kitchen)"),
    "counter_height_m": F(0.7, 1.1, {"uniform": [0.86, 0.94]}, "floor to worktop surface, metres"),
    "counter_depth_m": F(0.4, 0.9, {"uniform": [0.58, 0.65]}, "front to back of the counter, metres"),
    "wall_cabinet_probability": F(0.0, 1.0, 0.8, "chance of wall cabinets above a counter run"),
    "glass_door_probability": F(0.0, 1.0, 0.3, "chance that a wall cabinet has a glass door"),
    "fridge_probability": F(0.0, 1.0, 0.8, "chance of a tall fridge at the end of the first run"),
    "tables": I(0, 4, 0, "dining tables in the room (with chairs)"),
    **clutter_fields("the worktop and tables", 0, {"loguniform": [0.05, 0.3]}),
    "cabinet_material": M(doc="class of cabinet bodies and fronts"),
    "handle_material": M(doc="class of handles and the tap (polished/brushed metal)"),
    "worktop_material": M(doc="class of the worktop (glossy stone / marble)"),
    "backsplash_material": M(doc="class of the wall between worktop and wall cabinets (tiles)"),
    "appliance_material": M(doc="class of oven, dishwasher, fridge fronts and the hob (glossy black)"),
    "sink_material": M(doc="class of the sink basin (metal)"),
    "glass_material": M(doc="class of glass cabinet doors and the oven window"),
    "table_material": M(doc="class of dining tables and chairs"),
    "leg_material": M(doc="class of table and chair legs"),
    "clutter_material": M(doc="class of clutter and cabinet contents"),
}
"""Contents of the ``kitchen`` layout (``[kitchen]``; the shell is ``[room]``)."""


def generate(b: Builder):
    return indoor(b, _kitchen_contents)


def _kitchen_contents(b: Builder, shell: Shell, foot: Footprints) -> list:
    """One or two counter runs (L-shape) with base units, sink, oven, dishwasher, fridge, glossy
    worktop, tiled backsplash and wall cabinets; dining tables with chairs; clutter (``[kitchen]``)."""
    k = "kitchen"
    mats = {
        name: b.material(k, f"{name}_material")
        for name in ("cabinet", "handle", "worktop", "backsplash", "appliance", "sink", "glass", "clutter")
    }
    depth, height = b.draw(k, "counter_depth_m"), b.draw(k, "counter_height_m")
    sides = shell.sides()
    first = int(sides[int(b.rng.integers(len(sides)))])
    runs = [(first, False)]
    if b.draw(k, "counter_walls") == 2:
        nxt = {0: 3, 3: 1, 1: 2, 2: 0}[first]  # the wall at the run's +a end corner
        if nxt != shell.open_side:
            runs.append((nxt, True))
    tops = []
    for n, (side, after_corner) in enumerate(runs):
        length = shell.length(side)
        lo, hi = -length / 2 + 0.02, length / 2 - 0.02
        if after_corner:  # the second run starts where the first run's depth ends
            first_sign = {3: -1, 1: 1, 2: -1, 0: 1}[side]
            lo, hi = (lo + depth, hi) if first_sign < 0 else (lo, hi - depth)
        tops += _counter_run(b, shell, foot, side, lo, hi, depth, height, mats, first=n == 0)
    for _ in range(b.draw(k, "tables")):
        p = foot.place(0.8, (-shell.W / 2, shell.W / 2), (-shell.D / 2, shell.D / 2))
        if p:
            tm, lm = b.material(k, "table_material"), b.material(k, "leg_material")
            yaw = b.u(0, 180)
            z, w, d = table(b, p[0], p[1], yaw, tm, lm)
            tops.append((p[0], p[1], z, w, d, yaw))
            f = Frame(b, p[0], p[1], yaw, "")
            for sy in (-1, 1):
                if b.rng.uniform() < 0.8:
                    cx, cy, _ = f.at(b.u(-w / 4, w / 4), sy * (d / 2 + 0.2), 0.0)
                    chair(b, cx, cy, yaw + (90.0 - 90.0 * sy) + b.u(-10, 10), tm, lm)
    surface_clutter(b, k, shell, foot, tops)
    return tops


def _counter_run(b: Builder, shell, foot, side, lo, hi, depth, height, mats, first: bool):
    """Base units along wall ``side`` from ``lo`` to ``hi`` (along the wall), under one worktop;
    the first run holds the fridge (at its low end), sink, dishwasher and oven. Returns the
    worktop pieces as clutter surfaces (x, y, z, w, d, yaw)."""
    k = "kitchen"
    modules = []  # (kind, width)
    a = lo
    if first and b.rng.uniform() < b.draw(k, "fridge_probability"):
        modules.append(("fridge", b.u(0.6, 0.75)))
    specials = ["sink", "dishwasher", "oven"] if first else []
    b.rng.shuffle(specials)
    while True:
        kind = specials.pop() if specials and b.rng.uniform() < 0.6 else "unit"
        w = {"sink": 0.8, "dishwasher": 0.6, "oven": 0.6}.get(
            kind, float(b.rng.choice([0.3, 0.4, 0.5, 0.6, 0.8]))
        )
        if a + sum(m[1] for m in modules) + w > hi:
            break
        modules.append((kind, w))
    wt = b.u(0.02, 0.04)
    bev = bevel(b)
    top_z = height - wt
    tops, holes = [], []
    for kind, w in modules:
        ca = a + w / 2
        f = Frame(b, *wall_point(side, ca, depth / 2, shell.W, shell.D), b.group(kind))
        foot.discs.append((f.x, f.y, depth / 2))
        if kind == "fridge":
            _fridge(b, f, w, depth, shell.H, mats, bev)
        else:
            _base_unit(b, f, kind, w, depth, height, top_z, mats, bev)
        if kind == "sink":
            holes.append((ca - w / 2 + 0.1, ca + w / 2 - 0.1))
            _sink(b, f, w - 0.2, depth, top_z, mats)
        a += w
    end = a
    start = lo + (modules[0][1] if modules and modules[0][0] == "fridge" else 0.0)
    if end - start > 0.05:
        tops += _worktop(b, shell, side, start, end, depth, height, wt, holes, mats)
    return tops


def _fridge(b: Builder, f: Frame, w, depth, room_h, mats, bev) -> None:
    """A tall fridge-freezer in glossy appliance material: body, two doors, two long handles."""
    fh = min(b.u(1.75, 2.05), room_h - 0.05)
    f.box(0, 0.01, fh / 2, (w, depth - 0.02, fh), mats["appliance"], "fridge", bev)
    split = fh * b.u(0.3, 0.4)
    for z0, z1 in ((0.0, split), (split, fh)):
        f.box(
            0,
            -depth / 2 + 0.01,
            (z0 + z1) / 2 + 0.002,
            (w - 0.006, 0.02, z1 - z0 - 0.006),
            mats["appliance"],
            "fridge_door",
            bev,
        )
        f.box(
            w / 2 - 0.06,
            -depth / 2 - 0.015,
            z0 + (z1 - z0) * 0.5,
            (0.02, 0.03, min(0.6, (z1 - z0) * 0.6)),
            mats["handle"],
            "handle",
            0.003,
        )


def _base_unit(b: Builder, f: Frame, kind, w, depth, height, top_z, mats, bev) -> None:
    """A base unit under the worktop (top at ``top_z``): plinth, carcass (lowered under a sink)
    and its front: an oven (panel, handle, window, hob on the worktop), a dishwasher (panel,
    handle) or doors/drawers with handles."""
    plinth = 0.1
    body_h = top_z - plinth
    f.box(0, 0.01, plinth / 2, (w, depth - 0.1, plinth), mats["cabinet"], "plinth")
    carcass_h = body_h - (0.25 if kind == "sink" else 0.0)  # room for the basin under the hole
    f.box(0, 0.01, plinth + carcass_h / 2, (w, depth - 0.02, carcass_h), mats["cabinet"], "cabinet", bev)
    front_y = -depth / 2 + 0.02  # the carcass's front face
    if kind in ("oven", "dishwasher"):
        f.box(
            0,
            front_y - 0.01,
            plinth + body_h / 2,
            (w - 0.006, 0.02, body_h - 0.006),
            mats["appliance"],
            kind,
            0.003,
        )
        f.box(
            0,
            front_y - 0.0325,
            plinth + body_h - 0.08,
            (w * 0.8, 0.025, 0.02),
            mats["handle"],
            "handle",
            0.003,
        )
        if kind == "oven":
            f.box(
                0,
                front_y - 0.021,
                plinth + body_h * 0.45,
                (w * 0.7, 0.002, body_h * 0.4),
                mats["glass"],
                "oven_window",
            )
            hob = f.at(0, 0, height + 0.003)
            b.add(
                "box",
                hob,
                (w - 0.04, depth - 0.12, 0.006),
                mats["appliance"],
                f.g,
                "hob",
                (0, 0, f.yaw),
                bevel_m=0.002,
            )
    else:
        front_kind = "drawers" if b.rng.uniform() < 0.35 and kind == "unit" else "mixed"
        fronts(
            b,
            f,
            w - 0.006,
            body_h - 0.006,
            plinth + 0.003,
            front_y,
            mats["cabinet"],
            mats["handle"],
            front_kind if kind == "unit" else "doors",
        )


def _worktop(b: Builder, shell, side, start, end, depth, height, wt, sinks, mats):
    """The worktop from ``start`` to ``end`` along wall ``side`` (pieces around the sink holes,
    one texture placement so that the stone's veins run on), the tiled backsplash above it
    (around the windows) and the wall cabinets; returns the worktop pieces as clutter surfaces."""
    g = b.group("worktop")
    sign = 1.0 if side in (1, 2) else -1.0  # local x of a piece runs along +a (1, 2) or -a (0, 3)
    off = v9(b.texture_rng.uniform(0.0, 100.0, size=2))
    holes = [(a0, a1, 0.1, depth - 0.08) for a0, a1 in sinks]
    tops = []
    for a0, a1, c0, c1 in split_rect(start, end, 0.0, depth + 0.02, holes):
        a, c = (a0 + a1) / 2, (c0 + c1) / 2
        x, y, yaw = wall_point(side, a, c, shell.W, shell.D)
        b.add(
            "box",
            (x, y, height - wt / 2),
            (a1 - a0, c1 - c0, wt),
            mats["worktop"],
            g,
            "worktop",
            (0, 0, yaw),
            bevel_m=r9(min(0.004, wt / 4)),
            uv_offset_m=v9((off[0] + sign * a, off[1] - c)),
        )
        if a1 - a0 > 0.2 and c1 - c0 > 0.2:
            tops.append((x, y, height, a1 - a0, c1 - c0, yaw))
    windows = [(a - w / 2, a + w / 2, z0, z1) for s, a, w, z0, z1 in shell.windows if s == side]
    wall_z0 = height + b.u(0.5, 0.65)
    bs_top = wall_z0 if b.rng.uniform() < b.draw("kitchen", "wall_cabinet_probability") else -1.0
    bs_h = (bs_top if bs_top > 0 else height + b.u(0.1, 0.65)) - height
    bs = [(max(a0, start), min(a1, end), z0, z1) for a0, a1, z0, z1 in windows if a1 > start and a0 < end]
    for a0, a1, z0, z1 in split_rect(start, end, height, height + bs_h, bs):
        x, y, yaw = wall_point(side, (a0 + a1) / 2, 0.005, shell.W, shell.D)
        b.add(
            "box",
            (x, y, (z0 + z1) / 2),
            (a1 - a0, 0.01, z1 - z0),
            mats["backsplash"],
            g,
            "backsplash",
            (0, 0, yaw),
        )
    if bs_top > 0:
        _wall_units(b, shell, side, start, end, wall_z0, windows, mats)
    return tops


def _sink(b: Builder, f: Frame, sw, depth, top_z, mats) -> None:
    """A metal basin under the worktop's hole (bottom and four sides, 0.15-0.22 m deep) and a tap
    (thin polished column and spout) behind it, in the sink module's frame ``f``."""
    bd = b.u(0.15, 0.22)
    y0, y1 = -depth / 2 + 0.08, depth / 2 - 0.1  # the hole across the module (front, back)
    sd, t = y1 - y0, 0.008
    yc = (y0 + y1) / 2
    m = mats["sink"]
    f.box(0, yc, top_z - bd - t / 2, (sw, sd, t), m, "sink")
    for sx in (-1, 1):
        f.box(sx * (sw / 2 - t / 2), yc, top_z - bd / 2, (t, sd, bd), m, "sink")
    for sy, yy in ((-1, y0), (1, y1)):
        f.box(0, yy - sy * t / 2, top_z - bd / 2, (sw - 2 * t, t, bd), m, "sink")
    th, spout = b.u(0.22, 0.35), b.u(0.14, 0.22)
    height = top_z + 0.03
    ty = depth / 2 - 0.05
    f.add("cylinder", 0, ty, height + th / 2, (0.025, 0.025, th), mats["handle"], "tap")
    f.add(
        "cylinder",
        0,
        ty - spout / 2,
        height + th - 0.012,
        (0.02, 0.02, spout),
        mats["handle"],
        "tap_spout",
        rot=(90.0, 0.0, 0.0),
    )


def _wall_units(b: Builder, shell, side, start, end, z0, windows, mats) -> None:
    """Wall cabinets from ``z0`` (0.55-0.75 m high, 0.3-0.36 m deep) along the run, none over a
    window; with ``glass_door_probability`` one has a glass door, a board and cups inside."""
    h = min(b.u(0.55, 0.75), shell.H - 0.05 - z0)
    if h < 0.3:
        return
    d, a, t = b.u(0.3, 0.36), start, 0.018
    while a < end - 0.3:
        w = min(float(b.rng.choice([0.4, 0.5, 0.6, 0.8])), end - a)
        if any(
            a < a1 + 0.05 and a + w > a0 - 0.05 and z0 < wz1 and z0 + h > wz0 for a0, a1, wz0, wz1 in windows
        ):
            a += w
            continue
        f = Frame(b, *wall_point(side, a + w / 2, d / 2, shell.W, shell.D), b.group("wall_cabinet"))
        if b.rng.uniform() < b.draw("kitchen", "glass_door_probability"):
            f.box(0, d / 2 - 0.005, z0 + h / 2, (w, 0.01, h), mats["cabinet"], "cabinet_back")
            for sx in (-1, 1):
                f.box(sx * (w / 2 - t / 2), 0.009, z0 + h / 2, (t, d - t, h), mats["cabinet"], "cabinet_side")
            for z in (z0 + t / 2, z0 + h / 2, z0 + h - t / 2):
                f.box(0, 0.009, z, (w - 2 * t, d - t, t), mats["cabinet"], "shelf_board")
            for zb in (z0 + t, z0 + h / 2 + t / 2):
                for _ in range(int(b.rng.integers(1, 4))):
                    s = b.u(0.07, min(0.14, h / 2 - 0.04))
                    lx = b.u(-w / 2 + t + s / 2, w / 2 - t - s / 2) if w - 2 * t > s else 0.0
                    b.primitive(
                        f.at(lx, b.u(-0.03, 0.03), 0),
                        s,
                        mats["clutter"],
                        f.g,
                        "shelf_item",
                        on_surface_z=zb,
                        shapes=Dist("const", ("cylinder",), 0, 0),
                    )
            f.box(0, -d / 2 + 0.003, z0 + h / 2, (w - 0.006, 0.006, h - 0.006), mats["glass"], "glass_door")
            f.box(
                w / 2 - 0.04, -d / 2 - 0.011, z0 + 0.1, (0.012, 0.022, 0.1), mats["handle"], "handle", 0.002
            )
        else:
            cabinet(b, f, w, d, h, mats["cabinet"], mats["handle"], "doors", z0=z0)
        a += w


LAYOUT = Layout("kitchen", (SHELL, Table("kitchen", KITCHEN)), generate)
