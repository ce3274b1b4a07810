"""Recipe options of the camera side: lens distortion in [camera], the [photo] table (core layer)."""

import dataclasses
from pathlib import Path

import pytest

from scenes.recipe import load_recipe
from scenes.sample import sample
from scenes.schema import RecipeError
from scenes.spec import spec_from_json, spec_to_json, validate_spec

pytestmark = pytest.mark.core

SHIPPED = Path(__file__).resolve().parents[2] / "scenes" / "tabletop.toml"
SHIPPED_TEXT, _, SHIPPED_PHOTO = SHIPPED.read_text().partition("\n[photo]\n")
"""The shipped recipe without its [photo] table (its last one) and that table's body."""
LENS = "k1 = {uniform = [-0.15, -0.05]}\nk2 = 0.01\np1 = {uniform = [-0.002, 0.002]}\n"
PHOTO = (
    "\n[photo]\nauto_exposure = true\nexposure_compensation_ev = {uniform = [-0.5, 0.5]}\n"
    "noise_shot = {uniform = [0.005, 0.02]}\nnoise_read = 0.002\n"
    "white_balance_kelvin = {uniform = [5000.0, 8000.0]}\njpeg = true\njpeg_quality = {int = [60, 95]}\n"
)


def _recipe(tmp_path, camera_lines: str = "", photo: str = "", name: str = "r.toml") -> Path:
    text = SHIPPED_TEXT.replace("[camera]\n", "[camera]\n" + camera_lines, 1) + photo
    path = tmp_path / name
    path.write_text(text)
    return path


def test_the_shipped_recipes_develop_their_frames_like_a_camera():
    # issue 26: metering, noise, white balance and JPEG on by default, drawn per frame
    for path in sorted(SHIPPED.parent.glob("*.toml")):
        photos = [sample(path, 0, i).photo for i in range(4)]
        for p in photos:
            assert p.active and p.auto_exposure and p.noise_shot > 0 and p.noise_read > 0, path.name
            assert 75 <= p.jpeg_quality <= 95 and 5500 <= p.white_balance_kelvin <= 7800, path.name
            assert 0.09 <= p.exposure_target <= 0.18, path.name
            assert 0 <= p.vignetting <= 0.5 and 0 <= p.defocus_sigma_frac <= 0.0012, path.name
            assert 0.0002 <= p.motion_blur_frac <= 0.005, path.name
            assert 0.5 <= p.sharpen_amount <= 1.5 and 0.8 <= p.sharpen_sigma_px <= 1.5, path.name
        assert len({p.noise_seed for p in photos}) == 4 and len({p.jpeg_quality for p in photos}) > 1


def test_defaults_are_off_and_leave_the_scene_unchanged(tmp_path):
    plain = sample(_recipe(tmp_path, name="plain.toml"), 3, 2)
    assert plain.camera.distortion == (0.0,) * 5 and not plain.photo.active
    on = sample(_recipe(tmp_path, LENS, PHOTO), 3, 2)
    # lens and photo draw from their own stream: same objects, materials and camera pose
    assert on.objects == plain.objects and on.materials == plain.materials
    assert on.camera.world_from_camera == plain.camera.world_from_camera
    assert -0.15 <= on.camera.distortion[0] <= -0.05 and on.camera.distortion[1] == 0.01
    p = on.photo
    assert p.active and p.auto_exposure and 60 <= p.jpeg_quality <= 95 and 0.005 <= p.noise_shot <= 0.02
    assert 5000 <= p.white_balance_kelvin <= 8000 and p.noise_seed > 0


def test_same_seed_same_spec_json_with_lens_and_photo_on(tmp_path):
    path = _recipe(tmp_path, LENS, PHOTO)
    a, b = spec_to_json(sample(path, 5, 7)), spec_to_json(sample(path, 5, 7))
    assert a == b
    assert spec_from_json(a) == sample(path, 5, 7)
    assert sample(path, 5, 8).photo.noise_seed != sample(path, 5, 7).photo.noise_seed


@pytest.mark.parametrize(
    "camera_lines, photo, key, words",
    [
        ("", "\n[photo]\nnoise_shot = -0.01\n", "photo.noise_shot", "out of range"),
        (
            "",
            "\n[photo]\nnoise_read = {uniform = [-0.1, 0.1]}\n",
            r"photo.noise_read.uniform\[0\]",
            "out of range",
        ),
        ("", "\n[photo]\njpeg = true\njpeg_quality = 0\n", "photo.jpeg_quality", "out of range"),
        ("", "\n[photo]\njpeg_quality = 101\n", "photo.jpeg_quality", "out of range"),
        ("", "\n[photo]\njpeg_quality = 80.5\n", "photo.jpeg_quality", "expected an integer"),
        ("", '\n[photo]\nexposure_metering = "spot"\n', "photo.exposure_metering", "must be one of"),
        ("", "\n[photo]\nwhite_balance_kelvin = 1000.0\n", "photo.white_balance_kelvin", "out of range"),
        ("", "\n[photo]\nauto_exposure = 1\n", "photo.auto_exposure", "expected true/false"),
        ("k1 = -0.5\n", "", "camera.k1", "fold"),  # r_d(r) turns back inside a 75 deg FoV
        ("k1 = {uniform = [-0.3, 0.0]}\nk2 = -0.2\n", "", "camera.k1", "fold"),  # one corner of the box folds
        ("p1 = 0.2\n", "", "camera.p1", "out of range"),
    ],
)
def test_bad_values_are_refused_naming_the_key(tmp_path, camera_lines, photo, key, words):
    path = _recipe(tmp_path, camera_lines, photo)
    with pytest.raises(RecipeError, match=rf"r\.toml: {key}.*{words}"):
        load_recipe(path)


