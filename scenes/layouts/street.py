"""The ``street`` layout (``scenes/street.toml``): a road with kerbs and sidewalks, buildings with
framed windows and balconies, parked cars, poles and street lights with wires, sign posts, trees and
pedestrians under the sun and sky (``[street]``); user models stand on the sidewalks or the road.
"""

from __future__ import annotations

import itertools
import math

import numpy as np

from scenes.builder import Builder, Footprints, Frame, asset_models, r9, sun_lights, v9, world_spec
from scenes.schema import F, Field, I, Layout, M, Table

STREET: dict[str, Field] = {
    "length_m": F(10.0, 500.0, doc="street length along y, metres"),
    "road_width_m": F(3.0, 40.0, doc="carriageway width, metres"),
    "sidewalk_width_m": F(0.5, 10.0, doc="each sidewalk, metres"),
    "kerb_height_m": F(0.0, 0.5, 0.15, "metres"),
    "buildings_per_side": I(0, 50, doc="buildings on each side"),
    "building_height_m": F(2.0, 200.0, doc="metres"),
    "building_depth_m": F(2.0, 100.0, 10.0, "metres"),
    "windows_per_building": I(
        0, 200, 6, "framed windows on the street facade, rounded up to whole floors of its grid"
    ),
    "cars": I(0, 100, doc="parked cars (bevelled body, cabin, glass all round, tyres with rims)"),
    "poles": I(0, 100, doc="utility poles / street lights"),
    "pole_radius_m": F(0.01, 0.5, 0.06, "metres"),
    "wires": Field("bool", default=True, doc="wires between consecutive poles on one side"),
    "wire_radius_m": F(0.001, 0.1, 0.01, "metres"),
    "trees": I(0, 100, 0, "trees (trunk + canopy_parts displaced blobs)"),
    "road_material": M(doc="class of the road"),
    "sidewalk_material": M(doc="class of sidewalks and kerbs"),
    "building_material": M(doc="class of facades"),
    "car_material": M(doc="class of car bodies"),
    "tyre_material": M(doc="class of wheels"),
    "glass_material": M(doc="class of windows"),
    "pole_material": M(doc="class of poles and wires"),
    "tree_material": M(doc="class of tree canopies (foliage)"),
    "trunk_material": M("@tree_material", "class of tree trunks (bark); default tree_material"),
    "canopy_parts": I(1, 12, {"int": [3, 5]}, "displaced blobs per tree canopy"),
    "kerb_material": M("@sidewalk_material", "class of kerb stones; default sidewalk_material"),
    "kerb_width_m": F(0.05, 1.0, 0.2, "kerb stone width, metres"),
    "window_frame_material": M("@pole_material", "class of window frames and sills; default pole_material"),
    "balcony_probability": F(0.0, 1.0, 0.3, "chance that a building has balconies"),
    "balcony_material": M("@building_material", "class of balcony slabs and parapets"),
    "street_light_probability": F(0.0, 1.0, 0.5, "chance that a pole is a street light (arm + lamp head)"),
    "signs": I(0, 100, 0, "sign posts (thin pole + printed plate)"),
    "sign_material": M("@pole_material", "class of sign plates (e.g. a print pattern)"),
    "rim_material": M("@pole_material", "class of wheel rims (metal)"),
    "pedestrians": I(0, 100, 0, "pedestrians (box/cylinder/sphere humanoids) on the sidewalks"),
    "clothing_material": M("@car_material", "class of clothing (fabric)"),
    "skin_material": M("@clothing_material", "class of heads (skin)"),
}


