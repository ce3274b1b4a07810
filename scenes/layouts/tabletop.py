"""The ``tabletop`` layout (``scenes/tabletop.toml``): objects, thin pens and wires on a table in
front of a wall under a lamp (``[tabletop]``), seen by a look-at camera placed by distance and
pitch (``camera.distance_m`` instead of ``camera.height_m``).
"""

from __future__ import annotations

import math

import numpy as np

from scenes.builder import Builder, Footprints, asset_models, r9, sun_lights, v9, world_spec
from scenes.schema import SAME, F, Field, I, Layout, M, S, Table
from scenes.spec import LightSpec

TABLETOP: dict[str, Field] = {
    "table_width_m": F(0.3, 5.0, doc="table extent along x, metres"),
    "table_depth_m": F(0.3, 5.0, doc="table extent along y, metres"),
    "table_material": M(doc="class of the table top"),
    "back_wall": Field("bool", default=True, doc="a wall behind the table"),
    "wall_material": M(doc="class of the wall (and of the floor unless floor_material says otherwise)"),
    "floor_material": SAME("wall_material", "class of the floor under the table"),
    "objects": I(0, 200, doc="objects on the table"),
    "object_size_m": F(0.005, 1.0, doc="object size, metres"),
    "object_shapes": S(
        "shape of each object: a primitive (box/cylinder/sphere/cone/torus/blob) "
        "or an object of scenes/objects.py (mug/bottle/can/book/papers/cable/ball)"
    ),
    "object_material": M(doc="class of the objects"),
    "thin_objects": I(0, 50, 2, "pens, wires and sticks (radius below 5 mm)"),
    "mesh_dir": Field("path", default="", doc="optional folder of OBJ/PLY/glTF meshes"),
    "mesh_probability": F(0.0, 1.0, 0.0, "chance that an object is a user mesh"),
    "lamp_power_w": F(0.0, 2000.0, 50.0, "power of the lamp above the table, W"),
    "lamp_nir_intensity": F(0.0, 1.0, 0.0, "NIR radiant intensity of the lamp, W sr^-1 nm^-1"),
}


CAMERA = {"distance_m": F(0.1, 5.0, doc="distance from the look-at point on the table, metres")}
"""``[camera]`` keys of the look-at camera (replacing ``height_m``)."""


def generate(b: Builder):
    tw, td = b.draw("tabletop", "table_width_m"), b.draw("tabletop", "table_depth_m")
    top = b.u(0.70, 0.78)
    g = "table"
    wall_mat = b.material("tabletop", "wall_material")
    b.add("box", (0, 0, -0.05), (8.0, 8.0, 0.1), b.material("tabletop", "floor_material"), g, "floor")
    b.add(
        "box",
        (0, 0, top - 0.02),
        (tw, td, 0.04),
        b.material("tabletop", "table_material"),
        g,
        "table_top",
        bevel_m=0.004,
    )
    for sx in (-1, 1):
        for sy in (-1, 1):
            b.add(
                "cylinder",
                (sx * (tw / 2 - 0.05), sy * (td / 2 - 0.05), (top - 0.04) / 2),
                (0.05, 0.05, top - 0.04),
                wall_mat,
                g,
                "leg",
            )
    if b.draw("tabletop", "back_wall"):
        b.add("box", (0, td / 2 + b.u(0.05, 0.5) + 0.05, 1.5), (8.0, 0.1, 3.0), wall_mat, g, "wall")
    foot = Footprints(b.rng)
    xlim, ylim = (-tw / 2, tw / 2), (-td / 2, td / 2)
    mesh_dir, mesh_p = b.draw("tabletop", "mesh_dir"), b.draw("tabletop", "mesh_probability")
    centres = []
    for _ in range(b.draw("tabletop", "objects")):
        size = b.draw("tabletop", "object_size_m")
        p = foot.place(size * 0.72, xlim, ylim)
        if p:
            o = b.primitive(
                (p[0], p[1], 0),
                size,
                b.material("tabletop", "object_material"),
                b.group("object"),
                "object",
                mesh_dir,
                mesh_p,
                on_surface_z=top,
                shapes=b.recipe.get("tabletop", "object_shapes"),
            )
            centres.append(o.location_m)
    for _ in range(b.draw("tabletop", "thin_objects")):
        length, r = b.u(0.08, 0.3), b.u(0.001, 0.005)
        x, y = b.u(-tw / 2 + 0.15, tw / 2 - 0.15), b.u(-td / 2 + 0.15, td / 2 - 0.15)
        b.add(
            "cylinder",
            (x, y, top + r),
            (2 * r, 2 * r, length),
            b.material("tabletop", "object_material"),
            b.group("thin"),
            "thin",
            (0.0, 90.0, b.u(0, 180)),
        )
    centres += asset_models(b, _tabletop_floor(b, tw, td), [(0.0, 0.0, top, tw, td, 0.0)], {0: foot})

    def pose(rng: np.random.Generator):
        if centres and rng.uniform() < 0.7:
            tx, ty, tz = centres[int(rng.integers(len(centres)))]
        else:
            tx, ty, tz = rng.uniform(-tw / 3, tw / 3), rng.uniform(-td / 3, td / 3), top
        dist = b.recipe.draw("camera", "distance_m", rng)
        pitch = math.radians(b.recipe.draw("camera", "pitch_deg", rng))
        yaw = rng.uniform(45.0, 135.0)  # looking towards +y (the wall), from the front half
        f = np.array(
            [
                math.cos(pitch) * math.cos(math.radians(yaw)),
                math.cos(pitch) * math.sin(math.radians(yaw)),
                math.sin(pitch),
            ]
        )
        pos = np.array([tx, ty, tz]) - dist * f
        return tuple(pos), yaw, math.degrees(pitch)

    return (
        pose,
        world_spec(b),
        sun_lights(b)
        + [
            LightSpec(
                kind="point",
                name="lamp",
                location_m=v9((b.u(-0.5, 0.5), b.u(-0.8, 0.0), top + b.u(0.8, 1.5))),
                rotation_deg=(0.0, 0.0, 0.0),
                strength=r9(b.draw("tabletop", "lamp_power_w")),
                color=(1.0, 0.95, 0.9),
                size_m=0.05,
                nir_strength=r9(b.draw("tabletop", "lamp_nir_intensity")),
            )
        ],
    )


def _tabletop_floor(b: Builder, tw, td):
    """The tabletop layout's floor in front of the wall, around the table."""
    foot = Footprints(b.model_rng)
    foot.discs.append((0.0, 0.0, 0.5 * math.hypot(tw, td) + 0.1))
    return [(foot, (-3.0, 3.0), (-3.0, td / 2), 0.0, "floor")]


LAYOUT = Layout(
    "tabletop", (Table("tabletop", TABLETOP),), generate, camera=CAMERA, camera_replaces=("height_m",)
)
