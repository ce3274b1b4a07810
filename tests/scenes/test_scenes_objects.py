"""scenes/objects.py: believable clutter objects in real products' proportions, resting on their
surface, inside the room the caller has for them; recipes may name them among clutter shapes."""

from __future__ import annotations

import math

import numpy as np
import pytest

from scenes import objects

pytestmark = pytest.mark.core


def _bottom_top(p: objects.Part) -> tuple[float, float]:
    """z extent of a part (rotated parts: a conservative half-extent)."""
    rx, ry, _ = p.rotation_deg
    if (rx, ry) == (0.0, 0.0):
        half = p.size_m[2] / 2
    elif abs(rx) == 90.0 and p.shape == "torus":  # a standing ring: its diameter is vertical
        half = p.size_m[0] / 2
    else:  # a cylinder lying along x: its diameter is vertical
        half = p.size_m[0] / 2
    return p.centre_m[2] - half, p.centre_m[2] + half


@pytest.mark.parametrize("kind", objects.OBJECTS)
def test_every_object_rests_on_its_surface_and_fits_its_room(kind):
    rng = np.random.default_rng(7)
    for cap, max_height in ((1.0, math.inf), (0.12, 0.1), (0.05, 0.2)):
        for _ in range(20):
            parts = objects.parts(kind, rng, cap, max_height)
            assert parts and all(p.shape in ("box", "cylinder", "sphere", "cone", "torus") for p in parts)
            bottoms = [_bottom_top(p)[0] for p in parts]
            assert min(bottoms) == pytest.approx(0.0, abs=1e-9), "it stands on the surface"
            assert all(b >= -1e-9 for b in bottoms), "no part sinks into the surface"
            assert objects.footprint_m(parts) <= cap * (1 + 1e-9)
            assert (
                max(_bottom_top(p)[1] for p in parts)
                <= objects.height_m(parts) * (1 + 1e-9)
                <= max_height + 1e-9
            )
            assert all(s > 0 for p in parts for s in p.size_m)


def _height(parts) -> float:
    return max(_bottom_top(p)[1] for p in parts)


def test_sizes_come_from_catalogue_ranges_when_there_is_room():
    rng = np.random.default_rng(0)
    mugs = [objects.parts("mug", rng, 1.0) for _ in range(50)]
    assert all(0.085 <= _height(m) <= 0.105 for m in mugs)  # 0.25-0.35 l mugs: 8.5-10.5 cm tall
    assert all(0.075 <= m[0].size_m[0] <= 0.09 for m in mugs)
    cans = [objects.parts("can", rng, 1.0) for _ in range(50)]
    assert all(0.053 <= c[0].size_m[0] <= 0.066 for c in cans)  # ISO drinks cans 53-66 mm
    bottles = [objects.parts("bottle", rng, 1.0) for _ in range(50)]
    assert all(0.2 - 1e-9 <= _height(b) <= 0.32 + 1e-9 for b in bottles)
    for b in bottles:  # the neck is narrower than the body, the cap a little wider than the neck
        body, _, neck, cap = b
        assert neck.size_m[0] < 0.4 * body.size_m[0] and neck.size_m[0] < cap.size_m[0] < body.size_m[0]
    sheets = [p for _ in range(20) for p in objects.parts("papers", rng, 1.0)]
    assert {tuple(round(s, 3) for s in p.size_m[:2]) for p in sheets} <= {(0.21, 0.297), (0.216, 0.279)}


def test_a_mug_has_its_handle_on_the_side():
    body, handle = objects.parts("mug", np.random.default_rng(3), 1.0)
    assert handle.shape == "torus" and handle.rotation_deg == (90.0, 0.0, 0.0)
    r_body = body.size_m[0] / 2
    assert r_body < handle.centre_m[0] + handle.size_m[0] / 2 < r_body + handle.size_m[0]  # it sticks out
    assert (
        body.centre_m[2] - body.size_m[2] / 2 < handle.centre_m[2] - handle.size_m[0] / 2
    )  # within its height


def test_books_stack_without_sinking_into_each_other():
    rng = np.random.default_rng(11)
    for _ in range(20):
        parts = objects.parts("book", rng, 1.0)
        assert len(parts) % 4 == 0  # boards, spine, pages per book
        books = [parts[i : i + 4] for i in range(0, len(parts), 4)]
        for lower, upper in zip(books, books[1:]):
            top_of_lower = lower[1].centre_m[2] + lower[1].size_m[2] / 2
            bottom_of_upper = upper[0].centre_m[2] - upper[0].size_m[2] / 2
            assert bottom_of_upper == pytest.approx(top_of_lower, abs=1e-12)


def test_unknown_objects_are_refused_with_the_valid_names():
    with pytest.raises(ValueError, match="mugg.*mug, bottle"):
        objects.parts("mugg", np.random.default_rng(0), 1.0)


def test_recipes_name_objects_among_clutter_shapes(tmp_path):
    from scenes.recipe import load_recipe
    from scenes.sample import sample
    from scenes.schema import RecipeError

    text = open("scenes/tabletop.toml", encoding="utf-8").read()
    only_mugs = tmp_path / "mugs.toml"
    line = next(line for line in text.splitlines() if line.startswith("object_shapes"))
    only_mugs.write_text(text.replace(line, 'object_shapes = "mug"'), encoding="utf-8")
    spec = sample(load_recipe(str(only_mugs)), 0, 0)
    parts = [o for o in spec.objects if o.role == "object"]
    assert parts and {o.shape for o in parts} == {"cylinder", "torus"}  # bodies and handles
    for group in {o.group for o in parts}:  # each mug: one body and one handle of one material
        mug = [o for o in parts if o.group == group]
        assert (
            sorted(o.shape for o in mug) == ["cylinder", "torus"] and len({o.material_id for o in mug}) == 1
        )
        body, handle = sorted(mug, key=lambda o: o.shape)
        assert math.dist(body.location_m[:2], handle.location_m[:2]) < 0.1
    bad = tmp_path / "bad.toml"
    bad.write_text(text.replace(line, 'object_shapes = "mugg"'), encoding="utf-8")
    with pytest.raises(RecipeError, match=r"object_shapes.*mugg.*mug"):
        load_recipe(str(bad))


def test_clutter_on_a_worktop_does_not_stand_inside_other_clutter():
    from scenes.recipe import load_recipe
    from scenes.sample import sample

    recipe = load_recipe("scenes/kitchen.toml")
    checked = 0
    for index in range(6):
        spec = sample(recipe, 0, index)
        groups: dict[str, list] = {}
        for o in spec.objects:
            if o.role == "clutter":
                groups.setdefault(o.group, []).append(o)
        things = []
        for parts in groups.values():
            base = min(o.location_m[2] - o.size_m[2] / 2 for o in parts)
            if base < 0.5:  # on the floor: placed by the floor's own footprints
                continue
            c = np.array(parts[0].location_m[:2])
            r = max(np.linalg.norm(np.array(o.location_m[:2]) - c) + max(o.size_m[:2]) / 2 for o in parts)
            things.append((c, r, base))
        for i, (ci, ri, zi) in enumerate(things):
            for cj, rj, zj in things[i + 1 :]:
                if abs(zi - zj) < 0.05:
                    checked += 1
                    assert np.linalg.norm(ci - cj) >= ri + rj - 0.08, (index, ci, cj, ri, rj)
    assert checked > 50, "too few pairs on worktops for the check to say anything"
