"""Repeated parts share one mesh (issue 30): a facade's alike window parts (same shape, size,
texture placement and material) are built once and instanced, and the frame is the one the
unshared parts give (tiny renders and bpy in subprocesses)."""

from __future__ import annotations

import numpy as np
import pytest
from studio_runs import hand_made_spec, render_spec, run_python

from frameio import list_frames, load_frame
from scenes.sample import look_rotation
from scenes.spec import (
    MaterialSpec,
    ObjectSpec,
    SceneSpec,
    WorldSpec,
    spec_to_json,
)

pytestmark = pytest.mark.blender

W, H = 64, 48
ROWS, COLS = 3, 4


def _facade(shared_uv: bool) -> SceneSpec:
    """A wall at y = 4 m with a 3 x 4 grid of alike window panes and frames (plain materials, so
    the texture placement changes nothing on screen); ``shared_uv`` gives every pane and every
    frame the same ``uv_offset_m`` (as the street's facades do), else each its own."""
    M = np.eye(4)
    M[:3, :3], M[:3, 3] = look_rotation(90.0, 0.0, 0.0), (0.3, -1.0, 1.6)  # looking along +y
    mats = (
        MaterialSpec(1, "m001_wall", "test", (0.6, 0.5, 0.4), 0.5, 0.9, 0.0, 0.0, 1.5),
        MaterialSpec(2, "m002_pane", "test", (0.05, 0.06, 0.08), 0.1, 0.1, 0.0, 0.0, 1.5),
        MaterialSpec(3, "m003_frame", "test", (0.9, 0.9, 0.9), 0.7, 0.5, 0.0, 0.0, 1.5),
    )
    objs = [
        ObjectSpec(
            1, "o0001_wall", "box", (0.0, 4.1, 1.6), (0.0, 0.0, 0.0), (8.0, 0.2, 5.0), 1, "b", "facade"
        )
    ]
    for k in range(ROWS * COLS):
        row, col = divmod(k, COLS)
        x, z = -1.5 + col * 1.0, 0.6 + row * 1.2
        uv = (0.0, 0.0) if shared_uv else (float(k), 0.5 * k)
        for role, y, size, mat in (
            ("window", 3.99, (0.6, 0.02, 0.8), 2),
            ("window_frame", 3.97, (0.06, 0.06, 0.86), 3),
        ):
            dx = 0.0 if role == "window" else 0.33
            iid = len(objs) + 1
            objs.append(
                ObjectSpec(
                    iid,
                    f"o{iid:04d}_{role}",
                    "box",
                    (x + dx, y, z),
                    (0.0, 0.0, 0.0),
                    size,
                    mat,
                    "b",
                    role,
                    uv_offset_m=uv,
                )
            )
    world = WorldSpec((0.5, 0.6, 0.8), 0.5, 0.0)
    return hand_made_spec("test_facade", M, (W, H), 70.0, mats, objs, world, (40.0, 0.0, 30.0))


_COUNT_MESHES = """
import sys, bpy
from scenes.spec import spec_from_json
from studio.build import build_scene, reset_scene
spec = spec_from_json(open(sys.argv[1]).read())
reset_scene(bpy.context.scene)
objects = build_scene(bpy.context.scene, spec)
print(len(objects), len({o.data.name for o in objects.values()}))
"""


@pytest.mark.parametrize("shared_uv, meshes", [(True, 3), (False, 1 + 2 * ROWS * COLS)])
def test_alike_parts_share_one_mesh(tmp_path, shared_uv, meshes):
    path = tmp_path / "facade.json"
    path.write_text(spec_to_json(_facade(shared_uv)))
    proc = run_python(_COUNT_MESHES, str(path))
    assert proc.returncode == 0, proc.stderr[-2000:]
    n_objects, n_meshes = map(int, proc.stdout.split()[-2:])
    assert (n_objects, n_meshes) == (1 + 2 * ROWS * COLS, meshes)


def test_shared_meshes_render_the_frame_of_unshared_ones(tmp_path):
    frames = {}
    for shared_uv in (True, False):
        proc = render_spec(_facade(shared_uv), tmp_path / f"facade_{shared_uv}")
        assert proc.returncode == 0, proc.stderr[-2000:]
        (folder,) = list_frames(tmp_path / f"facade_{shared_uv}" / "ds")
        frames[shared_uv] = load_frame(folder, fields=("rgb", "instance", "ray_distance"))
    a, b = frames[True], frames[False]
    assert len(np.unique(a.instance)) >= 1 + ROWS * COLS  # the camera sees the wall and the panes
    assert np.array_equal(a.instance, b.instance)
    # Cycles intersects an instanced mesh in its object space: the same surfaces to float precision
    np.testing.assert_allclose(a.ray_distance, b.ray_distance, rtol=1e-5, atol=1e-6)
    diff = np.abs(a.rgb.astype(int) - b.rgb.astype(int))
    assert diff.max() <= 1, diff.max()  # at most one code value (the same samples, the same shading)


_EXPORT_ARRAYS = """
import sys, bpy
import numpy as np
from scenes.spec import spec_from_json
from studio.build import build_scene, reset_scene
from studio.mitsuba.export import mesh_arrays
spec = spec_from_json(open(sys.argv[1]).read())
reset_scene(bpy.context.scene)
objects = build_scene(bpy.context.scene, spec)
depsgraph = bpy.context.evaluated_depsgraph_get()
cache = {}
for o in spec.objects:
    for normals in (False, True):
        shared = mesh_arrays(objects[o.name], depsgraph, 0.5, normals, cache)
        alone = mesh_arrays(objects[o.name], depsgraph, 0.5, normals)
        for a, b in zip(shared, alone):
            assert (a is None and b is None) or np.array_equal(a, b), o.name
print(len(spec.objects), len(cache))
"""


def test_the_export_evaluates_a_shared_mesh_once_and_writes_each_part_as_before(tmp_path):
    """The Mitsuba export computes the object-space arrays of a mesh that alike parts share once
    (``mesh_arrays(..., cache)``) and gives every part the arrays it had without the cache."""
    path = tmp_path / "facade.json"
    path.write_text(spec_to_json(_facade(True)))
    proc = run_python(_EXPORT_ARRAYS, str(path))
    assert proc.returncode == 0, proc.stderr[-2000:]
    n_objects, n_cached = map(int, proc.stdout.split()[-2:])
    assert (n_objects, n_cached) == (1 + 2 * ROWS * COLS, 3 * 2)  # 3 meshes, with and without normals
