"""The ``room`` layout (``scenes/indoor_room.toml``): a furnished living room or bedroom in the
indoor shell: tables and chairs, cabinets, sofas, beds, desks, bookcases, floor lamps, wall
mirrors and clutter on the floor and on tables (``[room]``, with the shell's keys).
"""

from __future__ import annotations

from scenes.builder import Builder, Footprints, Frame
from scenes.furniture import (
    Shell,
    bed,
    cabinet,
    chair,
    desk,
    floor_lamp,
    shelf,
    sideboard_top,
    sofa,
    table,
    wall_slot,
)
from scenes.layouts.indoor import SHELL, clutter_fields, indoor, surface_clutter
from scenes.schema import SAME, F, Field, I, Layout, M, Table

ROOM: dict[str, Field] = {
    "tables": I(0, 20, doc="tables (top + 4 thin legs)"),
    "chairs": I(0, 40, doc="chairs (seat, back, 4 thin legs)"),
    "shelves": I(0, 20, doc="shelves along walls (sides, boards, books and boxes)"),
    "cabinets": I(0, 20, doc="cabinets (bevelled body, doors or drawers, handles)"),
    "sofas": I(0, 10, 0, "sofas against walls (base, arms, back and seat cushions)"),
    "beds": I(0, 4, 0, "beds against walls (frame, mattress, duvet, pillows, headboard)"),
    "desks": I(0, 10, 0, "desks against walls (monitor with stand, keyboard, mouse)"),
    "lamps": I(0, 20, doc="floor lamps (thin pole + shade)"),
    "mirrors": I(0, 10, doc="wall mirrors"),
    **clutter_fields("the floor and on tables"),
    "furniture_material": M(doc="class of tables, chairs, cabinets"),
    "leg_material": M(doc="class of thin legs and poles"),
    "shelf_material": M(doc="class of shelves"),
    "mirror_material": M(doc="class of wall mirrors (e.g. a mirror/polished metal class)"),
    "clutter_material": M(doc="class of clutter and shelf items"),
    "handle_material": SAME("leg_material", "class of cabinet handles"),
    "upholstery_material": SAME("furniture_material", "class of sofas, cushions, mattresses"),
    "book_material": SAME("clutter_material", "class of books on shelves (e.g. print/paper classes)"),
    "screen_material": SAME("clutter_material", "class of monitor screens (glossy, showing content)"),
    "device_material": SAME("leg_material", "class of monitor housings, keyboards and mice"),
    "mesh_dir": Field("path", default="", doc="optional folder of OBJ/PLY/glTF meshes used as clutter"),
    "mesh_probability": F(0.0, 1.0, 0.0, "chance that a clutter object is a user mesh"),
}
"""Contents of the ``room`` layout (``[room]``, after the shell's keys,
:data:`scenes.layouts.indoor.ROOM_SHELL`)."""


def generate(b: Builder):
    return indoor(b, _room_contents)


def _room_contents(b: Builder, shell: Shell, foot: Footprints) -> list:
    """The ``room`` layout's furniture, wall mirrors and clutter."""
    tops = _room_furniture(b, shell, foot)
    _room_wall_items(b, shell)
    surface_clutter(b, "room", shell, foot, tops, on_tops=0.5, meshes=True)
    return tops


def _room_furniture(b: Builder, shell: Shell, foot: Footprints):
    """Tables, chairs, cabinets, sofas, beds, desks, shelves and floor lamps; returns the table,
    desk and sideboard tops (x, y, z, w, d, yaw) that clutter may be put on."""
    W, D = shell.W, shell.D
    xlim, ylim = (-W / 2, W / 2), (-D / 2, D / 2)
    tops: list[tuple[float, float, float, float, float, float]] = []  # x, y, z, w, d, yaw
    for _ in range(b.draw("room", "tables")):
        p = foot.place(0.8, xlim, ylim)
        if p:
            yaw = b.u(0, 180)
            mat = b.material("room", "furniture_material")
            z, w, d = table(b, p[0], p[1], yaw, mat, b.material("room", "leg_material"))
            tops.append((p[0], p[1], z, w, d, yaw))
    for _ in range(b.draw("room", "chairs")):
        p = foot.place(0.35, xlim, ylim)
        if p:
            chair(
                b,
                p[0],
                p[1],
                b.u(0, 360),
                b.shared("room", "furniture_material", 2),
                b.shared("room", "leg_material", 2),
            )
    for _ in range(b.draw("room", "cabinets")):
        w, d, h = b.u(0.4, 1.4), b.u(0.35, 0.6), b.u(0.5, 2.0)
        x, y, yaw = wall_slot(b, W, D, w, d, shell.open_side)
        foot.discs.append((x, y, max(w, d) / 2))
        kind = str(b.rng.choice(["doors", "drawers", "mixed"]))
        mat, handle = b.material("room", "furniture_material"), b.shared("room", "handle_material")
        cabinet(b, Frame(b, x, y, yaw, b.group("cabinet")), w, d, h, mat, handle, kind)
        top = sideboard_top(x, y, yaw, w, d, h)  # low cabinets carry clutter
        if top:
            tops.append(top)
    for _ in range(b.draw("room", "sofas")):
        sofa(b, shell, foot)
    for _ in range(b.draw("room", "beds")):
        bed(b, shell, foot)
    for _ in range(b.draw("room", "desks")):
        w, d = b.u(1.0, 1.6), b.u(0.55, 0.75)
        x, y, yaw = wall_slot(b, W, D, w, d, shell.open_side)
        foot.discs.append((x, y, max(w, d) / 2))
        f = Frame(b, x, y, yaw, b.group("desk"))
        mats = {
            "top": b.material("room", "furniture_material"),
            "leg": b.material("room", "leg_material"),
            "screen": b.shared("room", "screen_material", 2),
            "device": b.shared("room", "device_material"),
        }
        z = desk(b, f, w, d, mats, int(b.rng.integers(1, 3)))
        tops.append((x, y, z, w * 0.9, d * 0.5, yaw))
        if b.rng.uniform() < 0.7:
            cx, cy, _ = f.at(b.u(-0.2, 0.2), -d / 2 - 0.3, 0.0)
            chair(b, cx, cy, yaw + b.u(-25, 25), mats["top"], mats["leg"])
    for _ in range(b.draw("room", "shelves")):
        mat = b.material("room", "shelf_material")
        shelf(
            b,
            shell,
            mat,
            ("room", "book_material"),
            b.material("room", "clutter_material"),
            b.recipe.get("room", "clutter_shapes"),
            foot,
        )
    for _ in range(b.draw("room", "lamps")):
        p = foot.place(0.2, xlim, ylim)
        if p:
            floor_lamp(
                b, p[0], p[1], b.material("room", "leg_material"), b.material("room", "furniture_material")
            )
    return tops


def _room_wall_items(b: Builder, shell: Shell):
    """Wall mirrors (windows are cut into the walls by the shell)."""
    for _ in range(b.draw("room", "mirrors")):
        w, h = b.u(0.4, 1.5), b.u(0.5, 1.8)
        x, y, yaw = wall_slot(b, shell.W, shell.D, w, 0.02, shell.open_side)
        b.add(
            "box",
            (x, y, b.u(h / 2 + 0.1, max(h / 2 + 0.1, shell.H - h / 2 - 0.1))),
            (w, 0.02, h),
            b.material("room", "mirror_material"),
            b.group("mirror"),
            "mirror",
            (0, 0, yaw),
        )


LAYOUT = Layout("room", (SHELL, Table("room", ROOM, part="contents")), generate)
