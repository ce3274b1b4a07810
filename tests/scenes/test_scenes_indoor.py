"""Indoor layouts (room, office, kitchen; numpy only): furniture with parts, windows cut into the
walls with an exterior behind them, decoration, bevel radii from the recipe, and the recipe
checks of the new keys."""

from __future__ import annotations

import collections
from pathlib import Path

import numpy as np
import pytest

from scenes.camera_pose import ray_box_hits
from scenes.recipe import load_recipe
from scenes.sample import sample
from scenes.schema import RecipeError
from scenes.spec import rotation_matrix_deg, spec_to_json

pytestmark = pytest.mark.core

ROOT = Path(__file__).resolve().parents[2]
SCENES = ROOT / "scenes"
N = 12


def _specs(name: str, n: int = N, seed: int = 4):
    recipe = load_recipe(SCENES / f"{name}.toml")
    return [sample(recipe, seed, i) for i in range(n)]


def _groups(spec):
    groups = collections.defaultdict(list)
    for o in spec.objects:
        groups[o.group].append(o)
    return groups


def _local(o, parent):
    """Centre of ``o`` in the box frame of ``parent`` (metres)."""
    R = np.array(rotation_matrix_deg(parent.rotation_deg))
    return R.T @ (np.array(o.location_m) - np.array(parent.location_m))


def _boxes(objs):
    c = np.array([o.location_m for o in objs], dtype=np.float64)
    R = np.array([rotation_matrix_deg(o.rotation_deg) for o in objs], dtype=np.float64)
    return c, R, np.array([o.size_m for o in objs], dtype=np.float64) / 2


@pytest.mark.parametrize("name", ["office", "kitchen"])
def test_new_recipes_are_deterministic_and_use_their_layout(name):
    recipe = load_recipe(SCENES / f"{name}.toml")
    assert recipe.layout == name and recipe.name == name
    a, b = sample(recipe, 7, 3), sample(load_recipe(SCENES / f"{name}.toml"), 7, 3)
    assert spec_to_json(a) == spec_to_json(b)
    assert spec_to_json(sample(recipe, 7, 4)) != spec_to_json(a)


def test_cabinet_fronts_carry_their_handles():
    seen = 0
    for spec in _specs("indoor_room", 20) + _specs("office", 6):
        for g, objs in _groups(spec).items():
            if not g.startswith("cabinet_"):
                continue
            (body,) = [o for o in objs if o.role == "cabinet"]
            fronts = [o for o in objs if o.role in ("door", "drawer")]
            handles = [o for o in objs if o.role == "handle"]
            assert fronts and len(handles) == len(fronts), g
            for h in handles:  # each handle sits on the front face of one door/drawer, inside it
                on = []
                for f in fronts:
                    p = _local(h, f)
                    inside = abs(p[0]) < f.size_m[0] / 2 and abs(p[2]) < f.size_m[2] / 2
                    touching = (
                        abs(-p[1] - (f.size_m[1] + h.size_m[1]) / 2) < 1e-3 if h.shape == "box" else True
                    )
                    on.append(inside and touching and p[1] < 0)
                assert sum(on) == 1, (g, h.name)
            # fronts cover the body's front, within a few millimetres
            assert sum(f.size_m[0] * f.size_m[2] for f in fronts) == pytest.approx(
                body.size_m[0] * body.size_m[2], rel=0.06
            )
            seen += 1
    assert seen >= 10


def test_shelves_are_filled_with_books_standing_on_boards():
    books = colours = 0
    for spec in _specs("indoor_room", 20):
        mats = {m.material_id: m for m in spec.materials}
        for g, objs in _groups(spec).items():
            if not g.startswith("shelf_"):
                continue
            boards = [o for o in objs if o.role == "shelf_board"]
            tops = sorted(o.location_m[2] + o.size_m[2] / 2 for o in boards)
            shelf_books = [o for o in objs if o.role == "book"]
            for o in shelf_books:
                bottom = o.location_m[2] - o.size_m[2] / 2
                assert min(abs(bottom - t) for t in tops) < 1e-6, o.name
                assert 0.015 <= o.size_m[0] <= 0.06 and o.bevel_m > 0
            books += len(shelf_books)
            colours += len({mats[o.material_id].base_color for o in shelf_books})
            assert {mats[o.material_id].pattern for o in shelf_books} <= {"print", "paper", "cardboard"}
            heights = [o.size_m[2] for o in shelf_books]
            if len(heights) > 5:
                assert np.std(heights) > 0.005, "spines of varied height"
    assert books > 100 and colours > 10


