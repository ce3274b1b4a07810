"""The measuring scripts of tools/: flatness figures and the before/after contact sheets, on
hand-made frame folders (numpy + OpenCV, no renderer)."""

from __future__ import annotations

import json
import sys

import numpy as np
import pytest
from studio_runs import ROOT

from frameio import read_rgb, write_rgb

sys.path.insert(0, str(ROOT / "tools"))

import contact_sheet_before_after as sheets  # noqa: E402
import measure_flatness  # noqa: E402


def _dataset(root, recipe, frames, value, h=48, w=64):
    for k in range(frames):
        folder = root / recipe / f"{k:06d}"
        folder.mkdir(parents=True)
        write_rgb(folder / "rgb.png", np.full((h, w, 3), value + k, np.uint8))


@pytest.mark.core
def test_overview_has_a_row_per_recipe_and_grey_panels_for_new_recipes(tmp_path):
    before, after = tmp_path / "before", tmp_path / "after"
    _dataset(before, "old", 3, 10)
    _dataset(after, "old", 3, 200)
    _dataset(after, "new", 3, 100)
    img = sheets.overview(before, after, ["old", "new"], count=2, width=32)
    panel_h = 24  # 48 x 64 at width 32
    assert img.shape == (2 * panel_h + sheets.GAP, 4 * 32 + 3 * sheets.GAP, 3)
    row_old, row_new = img[:panel_h], img[panel_h + sheets.GAP :]
    # below the label, each panel is its frame's flat colour (before frames, then after frames)
    for k, value in enumerate((10, 11, 200, 201)):
        x = k * (32 + sheets.GAP)
        assert np.all(row_old[20:, x + 2 : x + 30] == value), k
    for k, value in enumerate((128, 128, 100, 101)):  # "new recipe" panels are grey
        x = k * (32 + sheets.GAP)
        assert np.all(row_new[20:, x + 2 : x + 30] == value), k
    out = tmp_path / "sheet.png"
    assert (
        sheets.main(
            [
                "--overview",
                str(before),
                str(after),
                str(out),
                "--recipes",
                "old,new",
                "--frames",
                "2",
                "--width",
                "32",
            ]
        )
        == 0
    )
    assert read_rgb(out).shape == img.shape


@pytest.mark.core
def test_overview_names_a_recipe_without_frames(tmp_path):
    (tmp_path / "after" / "empty").mkdir(parents=True)
    with pytest.raises(SystemExit, match="empty"):
        sheets.overview(tmp_path / "before", tmp_path / "after", ["empty"])


@pytest.mark.core
def test_flat_blocks_count_the_uniform_blocks(tmp_path):
    rng = np.random.default_rng(0)
    img = np.full((64, 64, 3), 120, np.uint8)
    img[:, 32:] = rng.integers(0, 255, (64, 32, 3), dtype=np.uint8)  # right half: noise
    stats = measure_flatness.measure(img, None)
    assert stats["flat_blocks"] == pytest.approx(0.5)
    assert 0.0 < stats["canny_density"] < 1.0 and "depth_edge_share" not in stats
    depth = np.ones((64, 64))
    depth[:, 32:] = 2.0  # a depth step where the noise begins: some edges lie on it
    assert 0.0 < measure_flatness.measure(img, depth)["depth_edge_share"] < 1.0


@pytest.mark.core
def test_flatness_tool_measures_luminance_contrast_surfaces_and_nir_variation():
    img = np.zeros((40, 50, 3), np.uint8)
    img[:, 25:] = 255  # half black, half white: median between, contrast 0.5
    stats = measure_flatness.measure(img, None)
    assert stats["contrast"] == pytest.approx(0.5, abs=1e-3)
    assert 0.0 <= stats["luminance_median"] <= 1.0
    img[:] = 64
    assert measure_flatness.measure(img, None)["luminance_median"] == pytest.approx(64 / 255)
    instance = np.ones((40, 50), np.uint16)
    instance[:, 40:] = 2  # a wall covering 80 %: a one-surface frame
    nir = np.where(instance == 1, 0.5, 0.2).astype(np.float32)
    nir[::2, :40] = 0.6  # the wall's NIR varies: CV = 0.05 / 0.55; the small part is uniform
    s = measure_flatness.surfaces(instance, nir)
    assert s["largest_surface_share"] == pytest.approx(0.8) and s["one_surface"] == 1.0
    assert s["nir_cv"] == pytest.approx(np.median([0.05 / 0.55, 0.0]), rel=1e-6)
    by = dict(measure_flatness.surfaces(instance, nir, {1: "plaster", 2: "wood"})["_nir_by_pattern"])
    assert by == pytest.approx({"plaster": 0.05 / 0.55, "wood": 0.0})
    instance[:, 20:] = 3  # now 40 / 60 %: not a one-surface frame
    assert measure_flatness.surfaces(instance, None)["one_surface"] == 0.0