def test_mild_barrel_is_accepted_and_a_folding_spec_is_refused(tmp_path):
    recipe = load_recipe(_recipe(tmp_path, "k1 = -0.2\nk2 = 0.03\n"))
    spec = sample(recipe, 0, 0)
    validate_spec(spec)
    bad = dataclasses.replace(
        spec, camera=dataclasses.replace(spec.camera, distortion=(-0.9, 0.0, 0.0, 0.0, 0.0))
    )
    with pytest.raises(ValueError, match="spec.camera.distortion.*fold"):
        validate_spec(bad)
    with pytest.raises(ValueError, match="spec.photo.jpeg_quality"):
        validate_spec(dataclasses.replace(spec, photo=dataclasses.replace(spec.photo, jpeg_quality=120)))


def test_old_spec_json_without_lens_or_photo_still_reads(tmp_path):
    spec = sample(_recipe(tmp_path), 0, 1)
    text = spec_to_json(spec)
    import json

    data = json.loads(text)
    del data["photo"]
    del data["camera"]["distortion"]
    assert spec_from_json(json.dumps(data)) == spec


OPTICS = (
    "vignetting = {uniform = [0.1, 0.5]}\ndefocus_sigma_frac = {uniform = [0.0002, 0.0012]}\n"
    "motion_blur_frac = {loguniform = [0.0002, 0.005]}\nmotion_blur_angle_deg = {uniform = [0.0, 180.0]}\n"
)


def test_the_optics_are_drawn_last_so_recipes_without_them_keep_their_frames(tmp_path):
    before = sample(_recipe(tmp_path, LENS, PHOTO, name="a.toml"), 4, 3)
    after = sample(_recipe(tmp_path, LENS, PHOTO + OPTICS, name="b.toml"), 4, 3)
    p = after.photo
    assert 0.1 <= p.vignetting <= 0.5 and 0.0002 <= p.defocus_sigma_frac <= 0.0012
    assert 0.0002 <= p.motion_blur_frac <= 0.005 and 0.0 <= p.motion_blur_angle_deg <= 180.0
    # every earlier draw, the noise seed included, is the one the recipe without them made
    keep = dict(vignetting=0.0, defocus_sigma_frac=0.0, motion_blur_frac=0.0, motion_blur_angle_deg=0.0)
    assert dataclasses.replace(p, **keep) == before.photo
    assert after.camera == before.camera and after.objects == before.objects
    assert spec_from_json(spec_to_json(after)) == after
    with pytest.raises(RecipeError, match=r"b2\.toml: photo\.vignetting.*out of range"):
        load_recipe(_recipe(tmp_path, "", "\n[photo]\nvignetting = 1.5\n", name="b2.toml"))
    with pytest.raises(ValueError, match="spec.photo.motion_blur_frac"):
        validate_spec(dataclasses.replace(after, photo=dataclasses.replace(p, motion_blur_frac=-1.0)))


def test_sharpening_is_drawn_after_the_optics_so_recipes_without_it_keep_their_frames(tmp_path):
    before = sample(_recipe(tmp_path, LENS, PHOTO + OPTICS, name="a.toml"), 4, 3)
    sharp = "sharpen_amount = {uniform = [0.5, 1.5]}\nsharpen_sigma_px = {uniform = [0.8, 1.5]}\n"
    after = sample(_recipe(tmp_path, LENS, PHOTO + OPTICS + sharp, name="b.toml"), 4, 3)
    p = after.photo
    assert 0.5 <= p.sharpen_amount <= 1.5 and 0.8 <= p.sharpen_sigma_px <= 1.5
    assert dataclasses.replace(p, sharpen_amount=0.0, sharpen_sigma_px=1.0) == before.photo
    assert after.camera == before.camera and after.objects == before.objects
    assert spec_from_json(spec_to_json(after)) == after
    for line, key in (
        ("sharpen_amount = 4.5", "sharpen_amount"),
        ("sharpen_sigma_px = 0.1", "sharpen_sigma_px"),
    ):
        with pytest.raises(RecipeError, match=rf"c\.toml: photo\.{key}.*out of range"):
            load_recipe(_recipe(tmp_path, "", f"\n[photo]\n{line}\n", name="c.toml"))
    with pytest.raises(ValueError, match="spec.photo.sharpen_amount"):
        validate_spec(dataclasses.replace(after, photo=dataclasses.replace(p, sharpen_amount=-0.5)))