def test_furniture_has_its_parts():
    roles = collections.Counter()
    for spec in _specs("indoor_room", 30):
        for g, objs in _groups(spec).items():
            r = {o.role for o in objs}
            if g.startswith("sofa_"):
                assert {"sofa_base", "sofa_back", "sofa_arm", "cushion", "back_cushion"} <= r
            if g.startswith("bed_"):
                assert {"bed_frame", "mattress", "duvet", "pillow", "headboard"} <= r
            if g.startswith("desk_"):
                assert {"desk_top", "monitor", "screen", "keyboard", "mouse", "monitor_neck"} <= r
            if g.startswith("plant_"):
                assert {"pot", "foliage"} <= r <= {"pot", "stem", "foliage"}
            if g.startswith("picture_"):
                assert r == {"picture_frame", "picture"}
        roles.update(o.role for o in spec.objects)
    for role in (
        "cushion",
        "mattress",
        "monitor",
        "book",
        "foliage",
        "rug",
        "curtain",
        "skirting",
        "picture",
        "ceiling_lamp",
        "window_frame",
        "facade",
        "ground",
    ):
        assert roles[role] > 0, role


def test_windows_are_holes_in_the_walls_with_an_exterior_behind():
    hits = 0
    for spec in _specs("indoor_room", 20) + _specs("office", 10) + _specs("kitchen", 10):
        walls = [o for o in spec.objects if o.role == "wall"]
        outside = [o for o in spec.objects if o.group == "exterior"]
        for pane in (o for o in spec.objects if o.role == "window"):
            R = np.array(rotation_matrix_deg(pane.rotation_deg))
            out_dir = R[:, 1]  # the pane's local +y points out of the room
            c = np.array(pane.location_m)
            # no wall piece covers the opening, from either side of the pane
            for d in (out_dir, -out_dir):
                t = ray_box_hits(c + d * 0.02, d[None, :], _boxes(walls))[0]
                assert t > 0.3, (spec.index, pane.name, t)
            if outside:
                t = ray_box_hits(c + out_dir * 0.02, (out_dir + [0, 0, -0.05])[None, :], _boxes(outside))[0]
                assert np.isfinite(t) and t < 250.0
                hits += 1
        # the wall pieces and the openings tile each wall: piece areas + opening areas = wall area
        groups = _groups(spec)
        for (axis, coord), pieces in _by_plane(walls).items():
            along = 1 - axis
            lo = min(o.location_m[along] - o.size_m[along] / 2 for o in pieces)
            hi = max(o.location_m[along] + o.size_m[along] / 2 for o in pieces)
            H = max(o.location_m[2] + o.size_m[2] / 2 for o in pieces)
            area = sum(o.size_m[along] * o.size_m[2] for o in pieces)
            for pane in spec.objects:
                if pane.role == "window" and abs(pane.location_m[axis] - coord) < 1e-6:
                    bars = [o for o in groups[pane.group] if o.role == "window_frame"]
                    w = max(o.size_m[0] for o in bars)
                    fw = next(o.size_m[2] for o in bars if o.size_m[0] == w)
                    area += w * (max(o.size_m[2] for o in bars) + 2 * fw)
            assert area == pytest.approx((hi - lo) * H, rel=1e-6), (spec.index, axis, coord)
    assert hits > 10


def _by_plane(walls):
    """Wall pieces by (normal axis, coordinate): the thin horizontal extent is the normal."""
    planes = collections.defaultdict(list)
    for o in walls:
        axis = 0 if o.size_m[0] < o.size_m[1] else 1
        planes[(axis, round(o.location_m[axis], 6))].append(o)
    return planes


def test_office_hard_cases():
    chrome = glass = screens = dark = 0
    for spec in _specs("office", 15):
        mats = {m.material_id: m for m in spec.materials}
        for o in spec.objects:
            m = mats[o.material_id]
            if o.role == "chair_column":
                chrome += m.metallic == 1.0 and m.roughness <= 0.05
                assert o.size_m[0] <= 0.05 and o.size_m[2] > 5 * o.size_m[0]
            if o.role == "glass_partition":
                glass += m.transmission == 1.0
            if o.role == "screen":
                screens += m.nir_reflectance < 0.1 and m.roughness <= 0.12 and m.pattern == "print"
            if o.role in ("keyboard", "caster"):
                dark += m.nir_reflectance < 0.05
    assert chrome > 5 and glass > 3 and screens > 5 and dark > 5