@pytest.mark.core
def test_instance_patterns_come_from_the_frames_spec(tmp_path):
    spec = {
        "materials": [{"material_id": 1, "pattern": "wood"}, {"material_id": 2, "pattern": "plaster"}],
        "objects": [{"instance_id": 5, "material_id": 2}, {"instance_id": 6, "material_id": 1}],
    }
    (tmp_path / "spec.json").write_text(json.dumps(spec))
    assert measure_flatness.instance_patterns(tmp_path / "spec.json") == {5: "plaster", 6: "wood"}
    assert measure_flatness.instance_patterns(tmp_path / "missing.json") == {}


@pytest.mark.core
def test_flat_blocks_are_counted_for_the_surface_at_their_centre(tmp_path):
    g = np.full((16, 32), 100, np.uint8)
    g[:, 16:] = np.tile([0, 255], (16, 8))  # right half striped: never flat
    instance = np.zeros((16, 32), np.uint16)
    instance[:, :8] = 1  # a wall: two flat blocks
    instance[:, 8:24] = 2  # a table: two flat blocks on the left, two striped on the right
    by = measure_flatness.flat_by_surface(g, instance, {1: "wall:plaster"})
    assert by == {"wall:plaster": [2, 2], "?": [4, 2], "background": [2, 0]}
    spec = {
        "materials": [{"material_id": 1, "pattern": "plaster"}],
        "objects": [
            {"instance_id": 1, "material_id": 1, "role": "wall"},
            {"instance_id": 2, "material_id": 9},
        ],
    }
    (tmp_path / "spec.json").write_text(json.dumps(spec))
    assert measure_flatness.instance_surfaces(tmp_path / "spec.json") == {1: "wall:plaster", 2: "?:?"}
    assert measure_flatness.instance_surfaces(tmp_path / "missing.json") == {}


@pytest.mark.core
def test_edges_are_split_into_outlines_and_the_texture_inside_each_surface():
    g = np.full((40, 60), 100, np.uint8)
    g[:, 30:] = 220  # a wall (left) meets a bright door (right) at x = 30: the door's outline
    g[:, 44:46] = 20  # a dark joint of two boards inside the door, 14 px from its outline
    instance = np.ones((40, 60), np.uint16)
    instance[:, 30:] = 2
    edges = measure_flatness.canny(g)
    out = measure_flatness.edges_by_surface(edges, instance, {1: "wall:plaster", 2: "door:wood"})
    outline = measure_flatness.instance_boundaries(instance)
    assert outline[:, 28:32].all() and not outline[:, :27].any() and not outline[:, 33:].any()
    joint = int(edges[:, 40:50].sum())
    assert joint > 0 and out["instance_edge_share"] == pytest.approx(1 - joint / edges.sum())
    wall, door = out["_edges_by_surface"]["wall:plaster"], out["_edges_by_surface"]["door:wood"]
    assert wall == [40 * 28, 0]  # no texture on the wall
    assert door == [40 * 27, joint]


@pytest.mark.core
def test_noise_estimate_recovers_the_noise_of_a_smooth_image():
    rng = np.random.default_rng(0)
    ramp = np.tile(np.linspace(60.0, 180.0, 320), (240, 1))  # a smooth gradient: no noise of its own
    assert measure_flatness.noise_sigma(ramp) == pytest.approx(0.0, abs=1e-9)
    for sigma in (1.0, 3.0):
        noisy = ramp + rng.normal(0.0, sigma, ramp.shape)
        assert measure_flatness.noise_sigma(noisy) == pytest.approx(sigma, rel=0.1)
    edges = ramp.copy()
    edges[:, ::16] += 80.0  # thin bright lines: texture, not noise, mostly outside the smooth half
    assert measure_flatness.noise_sigma(edges) < 0.5 * measure_flatness.noise_sigma(
        ramp + rng.normal(0, 3, ramp.shape)
    )


@pytest.mark.core
def test_real_images_are_a_folder_of_jpegs_or_single_files_with_their_depth_beside(tmp_path):
    import cv2

    img = np.full((16, 16, 3), 128, np.uint8)
    (tmp_path / "color").mkdir()
    (tmp_path / "depth").mkdir()
    cv2.imwrite(str(tmp_path / "color" / "00000.jpg"), img)
    cv2.imwrite(str(tmp_path / "depth" / "00000.png"), np.full((16, 16), 1000, np.uint16))
    cv2.imwrite(str(tmp_path / "NYU_color.ppm"), img)
    cv2.imwrite(str(tmp_path / "NYU_depth.pgm"), np.full((16, 16), 2000, np.uint16))
    cv2.imwrite(str(tmp_path / "TUM_color.png"), img)
    [(path, bgr, depth, _)] = list(measure_flatness.real_images(tmp_path / "color"))
    assert path.name == "00000.jpg" and bgr.shape == (16, 16, 3) and depth.max() == 1000
    [(_, _, depth, _)] = list(measure_flatness.real_images(tmp_path / "NYU_color.ppm"))
    assert depth.max() == 2000
    [(_, bgr, depth, _)] = list(measure_flatness.real_images(tmp_path / "TUM_color.png"))
    assert bgr is not None and depth is None
    (tmp_path / "notes.txt").write_text("x")
    with pytest.raises(SystemExit, match="notes.txt: not a colour image"):
        list(measure_flatness.real_images(tmp_path / "notes.txt"))
