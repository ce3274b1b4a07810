"""The ``office`` layout (``scenes/office.toml``) in the indoor shell: glass partitions, desks with
monitors, keyboards and office chairs, filing cabinets, bookcases and clutter (``[office]``).
"""

from __future__ import annotations

from scenes.builder import Builder, Footprints, Frame
from scenes.furniture import (
    Shell,
    cabinet,
    desk,
    glass_partition,
    office_chair,
    shelf,
    sideboard_top,
    wall_slot,
)
from scenes.layouts.indoor import SHELL, clutter_fields, indoor, surface_clutter
from scenes.schema import SAME, F, Field, I, Layout, M, Table

OFFICE: dict[str, Field] = {
    "desks": I(0, 20, doc="desks (top, panel or leg frame, monitors, keyboard, mouse)"),
    "monitors_per_desk": I(1, 3, {"int": [1, 2]}, "monitors on each desk"),
    "office_chairs": F(0.0, 1.0, 0.8, "chance that a desk has an office chair (5-star base, chrome column)"),
    "partitions": I(0, 10, 0, "glass partitions or doors (glass in a thin metal frame)"),
    "cabinets": I(0, 20, 0, "filing cabinets with drawers and handles"),
    "shelves": I(0, 20, 0, "shelves with books, binders and boxes"),
    **clutter_fields("desks and the floor", 0, {"loguniform": [0.05, 0.3]}),
    "desk_material": M(doc="class of desk tops and cabinets"),
    "leg_material": M(doc="class of desk frames and legs"),
    "chair_material": M(doc="class of office chair seats and backs (e.g. black plastic, fabric)"),
    "chrome_material": M(doc="class of chair columns and bases (polished metal)"),
    "screen_material": M(doc="class of monitor screens (glossy black glass showing content)"),
    "device_material": M(doc="class of monitor housings, keyboards and mice (e.g. black plastic)"),
    "glass_material": M(doc="class of glass partitions"),
    "frame_material": M(doc="class of partition frames (aluminium)"),
    "handle_material": M(doc="class of cabinet handles"),
    "shelf_material": SAME("desk_material", "class of shelves"),
    "book_material": M(doc="class of books and binders (print/paper classes)"),
    "clutter_material": M(doc="class of clutter"),
}
"""Contents of the ``office`` layout (``[office]``; the shell is ``[room]``)."""


def generate(b: Builder):
    return indoor(b, _office_contents)


def _office_contents(b: Builder, shell: Shell, foot: Footprints) -> list:
    """Glass partitions, desks with monitors, keyboards and office chairs, filing cabinets,
    bookcases and clutter (``[office]``)."""
    W, D = shell.W, shell.D
    xlim, ylim = (-W / 2, W / 2), (-D / 2, D / 2)
    for _ in range(b.draw("office", "partitions")):
        mats = {k: b.shared("office", f"{k}_material") for k in ("glass", "frame", "handle")}
        glass_partition(b, shell, foot, mats)
    tops = []
    for _ in range(b.draw("office", "desks")):
        w, d = b.u(1.2, 1.8), b.u(0.65, 0.8)
        if b.rng.uniform() < 0.5:
            x, y, yaw = wall_slot(b, W, D, w, d, shell.open_side)
            foot.discs.append((x, y, max(w, d) / 2))
        else:
            p = foot.place(max(w, d) / 2 + 0.3, xlim, ylim)
            if not p:
                continue
            (x, y), yaw = p, float(b.rng.choice([0.0, 90.0, 180.0, 270.0])) + b.u(-5, 5)
        f = Frame(b, x, y, yaw, b.group("desk"))
        mats = {
            "top": b.shared("office", "desk_material", 2),
            "leg": b.shared("office", "leg_material"),
            "screen": b.shared("office", "screen_material", 3),
            "device": b.shared("office", "device_material"),
        }
        z = desk(b, f, w, d, mats, b.draw("office", "monitors_per_desk"))
        tops.append((x, y, z, w * 0.9, d * 0.4, yaw))
        if b.rng.uniform() < b.draw("office", "office_chairs"):
            cx, cy, _ = f.at(b.u(-0.25, 0.25), -d / 2 - b.u(0.25, 0.45), 0.0)
            office_chair(
                b,
                cx,
                cy,
                yaw + b.u(-30, 30),
                b.shared("office", "chair_material"),
                b.shared("office", "chrome_material"),
            )
    for _ in range(b.draw("office", "cabinets")):
        w, d, h = b.u(0.4, 0.9), b.u(0.45, 0.65), b.u(0.55, 1.4)
        x, y, yaw = wall_slot(b, W, D, w, d, shell.open_side)
        foot.discs.append((x, y, max(w, d) / 2))
        f = Frame(b, x, y, yaw, b.group("cabinet"))
        cabinet(
            b,
            f,
            w,
            d,
            h,
            b.shared("office", "desk_material", 2),
            b.shared("office", "handle_material"),
            "drawers" if b.rng.uniform() < 0.7 else "doors",
        )
        top = sideboard_top(x, y, yaw, w, d, h)  # low cabinets carry clutter
        if top:
            tops.append(top)
    for _ in range(b.draw("office", "shelves")):
        shelf(
            b,
            shell,
            b.material("office", "shelf_material"),
            ("office", "book_material"),
            b.material("office", "clutter_material"),
            b.recipe.get("office", "clutter_shapes"),
            foot,
        )
    surface_clutter(b, "office", shell, foot, tops)
    return tops


LAYOUT = Layout("office", (SHELL, Table("office", OFFICE)), generate)