def test_kitchen_counters_sink_and_appliances():
    sinks = glass_doors = 0
    for spec in _specs("kitchen", 15):
        mats = {m.material_id: m for m in spec.materials}
        roles = collections.Counter(o.role for o in spec.objects)
        assert roles["worktop"] >= 1 and roles["handle"] >= 2 and roles["backsplash"] >= 1
        for o in spec.objects:
            m = mats[o.material_id]
            if o.role in ("oven", "dishwasher", "fridge", "hob"):
                assert m.nir_reflectance <= 0.05 and m.roughness <= 0.15, o.name
            if o.role == "worktop":
                assert m.roughness <= 0.15 and m.pattern in ("marble", "concrete")
            if o.role == "backsplash":
                assert m.pattern in ("tiles", "marble")
            glass_doors += o.role == "glass_door" and m.transmission == 1.0
        worktops = [o for o in spec.objects if o.role == "worktop"]
        for g, objs in _groups(spec).items():
            if not g.startswith("sink_"):
                continue
            sinks += 1
            basin = [o for o in objs if o.role == "sink"]
            assert len(basin) == 5 and mats[basin[0].material_id].metallic == 1.0
            bottom = min(basin, key=lambda o: o.location_m[2])
            top_z = max(o.location_m[2] + o.size_m[2] / 2 for o in worktops)
            # looking straight down into the basin: no worktop piece above its bottom's centre
            t = ray_box_hits(
                np.array([*bottom.location_m[:2], top_z + 0.5]), np.array([[0, 0, -1.0]]), _boxes(worktops)
            )[0]
            assert np.isinf(t), g
            assert any(o.role == "tap" for o in objs) and any(o.role == "tap_spout" for o in objs)
    assert sinks >= 10 and glass_doors > 0


def test_bevel_radius_comes_from_the_recipe(tmp_path):
    text = (SCENES / "indoor_room.toml").read_text()
    old = "bevel_m = {uniform = [0.002, 0.01]}"
    assert old in text
    path = tmp_path / "r.toml"
    path.write_text(text.replace(old, "bevel_m = 0.007"))
    roles = ("door", "drawer", "desk_top", "shelf_board", "bed_frame", "window_frame", "picture_frame")
    seen = 0
    for i in range(10):
        for o in sample(path, 3, i).objects:
            if o.role in roles:
                assert o.bevel_m == pytest.approx(min(0.007, 0.25 * min(o.size_m)), abs=1e-9), o.name
                seen += 1
    assert seen > 20
    path.write_text(text.replace(old, "bevel_m = 0.0"))
    assert all(o.bevel_m == 0 for o in sample(path, 3, 0).objects if o.role in roles)


def test_unset_material_keys_fall_back_to_their_same_as_key(tmp_path):
    text = (SCENES / "indoor_room.toml").read_text()
    path = tmp_path / "r.toml"
    line = 'window_frame_material = {choice = ["paint", "wood", "metal"], weights = [0.5, 0.3, 0.2]}\n'
    assert line in text
    path.write_text(text.replace(line, ""))
    r = load_recipe(path)
    assert r.get("room", "window_frame_material") == r.get("room", "wall_material")