def generate(b: Builder):
    L, R = b.draw("street", "length_m"), b.draw("street", "road_width_m")
    S, kh = b.draw("street", "sidewalk_width_m"), b.draw("street", "kerb_height_m")
    _street_ground(b, L, R, S, kh)
    for side in (-1, 1):
        _street_buildings(b, side, L, R, S)
    lane_x = R / 4
    for _ in range(b.draw("street", "cars")):
        _car(b, float(b.rng.choice([-lane_x, lane_x])) + b.u(-0.4, 0.4), b.u(-L / 2 + 3, L / 2 - 3))
    poles = _street_poles(b, L, R, kh)
    _street_wires(b, poles)
    _street_signs(b, L, R, kh)
    _street_trees(b, L, R, S, kh)
    _street_people(b, L, R, S, kh)
    asset_models(b, _sidewalks(b, R, S, L, kh), [])

    def pose(rng: np.random.Generator):
        x = rng.uniform(-R / 2 + 0.8, R / 2 - 0.8)
        y = rng.uniform(-L / 2 + 2, L / 2 - 2)
        z = b.recipe.draw("camera", "height_m", rng)
        # mostly look along the longer stretch of street ahead (not out of its end into the sky)
        ahead_plus_y = (y < 0) if rng.uniform() < 0.85 else (y >= 0)
        yaw = (90.0 if ahead_plus_y else 270.0) + rng.uniform(-20, 20)
        return (x, y, z), yaw

    return pose, world_spec(b), sun_lights(b)


def _street_ground(b: Builder, L, R, S, kh) -> None:
    """Road (lane markings on its centre line), kerb stones and sidewalks on both sides."""
    g = "street"
    road = b.material("street", "road_material")
    # no texture offset: lane markings of an asphalt pattern run along the road's centre line
    b.add("box", (0, 0, -0.1), (R, L, 0.2), road, g, "road", uv_offset_m=(0.0, 0.0))
    sw_mat, kerb_mat = b.material("street", "sidewalk_material"), b.material("street", "kerb_material")
    kw = min(b.draw("street", "kerb_width_m"), S * 0.5)
    for side in (-1, 1):
        b.add(
            "box",
            (side * (R / 2 + kw + (S - kw) / 2), 0, (kh - 0.2) / 2),
            (S - kw, L, kh + 0.2),
            sw_mat,
            g,
            "sidewalk",
        )
        b.add(
            "box",
            (side * (R / 2 + kw / 2), 0, (kh + 0.005 - 0.2) / 2),
            (kw, L, kh + 0.205),
            kerb_mat,
            g,
            "kerb",
            bevel_m=r9(min(0.02, kw * 0.2)),
        )


def _street_buildings(b: Builder, side: int, L, R, S) -> None:
    """Buildings along one side of the street, each with a framed-window facade."""
    y = -L / 2
    for _ in range(b.draw("street", "buildings_per_side")):
        bw = b.u(6.0, 20.0)
        if y + bw > L / 2:
            break
        bh, bd = b.draw("street", "building_height_m"), b.draw("street", "building_depth_m")
        gap = b.u(0.0, 3.0)
        cx, cy = side * (R / 2 + S + bd / 2 + b.u(0.0, 2.0)), y + bw / 2
        bg = b.group("building")
        b.add("box", (cx, cy, bh / 2), (bd, bw, bh), b.material("street", "building_material"), bg, "facade")
        _facade(b, bg, side, cx - side * bd / 2, cy, bw, bh)
        y += bw + gap


