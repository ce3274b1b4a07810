"""Small analytic scenes for the sensor experiments and benchmarks (Mitsuba shape dicts).

Coordinates: the sensor's camera frame is the world (OpenCV: x right, y down, z forward).
"""

from __future__ import annotations

import math

import mitsuba as mi


def _diffuse(reflectance: float) -> dict:
    if not 0 <= reflectance <= 1:
        raise ValueError(f"reflectance must be in [0, 1], got {reflectance}")
    return {"type": "diffuse", "reflectance": {"type": "rgb", "value": float(reflectance)}}


def plane(
    distance_m: float,
    reflectance: float = 1.0,
    angle_deg: float = 0.0,
    size_m: float = 40.0,
    offset_x_m: float = 0.0,
    offset_y_m: float = 0.0,
) -> dict:
    """A diffuse square facing the sensor at depth ``distance_m``, tilted by ``angle_deg`` about the
    vertical axis through its centre (``offset_x_m``, ``offset_y_m``, ``distance_m``)."""
    if not distance_m > 0:
        raise ValueError(f"plane distance_m must be > 0, got {distance_m}")
    if not size_m > 0:
        raise ValueError(f"plane size_m must be > 0, got {size_m}")
    T = (
        mi.ScalarTransform4f()
        .translate([offset_x_m, offset_y_m, distance_m])
        .rotate([0, 1, 0], angle_deg)
        .rotate([1, 0, 0], 180)
        .scale(size_m / 2)
    )
    return {"type": "rectangle", "to_world": T, "bsdf": _diffuse(reflectance)}


def corner(edge_m: float = 1.5, reflectance: float = 0.8, height_m: float = 3.0) -> list[dict]:
    """Two walls meeting at 90 degrees along a vertical edge ``edge_m`` ahead, each at 45 degrees
    to the view: a concave corner facing the sensor."""
    if not edge_m > 0:
        raise ValueError(f"corner edge_m must be > 0, got {edge_m}")
    half = edge_m / math.sqrt(2)
    walls = []
    for sign in (-1, 1):
        T = (
            mi.ScalarTransform4f()
            .translate([sign * edge_m / 2, 0, edge_m / 2])
            .rotate([0, 1, 0], sign * 45)
            .scale([half * 1.0001, height_m, 1])
        )
        walls.append(
            {"type": "rectangle", "to_world": T, "bsdf": _diffuse(reflectance), "flip_normals": True}
        )
    return walls


def room(depth_m: float = 4.0, half_width_m: float = 3.0, half_height_m: float = 1.5) -> list[dict]:
    """A small room (back wall, floor, ceiling, side walls) with a 0.8 m box on the floor."""

    def rect(T, rho):
        return {"type": "rectangle", "to_world": T, "flip_normals": True, "bsdf": _diffuse(rho)}

    S = mi.ScalarTransform4f
    d, w, h = depth_m, half_width_m, half_height_m
    return [
        rect(S().translate([0, 0, d]).scale([w, h, 1]), 0.6),  # back wall
        rect(S().translate([0, h, d / 2]).rotate([1, 0, 0], -90).scale([w, d / 2, 1]), 0.3),  # floor (y down)
        rect(S().translate([0, -h, d / 2]).rotate([1, 0, 0], 90).scale([w, d / 2, 1]), 0.8),  # ceiling
        rect(S().translate([-w, 0, d / 2]).rotate([0, 1, 0], 90).scale([d / 2, h, 1]), 0.5),  # left wall
        rect(S().translate([w, 0, d / 2]).rotate([0, 1, 0], -90).scale([d / 2, h, 1]), 0.5),  # right wall
        {
            "type": "cube",
            "to_world": S().translate([0.4, h - 0.6, d * 0.55]).scale(0.4),
            "bsdf": _diffuse(0.7),
        },
    ]