@pytest.mark.parametrize(
    "recipe,old,new,key,words",
    [
        (
            "indoor_room",
            "curtain_probability = 0.5",
            "curtain_probability = 1.5",
            "room.curtain_probability",
            "out of range",
        ),
        ("indoor_room", "beds = {int = [0, 1]}", "beds = 9", "room.beds", "out of range"),
        (
            "indoor_room",
            'book_material = {choice = ["book", "paper"], weights = [0.8, 0.2]}',
            'book_material = "comic"',
            "room.book_material",
            "unknown material class 'comic'",
        ),
        (
            "indoor_room",
            "bevel_m = {uniform = [0.002, 0.01]}",
            "bevel_m = 0.2",
            "room.bevel_m",
            "out of range",
        ),
        (
            "office",
            "monitors_per_desk = {int = [1, 2]}",
            "monitors_per_desk = 4",
            "office.monitors_per_desk",
            "out of range",
        ),
        (
            "office",
            'chrome_material = "chrome"',
            'chrome_material = "gold"',
            "office.chrome_material",
            "unknown material class 'gold'",
        ),
        (
            "office",
            'desk_material = {choice = ["laminate", "wood", "dark"], weights = [0.5, 0.3, 0.2]}',
            "",
            "office.desk_material",
            "required key missing",
        ),
        (
            "office",
            "partitions = {int = [0, 2]}",
            "partitions = {int = [0, 2]}\nwindows = 1",
            "office.windows",
            "unknown key",
        ),
        (
            "kitchen",
            "counter_walls = {int = [1, 2]}",
            "counter_walls = 3",
            "kitchen.counter_walls",
            "out of range",
        ),
        (
            "kitchen",
            "glass_door_probability = 0.3",
            'glass_door_probability = "often"',
            "kitchen.glass_door_probability",
            "expected a number",
        ),
        ("kitchen", 'worktop_material = "stone"', "", "kitchen.worktop_material", "required key missing"),
        ("kitchen", "[kitchen]", "[kitchn]\nx = 1\n[kitchen]", "kitchn", "unknown section"),
        ("indoor_room", "doors = {int = [0, 2]}", "doors = 5", "room.doors", "out of range"),
        (
            "office",
            "radiator_probability = 0.6",
            "radiator_probability = 1.5",
            "room.radiator_probability",
            "out of range",
        ),
        (
            "kitchen",
            'door_handle_material = "metal"',
            'door_handle_material = "brass"',
            "room.door_handle_material",
            "unknown material class",
        ),
    ],
)
def test_new_keys_fail_with_file_and_key(tmp_path, recipe, old, new, key, words):
    text = (SCENES / f"{recipe}.toml").read_text()
    assert old in text, old
    path = tmp_path / "bad.toml"
    path.write_text(text.replace(old, new, 1))
    with pytest.raises(RecipeError) as info:
        load_recipe(path)
    assert str(info.value).startswith(f"{path}: {key}") and words in str(info.value), str(info.value)


@pytest.mark.parametrize("name", ["indoor_room", "office", "kitchen"])
def test_small_crowded_rooms_sample_without_errors(tmp_path, name):
    """The smallest room the schema allows, crowded: every part still fits (or is left out)."""
    import re

    from scenes.sample import SamplingError

    text = (SCENES / f"{name}.toml").read_text()
    for key, value in (("width_m", "1.5"), ("depth_m", "1.5"), ("height_m", "2.0"), ("windows", "4")):
        text = re.sub(rf"(?m)^{key} = .*$", f"{key} = {value}", text, count=1)
    crowded = ("desks", "partitions", "cabinets", "shelves", "beds", "sofas", "plants", "pictures", "rugs")
    for key in crowded + ("doors", "wall_fixtures"):
        text = re.sub(rf"(?m)^{key} = .*$", f"{key} = 3", text)
    path = tmp_path / f"{name}.toml"
    path.write_text(text)
    recipe = load_recipe(path)
    ok = 0
    for i in range(15):
        try:
            spec = sample(recipe, 0, i)
        except SamplingError:  # no free camera pose in a crowded 1.5 m room is a clean failure
            continue
        ok += 1
        assert all(min(o.size_m if o.shape != "plane" else o.size_m[:2]) > 0 for o in spec.objects)
    assert ok > 0


def _wall_gap(o, walls) -> float:
    """Distance from the centre of ``o`` along its local +y (towards the wall it stands against)
    to the nearest wall piece, metres."""
    R = np.array(rotation_matrix_deg(o.rotation_deg))
    return float(ray_box_hits(np.array(o.location_m), R[:, 1][None, :], _boxes(walls))[0])


def _along(o) -> tuple[int, float, float]:
    """(normal axis, coordinate along the wall, coordinate of the wall plane) of a wall-mounted part."""
    R = np.array(rotation_matrix_deg(o.rotation_deg))
    axis = int(np.argmax(np.abs(R[:2, 1])))
    return axis, float(o.location_m[1 - axis]), float(o.location_m[axis])


_WALL_THINGS = ("switch", "socket", "picture", "picture_frame", "skirting", "rug", "radiator", "curtain")