def _facade(b: Builder, bg: str, side: int, face_x, cy, bw, bh) -> None:
    """Windows on a floor grid of the facade plane x = ``face_x`` (the street is at -side): each a
    glass pane 6 mm off the facade, set back behind a protruding frame (jambs and head), and a sill
    that stands out further (5 boxes; a tinted glass class darkens the wall seen through it), on
    whole floors (``windows_per_building`` rounded up to a multiple of the columns);
    balconies (slab + parapets) in some columns of the upper floors."""
    floor_h = b.u(2.8, 3.6)
    ww, wh = b.u(0.8, 1.8), b.u(1.1, min(2.0, floor_h - 0.7))
    cols, floors = max(int((bw - 1.0) // (ww + 0.8)), 1), max(int((bh - 0.5) // floor_h), 1)
    n = b.draw("street", "windows_per_building")
    if n == 0:
        return
    # real facades have rows of windows, not windows scattered over the grid: whole floors
    rows = min(-(-n // cols), floors)
    lit = sorted(int(k) for k in b.rng.choice(floors, size=rows, replace=False))
    glass, frame = b.shared("street", "glass_material"), b.shared("street", "window_frame_material")
    ft, depth = b.u(0.05, 0.1), b.u(0.06, 0.14)  # frame bar width, how far the frame stands out
    balconies = b.rng.uniform() < b.draw("street", "balcony_probability")
    bal_mat = b.shared("street", "balcony_material") if balconies else 0
    pitch = bw / cols
    out = -side  # towards the street
    # one texture placement for all windows of the facade: its panes, jambs and heads are then
    # alike, and the studio builds each kind's mesh once and instances it (a sill's depth is drawn
    # per window, so sills keep their own meshes)
    uv = v9(b.texture_rng.uniform(0.0, 100.0, size=2))
    # balconies stack in columns, as on real blocks: the same ones on every upper floor, all alike
    # (narrower than the column pitch, so that side by side ones do not overlap)
    balcony_cols = {c for c in range(cols) if b.rng.uniform() < 0.5} if balconies else set()
    balcony = (b.u(0.8, 1.5), b.u(0.12, 0.2), b.u(0.9, 1.1), min(ww + 1.0, pitch - 0.1)) if balconies else ()

    def x_at(d):  # a plane d metres in front of the facade
        return face_x + out * d

    for row, col in itertools.product(lit, range(cols)):
        yc, zc = cy - bw / 2 + pitch * (col + 0.5), floor_h * row + 0.9 + wh / 2
        b.add("box", (x_at(0.012), yc, zc), (0.012, ww, wh), glass, bg, "window", uv_offset_m=uv)
        for dy, dz, sy, sz in (
            (-(ww + ft) / 2, ft / 2, ft, wh + ft),
            ((ww + ft) / 2, ft / 2, ft, wh + ft),
            (0.0, (wh + ft) / 2, ww, ft),
        ):
            b.add(
                "box",
                (x_at(depth / 2), yc + dy, zc + dz),
                (depth, sy, sz),
                frame,
                bg,
                "window_frame",
                uv_offset_m=uv,
            )
        sill_d = depth + b.u(0.04, 0.1)  # the sill is the frame's bottom bar, standing out further
        b.add(
            "box",
            (x_at(sill_d / 2), yc, zc - wh / 2 - 0.025),
            (sill_d, ww + 2 * ft + 0.1, 0.05),
            frame,
            bg,
            "window_sill",
            uv_offset_m=uv,
        )
        if balconies and row >= 1 and col in balcony_cols:
            _balcony(b, bg, x_at, yc, floor_h * row, balcony, bal_mat, uv)


def _balcony(b: Builder, bg: str, x_at, yc, z_floor, dims, mat, uv) -> None:
    """A balcony slab at floor height ``z_floor`` sticking out ``d`` from the facade, with a solid
    front parapet and two side parapets; ``dims`` = (depth d, slab thickness, parapet height,
    width), metres, one set per facade (its balconies are alike, so their meshes are shared)."""
    d, t, ph, width = dims
    b.add(
        "box",
        (x_at(d / 2), yc, z_floor - t / 2),
        (d, width, t),
        mat,
        bg,
        "balcony",
        bevel_m=0.01,
        uv_offset_m=uv,
    )
    pt = 0.05
    b.add(
        "box",
        (x_at(d - pt / 2), yc, z_floor + ph / 2),
        (pt, width, ph),
        mat,
        bg,
        "balcony_parapet",
        uv_offset_m=uv,
    )
    for s in (-1, 1):
        b.add(
            "box",
            # from the facade to the front parapet's back face, not into it: overlapping boxes
            # with coplanar tops flickered between the two ids from one render to the next
            (x_at((d - pt) / 2), yc + s * (width / 2 - pt / 2), z_floor + ph / 2),
            (d - pt, pt, ph),
            mat,
            bg,
            "balcony_parapet",
            uv_offset_m=uv,
        )


def _street_poles(b: Builder, L, R, kh) -> dict[int, list[tuple[float, float, float]]]:
    """Poles on the sidewalk edge, some of them street lights (an arm over the road and a lamp
    head); returns the pole tops per side for the wires."""
    pr = b.draw("street", "pole_radius_m")
    poles: dict[int, list[tuple[float, float, float]]] = {-1: [], 1: []}
    for _ in range(b.draw("street", "poles")):
        side = int(b.rng.choice([-1, 1]))
        x, y, h = side * (R / 2 + 0.4), b.u(-L / 2 + 1, L / 2 - 1), b.u(4.5, 9.0)
        g, mat = b.group("pole"), b.material("street", "pole_material")
        b.add("cylinder", (x, y, kh + h / 2), (2 * pr, 2 * pr, h), mat, g, "pole")
        poles[side].append((x, y, kh + h))
        if b.rng.uniform() < b.draw("street", "street_light_probability"):
            arm = b.u(1.0, 2.5)
            ar = max(pr * 0.6, 0.02)
            b.add(
                "cylinder",
                (x - side * arm / 2, y, kh + h - 0.15),
                (2 * ar, 2 * ar, arm),
                mat,
                g,
                "light_arm",
                (0.0, 90.0, 0.0),
            )
            b.add(
                "box",
                (x - side * (arm - 0.1), y, kh + h - 0.25),
                (b.u(0.4, 0.7), b.u(0.2, 0.35), b.u(0.1, 0.18)),
                mat,
                g,
                "lamp_head",
                bevel_m=0.02,
            )
    return poles


def _street_wires(b: Builder, poles) -> None:
    if not b.draw("street", "wires"):
        return
    wr = b.draw("street", "wire_radius_m")
    mat = b.material("street", "pole_material")
    for side in (-1, 1):
        ps = sorted(poles[side], key=lambda p: p[1])
        for (x0, y0, z0), (_x1, y1, z1) in zip(ps, ps[1:]):
            z = min(z0, z1) - 0.3
            length = abs(y1 - y0)
            if length > 0.1:
                b.add(
                    "cylinder",
                    (x0, (y0 + y1) / 2, z),
                    (2 * wr, 2 * wr, length),
                    mat,
                    b.group("wire"),
                    "wire",
                    (90.0, 0.0, 0.0),
                )


def _street_signs(b: Builder, L, R, kh) -> None:
    """Sign posts near the kerb: a thin pole and a printed plate (square or round) facing the road."""
    for _ in range(b.draw("street", "signs")):
        side = int(b.rng.choice([-1, 1]))
        x, y, h = side * (R / 2 + 0.5), b.u(-L / 2 + 1, L / 2 - 1), b.u(2.0, 2.8)
        g = b.group("sign")
        b.add("cylinder", (x, y, kh + h / 2), (0.06, 0.06, h), b.shared("street", "pole_material"), g, "pole")
        plate, s = b.material("street", "sign_material"), b.u(0.5, 0.9)
        yaw = 90.0 if b.rng.uniform() < 0.5 else 0.0  # facing along the road or across it
        if b.rng.uniform() < 0.5:
            b.add("box", (x, y, kh + h - s / 2), (s, 0.02, s), plate, g, "sign", (0.0, 0.0, yaw))
        else:
            b.add("cylinder", (x, y, kh + h - s / 2), (s, s, 0.02), plate, g, "sign", (90.0, 0.0, yaw))


def _street_trees(b: Builder, L, R, S, kh) -> None:
    """Trees on the sidewalks: a trunk and a canopy of several displaced blobs around its top."""
    for _ in range(b.draw("street", "trees")):
        side = int(b.rng.choice([-1, 1]))
        x, y = side * (R / 2 + S * b.u(0.5, 0.9)), b.u(-L / 2 + 2, L / 2 - 2)
        tg = b.group("tree")
        leaves, bark = b.material("street", "tree_material"), b.shared("street", "trunk_material")
        th, tr = b.u(2.0, 4.0), b.u(0.1, 0.2)
        b.add("cylinder", (x, y, kh + th / 2), (2 * tr, 2 * tr, th), bark, tg, "trunk")
        cs = b.u(2.0, 4.0)
        for k in range(b.draw("street", "canopy_parts")):
            part = cs * (b.u(0.7, 0.9) if k == 0 else b.u(0.45, 0.7))
            ang, rad = b.u(0, 2 * math.pi), 0.0 if k == 0 else cs * b.u(0.2, 0.4)
            b.add(
                "blob",
                (x + rad * math.cos(ang), y + rad * math.sin(ang), kh + th + cs * 0.3 + b.u(-0.2, 0.3) * cs),
                (part, part, part * b.u(0.7, 0.9)),
                leaves,
                tg,
                "canopy",
                displacement_m=r9(part * 0.08),
                displacement_seed=int(b.rng.integers(0, 2**31 - 1)),
            )


def _street_people(b: Builder, L, R, S, kh) -> None:
    """Pedestrians on the sidewalks: legs, torso, arms (clothing), head (skin), standing upright."""
    for _ in range(b.draw("street", "pedestrians")):
        side = int(b.rng.choice([-1, 1]))
        x, y = side * (R / 2 + 0.3 + (S - 0.3) * b.u(0.2, 0.8)), b.u(-L / 2 + 2, L / 2 - 2)
        _person(b, x, y, kh)


def _person(b: Builder, x, y, kh) -> None:
    """One pedestrian of height 1.5-1.95 m standing at (x, y) on ground height ``kh``."""
    g, yaw = b.group("person"), b.u(0, 360)
    c, s = math.cos(math.radians(yaw)), math.sin(math.radians(yaw))
    height = b.u(1.5, 1.95)
    legs, top = b.shared("street", "clothing_material"), b.material("street", "clothing_material")
    skin = b.material("street", "skin_material")
    leg_h, torso_h, head = height * 0.47, height * 0.33, height * 0.13
    sw, depth = height * b.u(0.2, 0.24), height * b.u(0.1, 0.13)

    def at(lx, ly, z):  # person-local x = forward, y = left
        return (x + c * lx - s * ly, y + s * lx + c * ly, kh + z)

    for sy in (-1, 1):
        b.add(
            "cylinder",
            at(0, sy * sw * 0.25, leg_h / 2),
            (depth * 0.9, depth * 0.9, leg_h),
            legs,
            g,
            "leg",
        )
        b.add(
            "cylinder",
            at(0, sy * (sw / 2 + 0.04), leg_h + torso_h * 0.55),
            (0.08, 0.08, torso_h * 1.05),
            top,
            g,
            "arm",
        )
    b.add(
        "box",
        at(0, 0, leg_h + torso_h / 2),
        (depth, sw, torso_h),
        top,
        g,
        "torso",
        (0, 0, yaw),
        bevel_m=r9(depth * 0.3),
    )
    b.add(
        "sphere",
        at(0, 0, leg_h + torso_h + head * 0.6),
        (head * 0.8, head * 0.75, head),
        skin,
        g,
        "head",
        (0, 0, yaw),
    )


def _car(b: Builder, x, y):
    g = b.group("car")
    yaw = 90.0 + (180.0 if b.rng.uniform() < 0.5 else 0.0) + b.u(-4, 4)
    length, width, body_h = b.u(3.8, 4.8), b.u(1.65, 1.9), b.u(0.6, 0.8)
    clearance, wheel_r = 0.18, b.u(0.3, 0.36)
    f = Frame(b, x, y, yaw, g)  # car-local x = forward, y = left
    body = b.material("street", "car_material")
    f.add(
        "box",
        0,
        0,
        clearance + body_h / 2,
        (length, width, body_h),
        body,
        "car_body",
        bevel_m=r9(b.u(0.05, 0.12)),
        subdivision=0,
    )
    cab_l, cab_h = length * b.u(0.45, 0.6), b.u(0.45, 0.6)
    cab_z = clearance + body_h + cab_h / 2
    f.add("box", -0.1, 0, cab_z, (cab_l, width * 0.9, cab_h), body, "car_cabin", bevel_m=r9(b.u(0.03, 0.08)))
    glass = b.shared("street", "glass_material")
    for side in (-1, 1):
        f.add(
            "box", -0.1, side * width * 0.455, cab_z, (cab_l * 0.85, 0.02, cab_h * 0.75), glass, "car_window"
        )
    for end, role in ((1, "windscreen"), (-1, "rear_window")):
        f.add(
            "box", -0.1 + end * (cab_l / 2 + 0.005), 0, cab_z, (0.02, width * 0.8, cab_h * 0.75), glass, role
        )
    _wheels(f, length, width, wheel_r)


def _wheels(f: Frame, length, width, wheel_r) -> None:
    """Four wheels of the car ``f``: a dark rubber tyre (0.2 m wide, flush with the body side) and a
    metal rim disc (60 % of the tyre's diameter) standing 1.5 cm out of it."""
    tyre, rim = f.b.shared("street", "tyre_material"), f.b.shared("street", "rim_material")
    tw = 0.2
    for lx in (length * 0.32, -length * 0.32):
        for side in (-1, 1):
            ly = side * (width / 2 - tw / 2 - 0.01)
            f.add(
                "cylinder", lx, ly, wheel_r, (2 * wheel_r, 2 * wheel_r, tw), tyre, "wheel", (90.0, 0.0, 0.0)
            )
            f.add(
                "cylinder",
                lx,
                ly + side * (tw / 2 + 0.0075),
                wheel_r,
                (1.2 * wheel_r, 1.2 * wheel_r, 0.015),
                rim,
                "rim",
                (90.0, 0.0, 0.0),
            )


def _floor_discs(b: Builder, foot: Footprints, xlim, ylim, z: float) -> Footprints:
    """``foot`` with a disc for every object standing on the floor at height ``z`` inside the region."""
    for o in b.objects:
        bottom = o.location_m[2] - o.size_m[2] / 2
        x, y = o.location_m[:2]
        if abs(bottom - z) < 0.05 and xlim[0] <= x <= xlim[1] and ylim[0] <= y <= ylim[1]:
            foot.discs.append((x, y, 0.5 * math.hypot(o.size_m[0], o.size_m[1])))
    return foot


def _sidewalks(b: Builder, R, S, L, kh):
    """The street's two sidewalks as model floors (poles and trees already on them are avoided),
    and the road for ``road`` models (cars; the parked cars' footprints are avoided)."""
    road = Footprints(b.model_rng)
    road.discs += [
        (o.location_m[0], o.location_m[1], 0.5 * math.hypot(o.size_m[0], o.size_m[1]))
        for o in b.objects
        if o.role == "car_body"
    ]
    floors = [(road, (-R / 2, R / 2), (-L / 2, L / 2), 0.0, "road")]
    for side in (-1, 1):
        xlim = tuple(sorted((side * R / 2, side * (R / 2 + S))))
        floors.append(
            (
                _floor_discs(b, Footprints(b.model_rng), xlim, (-L / 2, L / 2), kh),
                xlim,
                (-L / 2, L / 2),
                kh,
                "floor",
            )
        )
    return floors


LAYOUT = Layout("street", (Table("street", STREET),), generate)
