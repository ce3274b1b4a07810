"""``sample(recipe, seed, index) -> SceneSpec``: deterministic scene sampling, plain numpy.

Per frame, ``SeedSequence(seed, spawn_key=(index,))`` spawns four streams: one for the layout and
materials, one for the camera, so that rejected camera poses never change the scene, and one for
the procedural textures (pattern family and parameters, texture offsets), so that texturing a
recipe's materials leaves its layout unchanged. A fourth stream draws the user assets of
``[assets]`` (environment map, model placement and the models' materials), so that adding a
library leaves the rest of the scene as it was. The entropy
and spawn key are stored in the spec (``frame_entropy``). No global RNG is used anywhere.

The layout's generator (``scenes/layouts/``, by ``[recipe] layout``) fills the scene; the camera
pose is then drawn with rejection (``scenes/camera_pose.py``).
"""

from __future__ import annotations

import dataclasses
from pathlib import Path

import numpy as np

from frameio.errors import ConfigError
from frameio.lens import fold_problem
from scenes.assets import file_record
from scenes.builder import Builder, SamplingError, r9
from scenes.camera_pose import look_rotation, sample_camera
from scenes.layouts import LAYOUTS
from scenes.recipe import load_recipe
from scenes.schema import Recipe
from scenes.spec import SPEC_VERSION, AssetSpec, CameraSpec, PhotoSpec, SceneSpec, WorldSpec

__all__ = ["SamplingError", "frame_seed_sequence", "look_rotation", "sample"]
"""The entry point, its seed sequence and the error it raises. ``look_rotation`` (defined in
``scenes.camera_pose``) is re-exported only because tests/studio imports it from here."""


def frame_seed_sequence(seed: int, index: int) -> np.random.SeedSequence:
    """The frame's seed sequence: ``SeedSequence(seed, spawn_key=(index,))``."""
    if seed < 0 or index < 0:
        raise ConfigError(f"seed and index must be >= 0, got seed={seed}, index={index}")
    return np.random.SeedSequence(seed, spawn_key=(index,))


def sample(recipe: Recipe | str | Path, seed: int, index: int) -> SceneSpec:
    """Sample frame ``index`` of a dataset with batch ``seed`` from ``recipe`` (a Recipe or a path)."""
    if not isinstance(recipe, Recipe):
        recipe = load_recipe(recipe)
    ss = frame_seed_sequence(seed, index)
    # Streams 4 and 5 (lens/photo, user assets): spawn(5) leaves the first three as spawn(3) made them.
    layout_ss, camera_ss, texture_ss, lens_ss, asset_ss = ss.spawn(5)
    hdri_ss, model_ss = asset_ss.spawn(2)
    rng = np.random.default_rng(layout_ss)
    b = Builder(recipe, rng, np.random.default_rng(texture_ss), np.random.default_rng(model_ss))
    pose_sampler, world, lights = LAYOUTS[recipe.layout].generate(b)
    world = _hdri(b, world, np.random.default_rng(hdri_ss))
    camera, attempts = sample_camera(recipe, b.objects, pose_sampler, np.random.default_rng(camera_ss))
    camera, photo = _sample_lens_photo(recipe, camera, np.random.default_rng(lens_ss))
    return SceneSpec(
        spec_version=SPEC_VERSION,
        recipe=recipe.name,
        recipe_sha256=recipe.sha256,
        dataset_seed=int(seed),
        index=int(index),
        frame_entropy=(int(ss.entropy), *map(int, ss.spawn_key)),
        camera_attempts=attempts,
        camera=camera,
        world=world,
        materials=tuple(b.materials),
        objects=tuple(b.objects),
        lights=tuple(lights),
        photo=photo,
        assets=tuple(AssetSpec(**file_record(*key)) for key in sorted(b.asset_files, key=lambda k: k[1:])),
    )


def _sample_lens_photo(recipe: Recipe, camera: CameraSpec, rng: np.random.Generator):
    """Lens distortion and the photo pipeline, from their own stream (so that turning them on
    changes neither the scene nor the camera pose). Constant fields draw no random numbers."""
    cam = recipe.sections["camera"]
    coeffs = tuple(r9(cam[k].sample(rng)) for k in ("k1", "k2", "p1", "p2", "k3"))
    problem = fold_problem(coeffs, camera.K(), camera.width, camera.height)
    if problem:
        raise SamplingError(f"{recipe.path}: camera.k1..k3/p1/p2 drew {coeffs}: {problem}")
    camera = dataclasses.replace(camera, distortion=coeffs)
    ph = recipe.sections["photo"]
    jpeg = bool(ph["jpeg"])
    photo = PhotoSpec(
        auto_exposure=bool(ph["auto_exposure"]),
        exposure_metering=ph["exposure_metering"],
        exposure_percentile=r9(ph["exposure_percentile"].sample(rng)),
        exposure_target=r9(ph["exposure_target"].sample(rng)),
        exposure_compensation_ev=r9(ph["exposure_compensation_ev"].sample(rng)),
        exposure_max_ev=r9(ph["exposure_max_ev"].sample(rng)),
        noise_shot=r9(ph["noise_shot"].sample(rng)),
        noise_read=r9(ph["noise_read"].sample(rng)),
        white_balance_kelvin=r9(ph["white_balance_kelvin"].sample(rng)),
        jpeg_quality=int(ph["jpeg_quality"].sample(rng)) if jpeg else 0,
    )
    if photo.noise_shot > 0 or photo.noise_read > 0:
        photo = dataclasses.replace(photo, noise_seed=int(rng.integers(0, 2**31 - 1)))
    # drawn last, so that recipes without them keep every earlier draw (and their frames)
    photo = dataclasses.replace(
        photo,
        vignetting=r9(ph["vignetting"].sample(rng)),
        defocus_sigma_frac=r9(ph["defocus_sigma_frac"].sample(rng)),
        motion_blur_frac=r9(ph["motion_blur_frac"].sample(rng)),
        motion_blur_angle_deg=r9(ph["motion_blur_angle_deg"].sample(rng)),
    )
    # and after those, so that recipes without sharpening keep their lens draws too
    photo = dataclasses.replace(
        photo,
        sharpen_amount=r9(ph["sharpen_amount"].sample(rng)),
        sharpen_sigma_px=r9(ph["sharpen_sigma_px"].sample(rng)),
    )
    return camera, photo


# --------------------------------------------------------------------------- user environment maps


def _hdri(b: Builder, world: WorldSpec, rng: np.random.Generator) -> WorldSpec:
    """The world with an environment map of ``[assets] hdris`` (with ``hdri_probability``)."""
    lib = b.recipe.assets
    if not lib.hdris or rng.uniform() >= b.recipe.draw("assets", "hdri_probability", rng):
        return world
    rel = lib.hdris[int(rng.integers(len(lib.hdris)))]
    b.asset_files.add(("hdris", lib.hdris_root, rel))
    return dataclasses.replace(
        world,
        hdri_path=str(Path(lib.hdris_root) / rel),
        hdri_rotation_deg=r9(b.recipe.draw("assets", "hdri_rotation_deg", rng)),
        hdri_strength=r9(b.recipe.draw("assets", "hdri_strength", rng)),
    )