def test_doors_stand_on_the_floor_against_a_wall_clear_of_windows():
    from scenes.layouts.indoor import DOOR_HEIGHT_M, DOOR_WIDTH_M

    doors = 0
    for spec in _specs("indoor_room", 30) + _specs("office", 15) + _specs("kitchen", 15):
        walls = [o for o in spec.objects if o.role == "wall"]
        groups = _groups(spec)
        panes = [o for o in spec.objects if o.role == "window"]
        for leaf in (o for o in spec.objects if o.role == "door_leaf"):
            doors += 1
            w, t, h = leaf.size_m
            assert leaf.location_m[2] - h / 2 == pytest.approx(0.0, abs=1e-9)  # on the floor
            assert DOOR_WIDTH_M[0] <= w <= DOOR_WIDTH_M[1] and h <= DOOR_HEIGHT_M[1]
            assert _wall_gap(leaf, walls) == pytest.approx(t / 2, abs=1e-6)  # its back on the wall
            parts = groups[leaf.group]
            handles = [o for o in parts if o.role == "door_handle"]
            assert len(handles) == 3 and all(1.0 <= o.location_m[2] <= 1.05 for o in handles)
            frames = [o for o in parts if o.role == "architrave"]
            assert len(frames) == 3 and all(o.size_m[1] > t for o in frames)  # proud of the leaf
            # nothing placed before the doors stands in front of one (what Footprints saw)
            R = np.array(rotation_matrix_deg(leaf.rotation_deg))
            span = max(o.size_m[0] for o in frames)
            for o in spec.objects:
                if o.group in (leaf.group, "room", "exterior") or o.role in _WALL_THINGS:
                    continue
                local = R.T @ (np.array(o.location_m) - np.array(leaf.location_m))
                inside = abs(local[0]) < span / 2 and -0.3 < local[1] < -t / 2 and o.location_m[2] < h
                assert not inside, (spec.index, leaf.name, o.name)
            axis, a, plane = _along(leaf)
            for pane in panes:
                p_axis, p_a, p_plane = _along(pane)
                if p_axis == axis and abs(p_plane - plane) < 0.5:
                    assert abs(p_a - a) >= (w + pane.size_m[0]) / 2, (spec.index, leaf.name, pane.name)
    assert doors >= 10


def test_switches_sockets_and_radiators_sit_where_installers_put_them():
    seen = collections.Counter()
    for spec in _specs("indoor_room", 20) + _specs("office", 10) + _specs("kitchen", 10):
        walls = [o for o in spec.objects if o.role == "wall"]
        panes = [o for o in spec.objects if o.role == "window"]
        for o in spec.objects:
            if o.role in ("switch", "socket"):
                seen[o.role] += 1
                lo, hi = (1.0, 1.1) if o.role == "switch" else (0.25, 0.35)
                assert lo <= o.location_m[2] <= hi, (spec.index, o.name)
                assert _wall_gap(o, walls) == pytest.approx(0.006, abs=1e-6)  # a plate on the wall
        for group, parts in _groups(spec).items():
            if not group.startswith("radiator"):
                continue
            seen["radiator"] += 1
            axis, a, plane = _along(parts[0])
            above = [p for p in panes if _along(p)[0] == axis and abs(_along(p)[1] - a) < 1e-6]
            assert above, (spec.index, group)  # under a window
            sill = min(p.location_m[2] - p.size_m[2] / 2 for p in above)
            assert max(p.location_m[2] + p.size_m[2] / 2 for p in parts) < sill
            assert min(p.location_m[2] - p.size_m[2] / 2 for p in parts) >= 0.09  # off the floor
    assert seen["switch"] >= 10 and seen["socket"] >= 10 and seen["radiator"] >= 5, seen


def _aabb(o) -> tuple[np.ndarray, np.ndarray]:
    """World axis-aligned bounds of an object's rotated box, computed here from its corners."""
    R = np.array(rotation_matrix_deg(o.rotation_deg))
    corners = (
        np.array([[sx, sy, sz] for sx in (-1, 1) for sy in (-1, 1) for sz in (-1, 1)])
        * np.array(o.size_m)
        / 2
    )
    world = corners @ R.T + np.array(o.location_m)
    return world.min(axis=0), world.max(axis=0)


def _meets(a, b, tol=1e-6) -> bool:
    return bool(np.all(a[0] < b[1] - tol) and np.all(b[0] < a[1] - tol))


