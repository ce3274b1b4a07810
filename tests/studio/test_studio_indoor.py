"""Indoor detail in the studio (tiny renders in subprocesses): the office and kitchen recipes
render in Cycles and in the Mitsuba renderer from the exported scene, and a box's bevel is in
the built mesh that both renderers use (the exported PLY is Blender's evaluated mesh)."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from studio_runs import dataset_args, hand_made_spec, render_spec, run_render

from frameio import list_frames, load_frame, read_json
from scenes.sample import look_rotation
from scenes.spec import (
    MaterialSpec,
    ObjectSpec,
    SceneSpec,
    WorldSpec,
    rotation_matrix_deg,
)

pytestmark = pytest.mark.blender

W, H, SPP = 64, 48, 4


def _tiny(out: Path, recipe: str, renderer: str) -> Path:
    args = dataset_args(out, recipe, 1, 2, W, H, SPP)
    if renderer == "mitsuba":
        args = [a for a in args if a != "--no-denoise"] + ["--renderer", "mitsuba", "--mitsuba-spp", str(SPP)]
    proc = run_render(args)
    assert proc.returncode == 0, f"{renderer} render of {recipe} failed:\n{proc.stdout}\n{proc.stderr}"
    (folder,) = list_frames(out)
    return folder


@pytest.mark.slow
@pytest.mark.parametrize("recipe", ["office", "kitchen"])
@pytest.mark.parametrize("renderer", ["cycles", "mitsuba"])
def test_new_recipes_render_in_both_renderers(tmp_path, recipe, renderer):
    folder = _tiny(tmp_path / renderer, recipe, renderer)
    f = load_frame(folder, fields=("rgb", "z_depth", "mask", "instance"))
    assert f.rgb.std() > 1.0, "flat image"
    assert f.mask.mean() > 0.9, "an indoor view is mostly surfaces"
    assert np.all(f.z_depth[f.mask] > 0) and np.all(f.z_depth[f.mask] <= f.camera["clip_end_m"])
    assert len(np.unique(f.instance[f.mask])) >= 3
    spec = read_json(folder / "spec.json")
    assert spec["recipe"] == recipe
    names = {o["name"] for o in spec["objects"]}
    meshes = {p.stem for p in (folder / "scene" / "meshes").glob("*.ply")}
    assert meshes == names, "every object is exported for Mitsuba"


def _ply(path: Path) -> np.ndarray:
    """Vertex positions (N, 3) of a binary PLY written by studio.mitsuba.export.write_ply."""
    data = path.read_bytes()
    end = data.index(b"end_header\n") + len(b"end_header\n")
    header = data[:end].decode("ascii").splitlines()
    n = int(next(line.split()[2] for line in header if line.startswith("element vertex")))
    props = [line.split()[2] for line in header if line.startswith("property float")]
    return np.frombuffer(data, dtype="<f4", count=n * len(props), offset=end).reshape(n, len(props))[:, :3]


BOX = (0.6, 0.4, 0.3)
BEVEL_M = 0.03


def _bevel_spec() -> SceneSpec:
    M = np.eye(4)
    M[:3, :3], M[:3, 3] = look_rotation(90.0, -20.0, 0.0), (0.0, -1.5, 0.9)
    mat = (MaterialSpec(1, "m001_grey", "test", (0.6, 0.6, 0.6), 0.6, 0.7, 0.0, 0.0, 1.5),)
    objs = tuple(
        ObjectSpec(
            i,
            f"o000{i}_box",
            "box",
            (x, 0.0, BOX[2] / 2),
            (0.0, 0.0, 30.0),
            BOX,
            1,
            f"b{i}",
            "cabinet",
            bevel_m=bevel,
        )
        for i, x, bevel in ((1, -0.45, 0.0), (2, 0.45, BEVEL_M))
    )
    return hand_made_spec(
        "test_bevel", M, (W, H), 60.0, mat, objs, WorldSpec((0.5, 0.5, 0.5), 1.0, 0.0), (20.0, 0.0, 30.0)
    )


def test_bevel_is_in_the_exported_mesh(tmp_path):
    proc = render_spec(_bevel_spec(), tmp_path, samples=2)
    assert proc.returncode == 0, proc.stderr
    (folder,) = list_frames(tmp_path / "ds")
    sharp = _ply(folder / "scene" / "meshes" / "o0001_box.ply").astype(np.float64)
    round_ = _ply(folder / "scene" / "meshes" / "o0002_box.ply").astype(np.float64)
    assert len(np.unique(sharp.round(6), axis=0)) == 8
    assert len(np.unique(round_.round(6), axis=0)) > 50  # 3 bevel segments on 12 edges and 8 corners
    R = np.array(rotation_matrix_deg((0.0, 0.0, 30.0)))
    half = np.array(BOX) / 2
    for pts, centre_x in ((sharp, -0.45), (round_, 0.45)):
        local = (pts - (centre_x, 0.0, BOX[2] / 2)) @ R  # world -> box frame
        np.testing.assert_allclose(local.min(axis=0), -half, atol=1e-5)  # the bevel keeps the extents
        np.testing.assert_allclose(local.max(axis=0), half, atol=1e-5)
    # the corners are cut: no vertex of the bevelled box is near a corner of its bounding box
    local = (round_ - (0.45, 0.0, BOX[2] / 2)) @ R
    corner_gap = np.abs(np.abs(local) - half).sum(axis=1).min()
    assert corner_gap > BEVEL_M * 0.5, corner_gap
    # an edge is rounded: vertices on the +x/+z edge region lie inside the sharp edge by ~bevel (1 - 1/sqrt 2)
    edge = local[(local[:, 0] > half[0] - BEVEL_M) & (local[:, 2] > half[2] - BEVEL_M)]
    d = np.hypot(half[0] - BEVEL_M - edge[:, 0], half[2] - BEVEL_M - edge[:, 2])
    assert d.max() == pytest.approx(BEVEL_M, rel=0.05), "the bevel profile is an arc of radius bevel_m"


def _glass_spec() -> SceneSpec:
    """A grey floor under a sun straight overhead, a clear glass pane 0.5 m above the floor's
    y > 0.2 m and a camera 3 m up looking straight down (it sees y -1.7..1.7 m across its width)."""
    M = np.eye(4)
    M[:3, :3], M[:3, 3] = look_rotation(0.0, -90.0, 0.0), (0.0, 0.0, 3.0)
    mats = (
        MaterialSpec(1, "m001_floor", "test", (0.5, 0.5, 0.5), 0.5, 0.9, 0.0, 0.0, 1.5),
        MaterialSpec(2, "m002_glass", "test", (1.0, 1.0, 1.0), 0.06, 0.0, 0.0, 1.0, 1.5),
    )
    objs = (
        ObjectSpec(
            1, "o0001_floor", "box", (0.0, 0.0, -0.05), (0.0, 0.0, 0.0), (6.0, 6.0, 0.1), 1, "room", "floor"
        ),
        ObjectSpec(
            2, "o0002_window", "box", (0.0, 1.0, 0.5), (0.0, 0.0, 0.0), (3.0, 1.6, 0.006), 2, "w", "window"
        ),
    )
    return hand_made_spec(
        "test_glass", M, (W, H), 60.0, mats, objs, WorldSpec((0.5, 0.6, 0.8), 0.02, 0.0), (0.0, 0.0, 0.0)
    )


def test_sunlight_passes_through_window_glass(tmp_path):
    """Cycles renders with refractive caustics off, and then a glass BSDF blocks the light sampled
    through it: rooms got no sun or sky through their windows. Shadow rays now pass glass as a
    clear filter (92 %, two Fresnel faces' worth), so the floor under a pane is sunlit."""
    proc = render_spec(_glass_spec(), tmp_path)
    assert proc.returncode == 0, proc.stderr
    (folder,) = list_frames(tmp_path / "ds")
    grey = load_frame(folder).rgb.astype(np.float64).mean(axis=2)
    # the outer thirds of the image: one is the floor under the pane (which side is the camera's
    # business), the other open floor; both sunlit (the pane cast a shadow: 5 against 169)
    sides = sorted((grey[8:-8, 2 : W // 3].mean(), grey[8:-8, -W // 3 : -2].mean()))
    assert sides[1] > 120, sides  # sunlit
    assert sides[0] > 0.8 * sides[1], sides  # 0.93: what the glass passes twice