def test_wall_shelves_hang_on_a_wall_with_their_objects_on_the_board():
    from scenes.layouts.indoor import WALL_SHELF_DEPTH_M, WALL_SHELF_HEIGHT_M, WALL_SHELF_LENGTH_M

    shelves = items = 0
    for spec in _specs("indoor_room", 20) + _specs("office", 15) + _specs("kitchen", 15):
        walls = [o for o in spec.objects if o.role == "wall"]
        for group, parts in _groups(spec).items():
            if not group.startswith("wall_shelf"):
                continue
            (board,) = [o for o in parts if o.role == "wall_shelf"]
            shelves += 1
            w, d, t = board.size_m
            top = board.location_m[2] + t / 2
            assert WALL_SHELF_LENGTH_M[0] <= w <= WALL_SHELF_LENGTH_M[1]
            assert WALL_SHELF_DEPTH_M[0] <= d <= WALL_SHELF_DEPTH_M[1]
            assert WALL_SHELF_HEIGHT_M[0] <= top <= WALL_SHELF_HEIGHT_M[1] + 1e-9
            assert _wall_gap(board, walls) == pytest.approx(d / 2, abs=1e-6)  # its back on the wall
            for o in parts:
                if o.role != "shelf_item":
                    continue
                items += 1
                lo, hi = _aabb(o)
                local = [_local_point(p, board) for p in (lo, hi)]
                assert lo[2] >= top - 1e-6, (spec.index, o.name)  # standing on the board, not in it
                # within the board's length and depth (1 cm slack for the rotated box's bounds)
                for p in local:
                    assert abs(p[0]) <= w / 2 + 0.01 and abs(p[1]) <= d / 2 + 0.01, (spec.index, o.name, p)
    assert shelves >= 8 and items >= 3 * shelves, (shelves, items)


def _local_point(p, parent):
    R = np.array(rotation_matrix_deg(parent.rotation_deg))
    return R.T @ (np.asarray(p) - np.array(parent.location_m))


def test_pictures_and_wall_shelves_keep_clear_of_everything_else():
    """Against the outside of the layout code: no picture or wall shelf (board, brackets, objects)
    overlaps any object of another composition (kitchen wall units, bookcases, plants, doors,
    switches), by bounding boxes computed here from each object's corners."""
    checked = 0
    for spec in _specs("indoor_room", 20) + _specs("office", 15) + _specs("kitchen", 15):
        others = [(o, _aabb(o)) for o in spec.objects if o.group not in ("room", "exterior")]
        for o, box in others:
            if not (o.group.startswith("picture") or o.group.startswith("wall_shelf")):
                continue
            checked += 1
            hits = [p.name for p, pbox in others if p.group != o.group and _meets(box, pbox)]
            assert not hits, (spec.index, o.name, hits)
    assert checked >= 30


def test_potted_plants_are_bushes_or_trees_within_their_footprint():
    """Foliage rises from the pot (a bush) or crowns a trunk (a tree), never floats on a thin stick
    above a bare pot; its blobs stay within the 1.6 pot radii the plant claimed on the floor."""
    kinds = collections.Counter()
    for spec in _specs("indoor_room", 30) + _specs("office", 15):
        for g, parts in _groups(spec).items():
            if not g.startswith("plant_"):
                continue
            (pot,) = [o for o in parts if o.role == "pot"]
            r, rim = pot.size_m[0] / 2, pot.location_m[2] + pot.size_m[2] / 2
            leaves = [o for o in parts if o.role == "foliage"]
            stems = [o for o in parts if o.role == "stem"]
            lowest = min(o.location_m[2] - o.size_m[2] / 2 for o in leaves)
            if stems:
                kinds["tree"] += 1
                (trunk,) = stems
                assert trunk.location_m[2] - trunk.size_m[2] / 2 == pytest.approx(rim)
                assert 0.3 <= trunk.size_m[2] <= 1.2 and trunk.size_m[0] >= 0.02
                top = trunk.location_m[2] + trunk.size_m[2] / 2
                assert lowest < top, (spec.index, g)  # the crown sits on the trunk, not above it
                assert trunk.material_id not in {o.material_id for o in leaves}  # bark, not leaves
            else:
                kinds["bush"] += 1
                assert lowest <= rim, (spec.index, g)  # foliage from the rim, not a lollipop
                zs = sorted((o.location_m[2], o.size_m[2] / 2) for o in leaves)
                for (z0, h0), (z1, h1) in zip(zs, zs[1:]):
                    assert z1 - h1 < z0 + h0, (spec.index, g)  # no blob floats above the one below
            for o in leaves:
                off = np.hypot(o.location_m[0] - pot.location_m[0], o.location_m[1] - pot.location_m[1])
                assert off + max(o.size_m[:2]) / 2 <= 1.6 * r + 1e-9, (spec.index, o.name)
    assert kinds["bush"] >= 5 and kinds["tree"] >= 2, kinds
