"""Batch rendering: shards, resume, atomic frame folders and ``manifest.jsonl``.

One Blender process renders many frames; the scene is reset between frames (not the process).

- Frame ``i`` of a dataset is folder ``f"{i:06d}"``. It is assembled in a hidden temporary folder
  ``.NNNNNN.tmp-<pid>`` and renamed when complete, so a killed or interrupted run never leaves a
  half-written frame under its final name; stale temporary folders are removed on the next run.
- ``shard = (i, n)`` renders the frames whose index is ``i`` modulo ``n`` (deterministic, disjoint).
- Reruns skip finished frames; failed frames are retried.
- Several processes may render into one folder at once (shards, or the same command twice): each
  frame is claimed first with an ``O_EXCL`` lock file ``.NNNNNN.lock`` (:mod:`frameio.locks`); a
  frame claimed by a live process is skipped and reported, a lock left by a dead one is taken over.
- A full disk or read-only folder stops the batch with :class:`frameio.OutputError` (the frame in
  flight is discarded, finished frames are untouched); rerun once there is space.
- ``manifest.jsonl`` gets one JSON line per attempted frame (status ``ok`` / ``failed`` /
  ``interrupted``, seed, timings, versions). A frame may have several lines (e.g. failed, then ok);
  the last one counts. Lines are appended with one ``write`` on an ``O_APPEND`` descriptor so
  that shards running in parallel on one folder do not interleave.
"""

from __future__ import annotations

import contextlib
import dataclasses
import os
import sys
import time
import traceback
from collections.abc import Callable
from pathlib import Path

import bpy
import numpy as np

import studio
from frameio import (
    Camera,
    OutputError,
    append_record,
    claim_frame,
    commit_frame_dir,
    frame_dir,
    frame_name,
    is_finished_frame,
    load_frame,
    read_exr,
    read_rgb,
    write_camera,
    write_fields,
    write_rgb,
)
from frameio.atomic import ensure_dir, probe_writable
from frameio.camera import distortion_dict
from frameio.errors import ConfigError, output_error
from frameio.lens import is_distorted
from frameio.stop import GracefulStop
from scenes.recipe import load_recipe
from scenes.sample import sample
from scenes.schema import Dist, Recipe
from scenes.spec import SPEC_VERSION, read_spec, write_spec
from studio import compat
from studio.assets import check_assets
from studio.build import blender_matrix_world, build_scene, reset_scene
from studio.console import silenced_stdout
from studio.imaging import (
    develop,
    jpeg_roundtrip,
    lens_map,
    render_camera,
    render_geometry,
    sharpen,
    warp_bilinear,
    warp_ground_truth,
)
from studio.mitsuba.export import export_scene, sensor_xml
from studio.mitsuba.renderer import MITSUBA_LINEAR_RGB, MITSUBA_VIEW_TRANSFORMS, MitsubaSettings
from studio.mitsuba.renderer import render_folder as mitsuba_render_folder
from studio.mitsuba.scene_rgb import rgb_sensor_xml
from studio.passes import (
    RenderSettings,
    configure,
    ground_truth_maps,
    read_linear_beauty,
    render_beauty,
    render_ground_truth,
    save_view_transformed,
)
from studio.passes_defaults import DEFAULTS


@dataclasses.dataclass(frozen=True)
class BatchConfig:
    """One batch: which frames of which recipe, where, and how to render them."""

    recipe_path: str | None
    """Recipe TOML file (may be None when replaying spec files)."""
    out_dir: str
    """Dataset folder (created if missing)."""
    count: int
    """Number of frames in the dataset (indices ``start .. start+count-1``), >= 1."""
    seed: int = 0
    """Dataset seed, >= 0."""
    start: int = 0
    """First frame index, >= 0."""
    shard: tuple[int, int] = (0, 1)
    """``(i, n)``: this process renders indices with ``index % n == i``."""
    frames: tuple[int, ...] | None = None
    """Explicit frame indices to render instead of ``start .. start+count-1`` (each >= 0); the
    shard still applies. ``dtof render --frames`` (see ``frameio.selection``)."""
    width: int | None = None
    """Override the recipe's image width, pixels."""
    height: int | None = None
    """Override the recipe's image height, pixels."""
    render: RenderSettings = RenderSettings()
    """Cycles settings of the RGB render."""
    export_mitsuba: bool = True
    """Write ``scene/`` (Mitsuba XML + PLY)."""
    bump: bool = False
    """Relief (bump / normal maps) of the procedural materials in both renderers."""
    bake_px: int = DEFAULTS["bake_px"]
    """Pixels per pattern period of the baked textures of ``scene/`` (0 = uniform materials there)."""
    quiet: bool = True
    """Silence Cycles' per-tile console output (progress lines are still printed)."""
    renderer: str = "cycles"
    """``cycles`` (Blender renders rgb.png and the ground truth) or ``mitsuba`` (Blender builds and
    exports the scene; Mitsuba renders ``scene/scene_rgb.xml`` and ray-casts the ground truth)."""
    mitsuba: MitsubaSettings | None = None
    """Settings of the Mitsuba renderer (required when ``renderer == "mitsuba"``)."""


def shard_indices(
    count: int, start: int, shard: tuple[int, int], frames: tuple[int, ...] | None = None
) -> list[int]:
    """This shard's frame indices of ``frames``, else of ``start .. start+count-1``."""
    i, n = shard
    if n < 1 or not 0 <= i < n:
        raise ConfigError(f"shard {i}/{n}: need 0 <= i < n")
    if frames is not None and any(k < 0 for k in frames):
        raise ConfigError(f"frames {list(frames)}: frame indices must be >= 0")
    indices = sorted(set(frames)) if frames is not None else range(start, start + count)
    return [k for k in indices if k % n == i]


def override_recipe(recipe: Recipe, width: int | None, height: int | None) -> Recipe:
    """The recipe with constant camera width/height (overrides draw no random numbers, so the rest
    of the spec is unchanged)."""
    cam = dict(recipe.sections["camera"])
    for key, value in (("width", width), ("height", height)):
        if value is not None:
            if not 8 <= value <= 8192:
                raise ConfigError(f"--{key} {value}: must be in [8, 8192]")
            cam[key] = Dist("const", (int(value),), 8, 8192, integer=True)
    return dataclasses.replace(recipe, sections={**recipe.sections, "camera": cam})


def _quiet_stdout(enabled: bool) -> contextlib.AbstractContextManager:
    """Hold back what Cycles prints (from C) on stdout during a frame's renders, when ``enabled``."""
    return silenced_stdout() if enabled else contextlib.nullcontext()


_stop = GracefulStop()
"""SIGINT/SIGTERM during a batch (:func:`run_batch` installs it anew for each batch): the signal
raises :class:`frameio.stop.Stopped` at once. Python runs the handler between bytecodes: during
Cycles' C render that is when the render returns (or in one of its Python callbacks), where the
render operator swallows the exception and still writes its image. The recorded signal makes
:func:`_check_stop` discard that frame."""


def _check_stop() -> None:
    _stop.check()


def frame_camera(spec, versions: dict, photo: dict | None = None) -> Camera:
    """camera.json of a frame; ``photo``: what the photo pipeline did (exposure used, gains, ...)."""
    cam = spec.camera
    extra = {"photo": photo} if photo else {}
    return Camera(
        K=np.asarray(cam.K(), dtype=np.float64),
        width=cam.width,
        height=cam.height,
        world_from_camera=np.asarray(cam.world_from_camera, dtype=np.float64),
        extra={
            "convention": (
                "OpenCV camera axes (x right, y down, z forward); world = Blender world (z up), metres"
            ),
            "hfov_deg": cam.hfov_deg,
            "clip_start_m": cam.clip_start_m,
            "clip_end_m": cam.clip_end_m,
            "blender_matrix_world": blender_matrix_world(cam.world_from_camera),
            "distortion": distortion_dict(cam.distortion),
            "versions": versions,
            **extra,
        },
    )


def _render_rgb(scene, spec, folder: Path, cfg: BatchConfig, lens, t: dict) -> dict | None:
    """rgb.png: the plain Cycles render, or (lens distortion / [photo]) the linear render warped by
    the lens and finished by :func:`finish_rgb`, whose seconds go to ``t["photo_lens"]`` (as in the
    Mitsuba path; they are part of the caller's ``render``). Returns the photo record for
    camera.json (None if no photo)."""
    seed = spec.frame_entropy[0] ^ spec.index
    png = folder / "rgb.png"
    if lens is None and not spec.photo.active:
        render_beauty(scene, cfg.render, png, seed=seed)
        return None
    exr = folder / ".beauty.exr"
    render_beauty(scene, cfg.render, exr, seed=seed, linear=True)
    _check_stop()
    t0 = time.perf_counter()
    rgb = read_linear_beauty(exr)
    exr.unlink()
    if lens is not None:
        rgb = warp_bilinear(rgb, lens[0], lens[1])
    record = finish_rgb(scene, rgb, spec.photo, png, spec.camera, lens[2:] if lens is not None else None)
    t["photo_lens"] = time.perf_counter() - t0
    return record


def finish_rgb(scene, rgb_linear, photo, png: Path, camera=None, rays=None) -> dict | None:
    """rgb.png from a linear Rec.709 render (HxWx3, either renderer's): with [photo] effects on,
    optics, exposure, noise and white balance (:func:`studio.imaging.develop`; ``camera`` is the
    frame's ``CameraSpec``, for vignetting; ``rays`` its pixels' undistorted ``(x, y)`` when the
    lens map has them) first, then Blender's view transform of ``scene``, then the camera's
    sharpening (:func:`studio.imaging.sharpen`) and the JPEG round trip last. Returns the photo
    record for camera.json (None without photo effects)."""
    record = None
    if photo.active:
        rgb_linear, record = develop(rgb_linear, photo, camera, rays)
    save_view_transformed(scene, rgb_linear, png)
    if photo.sharpen_amount > 0 or photo.jpeg_quality:
        rgb = sharpen(read_rgb(png), photo.sharpen_amount, photo.sharpen_sigma_px)
        write_rgb(png, jpeg_roundtrip(rgb, photo.jpeg_quality) if photo.jpeg_quality else rgb)
    return record


def render_frame(scene, spec, base_dir: Path, folder: Path, cfg: BatchConfig, versions: dict) -> dict:
    """Render one spec into ``folder`` (which must be a fresh temporary folder); returns timings."""
    t = {}
    t0 = time.perf_counter()
    reset_scene(scene)
    objects = build_scene(scene, spec, base_dir, bump=cfg.bump)
    t["build"] = time.perf_counter() - t0
    if cfg.renderer == "mitsuba":
        return _render_frame_mitsuba(scene, spec, objects, folder, cfg, versions, t)
    geometry = render_geometry(spec.camera)
    lens = lens_map(spec.camera, geometry) if is_distorted(spec.camera.distortion) else None
    t0 = time.perf_counter()
    with _quiet_stdout(cfg.quiet):
        photo = _render_rgb(scene, spec, folder, cfg, lens, t)
    _check_stop()
    t["render"] = time.perf_counter() - t0
    t0 = time.perf_counter()
    gt_path = folder / ".ground_truth.exr"
    with _quiet_stdout(cfg.quiet):
        render_ground_truth(scene, gt_path)
    _check_stop()
    t["ground_truth_render"] = time.perf_counter() - t0
    t0 = time.perf_counter()
    maps = ground_truth_maps(gt_path, spec, geometry.K)
    gt_path.unlink()
    if lens is not None:
        maps = warp_ground_truth(maps, *lens)
    write_fields(folder, maps)
    write_camera(folder, frame_camera(spec, versions, photo))
    write_spec(folder, spec)
    t["write"] = time.perf_counter() - t0
    t0 = time.perf_counter()
    if cfg.export_mitsuba:
        export_scene(spec, objects, folder / "scene", scene=scene, bake_px=cfg.bake_px, bump=cfg.bump)
    t["export"] = time.perf_counter() - t0
    return t


def _render_frame_mitsuba(
    scene, spec, objects, folder: Path, cfg: BatchConfig, versions: dict, t: dict
) -> dict:
    """The Mitsuba path of :func:`render_frame`: export, then the Mitsuba renderer in a subprocess
    writes rgb.png and the ground-truth maps into the (temporary) frame folder.

    With [photo] or lens distortion it also writes its linear render, which is finished here with
    the Cycles path's code: a distorted frame is rendered as the same wider pinhole image Cycles
    renders (:func:`studio.imaging.render_geometry`; camera.json and the sensor of
    scene/scene_rgb.xml say so only while the Mitsuba process runs), then its RGB and ground truth
    are warped by the lens (:func:`studio.imaging.warp_ground_truth`); :func:`finish_rgb` writes
    rgb.png."""
    t0 = time.perf_counter()
    write_camera(folder, frame_camera(spec, versions))
    write_spec(folder, spec)
    t["write"] = time.perf_counter() - t0
    t0 = time.perf_counter()
    export_scene(spec, objects, folder / "scene", scene=scene, bake_px=cfg.bake_px, bump=cfg.bump)
    t["export"] = time.perf_counter() - t0
    _check_stop()
    geometry = render_geometry(spec.camera) if is_distorted(spec.camera.distortion) else None
    with _pinhole_render_view(folder, spec, versions, geometry):
        result = mitsuba_render_folder(
            folder,
            cfg.mitsuba,
            cfg.render.view_transform,
            seed=spec.frame_entropy[0] ^ spec.index,
            linear_exr=spec.photo.active or geometry is not None,
        )
        # read while camera.json still describes the wider render the Mitsuba process wrote
        wide = load_frame(folder, _WARPED_FIELDS) if geometry is not None else None
    _check_stop()
    mt = result["timings_s"]
    if spec.photo.active or geometry is not None:
        t0 = time.perf_counter()
        linear_path = folder / MITSUBA_LINEAR_RGB
        rgb = read_exr(linear_path)[..., :3]
        if geometry is not None:
            lens = lens_map(spec.camera, geometry)
            rgb = warp_bilinear(rgb, lens[0], lens[1])
            maps = {field: getattr(wide, field) for field in _WARPED_FIELDS}  # mask: bool, warped as is
            write_fields(folder, warp_ground_truth(maps, *lens))
        rays = lens[2:] if geometry is not None else None
        record = finish_rgb(scene, rgb, spec.photo, folder / "rgb.png", spec.camera, rays)
        linear_path.unlink()
        if record is not None:  # without photo effects camera.json is already the frame's
            write_camera(folder, frame_camera(spec, versions, record))
        t["photo_lens"] = time.perf_counter() - t0
    t["render"] = mt["process"]  # the whole Mitsuba process: start-up, RGB render, ray cast, writes
    t["mitsuba_render"] = mt["render"]
    t["mitsuba_ground_truth"] = mt.get("ground_truth", 0.0)
    t["mitsuba_startup"] = mt["load_variant"]
    t["mitsuba_write"] = mt["write"]
    t["mitsuba_denoise"] = mt["denoise"]
    t["_mitsuba"] = {
        k: result[k] for k in ("variant", "spp", "max_depth", "denoise", "view_transform", "versions")
    }
    return t


_WARPED_FIELDS = ("z_depth", "normal", "albedo", "nir_reflectance", "instance", "material_id", "mask")
"""The ground-truth maps :func:`studio.imaging.warp_ground_truth` resamples (it derives
``ray_distance`` from ``z_depth``)."""


@contextlib.contextmanager
def _pinhole_render_view(folder: Path, spec, versions: dict, geometry):
    """While the Mitsuba process renders a distorted frame: camera.json and the sensor of
    scene/scene_rgb.xml describe the wider pinhole render ``geometry``; restored afterwards, so
    the frame's scene/ is what the Cycles path exports. No-op for ``geometry`` None."""
    if geometry is None:
        yield
        return
    render_spec = dataclasses.replace(spec, camera=render_camera(spec.camera, geometry))
    xml_path = folder / "scene" / "scene_rgb.xml"
    xml = xml_path.read_text(encoding="utf-8")
    frame_sensor = rgb_sensor_xml(sensor_xml(spec))
    if xml.count(frame_sensor) != 1:
        raise RuntimeError(f"{xml_path}: the frame's sensor block was not found once")
    xml_path.write_text(xml.replace(frame_sensor, rgb_sensor_xml(sensor_xml(render_spec))), encoding="utf-8")
    write_camera(folder, frame_camera(render_spec, versions))
    try:
        yield
    finally:
        xml_path.write_text(xml, encoding="utf-8")
        write_camera(folder, frame_camera(spec, versions))


def run_batch(
    cfg: BatchConfig, log: Callable[[str], None] | None = None, spec_paths: list[str] | None = None
) -> dict:
    """Render every missing frame of this shard. Returns counts ``{"ok", "failed", "skipped"}``.

    With ``spec_paths``, render those ``spec.json`` files instead of sampling the recipe (replay);
    each goes to the folder of its own ``index`` (``cfg.count``/``seed``/``shard`` are ignored, the
    recipe, optional then, is only used to resolve relative mesh paths; else the spec's folder is).

    ``KeyboardInterrupt`` removes the frame in progress, records it as ``interrupted`` and is re-raised.
    """
    log = log or (lambda s: print(s, file=sys.stderr, flush=True))
    recipe = override_recipe(load_recipe(cfg.recipe_path), cfg.width, cfg.height) if cfg.recipe_path else None
    if recipe is None and not spec_paths:
        raise ConfigError("a recipe is required unless spec files are replayed")
    replay, base_dirs = _read_replay(spec_paths or [], recipe, cfg)
    check_assets(recipe, replay.values())  # models import, HDRIs load, replayed files unchanged
    out = Path(cfg.out_dir)
    ensure_dir(out)
    if cfg.renderer not in ("cycles", "mitsuba"):
        raise ConfigError(f"--renderer {cfg.renderer!r}: expected cycles or mitsuba")
    if cfg.renderer == "mitsuba" and cfg.mitsuba is None:
        raise ConfigError("--renderer mitsuba needs Mitsuba settings (BatchConfig.mitsuba)")
    if cfg.renderer == "mitsuba" and not cfg.export_mitsuba:
        raise ConfigError(
            "--renderer mitsuba renders the exported scene/: it cannot be combined with --no-mitsuba"
        )
    if cfg.renderer == "mitsuba" and cfg.render.view_transform not in MITSUBA_VIEW_TRANSFORMS:
        raise ConfigError(
            f"--view-transform {cfg.render.view_transform}: "
            f"the Mitsuba renderer supports {MITSUBA_VIEW_TRANSFORMS}"
        )
    if cfg.renderer == "mitsuba":
        _refuse_cycles_only(cfg.render)
    scene = bpy.context.scene
    backend = configure(scene, cfg.render)
    versions = {
        **compat.version_info(),
        "dtof_studio": studio.__version__,
        "spec_version": SPEC_VERSION,
        "python": sys.version.split()[0],
    }
    if spec_paths:  # each spec renders to its own index; --shard and --frames select among them
        indices = [
            i
            for i in sorted(replay)
            if i % cfg.shard[1] == cfg.shard[0] and (cfg.frames is None or i in cfg.frames)
        ]
    else:
        indices = shard_indices(cfg.count, cfg.start, cfg.shard, cfg.frames)
    todo = [i for i in indices if not is_finished_frame(frame_dir(out, i))]
    counts = {"ok": 0, "failed": 0, "skipped": len(indices) - len(todo), "busy": 0}
    log(
        f"dtof-studio: {recipe.name if recipe else 'replay'} -> {out}: {len(todo)} frame(s) to render, "
        f"{counts['skipped']} finished "
        + (
            f"(shard {cfg.shard[0]}/{cfg.shard[1]}, Cycles {backend}, {cfg.render.samples} spp)"
            if cfg.renderer == "cycles"
            else f"(shard {cfg.shard[0]}/{cfg.shard[1]}, Mitsuba {cfg.mitsuba.variant or 'auto'}, "
            f"{cfg.mitsuba.spp} spp, python {cfg.mitsuba.python})"
        )
    )
    t_batch = time.perf_counter()
    global _stop
    _stop = GracefulStop()
    with _stop:
        _render_all(
            todo,
            _Batch(out, recipe, replay, base_dirs, spec_paths, cfg, scene, versions, counts, log),
            t_batch,
        )
    busy = f", {counts['busy']} left to other processes" if counts["busy"] else ""
    log(f"done: {counts['ok']} ok, {counts['failed']} failed, {counts['skipped']} skipped{busy}")
    return counts


CYCLES_ONLY = {
    "adaptive_threshold": "--adaptive-threshold",
    "denoise": "--no-denoise",
    "denoise_quality": "--denoise-quality",
    "denoise_prefilter": "--denoise-prefilter",
    "sampling_pattern": "--sampling-pattern",
    "light_tree": "--light-tree",
    "diffuse_bounces": "--diffuse-bounces",
    "glossy_bounces": "--glossy-bounces",
    "transmission_bounces": "--transmission-bounces",
    "device": "--device",
}
"""Cycles settings with no Mitsuba counterpart -> their flag. (``--max-bounces`` maps to Mitsuba's
``max_depth``, ``--view-transform`` to the same tone mapping, ``--samples`` to ``--mitsuba-spp``
in the command line; the Mitsuba renderer's own denoiser is ``--mitsuba-denoise``; ``--threads``
still sets Blender's threads for building the scene.)"""


def _refuse_cycles_only(render: RenderSettings) -> None:
    """``--renderer mitsuba`` with a Cycles-only setting changed from its default: refused, naming
    the flag, rather than silently ignored."""
    default = RenderSettings()
    changed = [
        flag for field, flag in CYCLES_ONLY.items() if getattr(render, field) != getattr(default, field)
    ]
    if changed:
        raise ConfigError(
            f"{', '.join(changed)}: Cycles-only setting(s), not used by --renderer mitsuba (its noise is set "
            "by --mitsuba-spp, its path length by --max-bounces, its device by --mitsuba-variant); drop them"
        )


def _read_replay(spec_paths: list[str], recipe: Recipe | None, cfg: BatchConfig) -> tuple[dict, dict]:
    """index -> spec and index -> base folder of mesh paths, for ``--spec`` replay.

    ``--width/--height`` are applied to every replayed camera (the same scene at another size; K
    follows from the spec's field of view); ``--start`` selects sampled frames and is refused, as
    are two spec files for one frame index.
    """
    if not spec_paths:
        return {}, {}
    if cfg.start != 0:
        raise ConfigError(
            f"--start {cfg.start}: replayed specs render to their own index; --start only applies "
            "to sampled frames (drop it, or edit the spec's 'index')"
        )
    replay, base_dirs, source = {}, {}, {}
    for p in spec_paths:
        spec = read_spec(p)
        if spec.index in replay:
            raise ConfigError(f"{p}: frame index {spec.index} is also the index of {source[spec.index]}")
        cam = spec.camera
        for key, value in (("width", cfg.width), ("height", cfg.height)):
            if value is not None and not 8 <= value <= 8192:
                raise ConfigError(f"--{key} {value}: must be in [8, 8192]")
        if cfg.width is not None or cfg.height is not None:
            cam = dataclasses.replace(cam, width=cfg.width or cam.width, height=cfg.height or cam.height)
            spec = dataclasses.replace(spec, camera=cam)
        replay[spec.index], source[spec.index] = spec, p
        base_dirs[spec.index] = Path(recipe.path).parent if recipe else Path(p).parent
    return replay, base_dirs


@dataclasses.dataclass(frozen=True)
class _Batch:
    """What every frame of one :func:`run_batch` call shares."""

    out: Path
    recipe: object
    """The loaded recipe (None when spec files are replayed)."""
    replay: dict
    """Frame index -> replayed SceneSpec."""
    base_dirs: dict
    """Frame index -> folder that relative asset paths of a replayed spec resolve against."""
    spec_paths: list[str] | None
    cfg: BatchConfig
    scene: object
    """The Blender scene frames are built in."""
    versions: dict
    counts: dict
    """ok / failed / skipped / busy, updated as frames finish."""
    log: Callable[[str], None]


def _render_all(todo: list[int], b: _Batch, t_batch: float) -> None:
    out, counts, log = b.out, b.counts, b.log
    for n, index in enumerate(todo, 1):
        name = frame_name(index)
        claim = claim_frame(out, index)
        if not claim.held:
            counts["busy"] += 1
            log(f"[{n}/{len(todo)}] frame {name} is being rendered by {claim.owner.describe()}; left to it")
            continue
        try:
            if claim.reclaimed_from is not None:
                log(f"frame {name}: took over the lock of {claim.reclaimed_from.describe()}, which is gone")
            if is_finished_frame(out / name):  # finished by another process since the listing
                counts["skipped"] += 1
                log(f"[{n}/{len(todo)}] frame {name} was finished by another process; skipped")
                continue
            record = _render_claimed(index, b)
        finally:
            claim.release()
        elapsed = time.perf_counter() - t_batch
        eta = elapsed / n * (len(todo) - n)
        status = record["status"] if record["status"] == "ok" else f"FAILED ({record['error']})"
        log(
            f"[{n}/{len(todo)}] frame {name} {status} {record['timings_s']['total']:.2f} s; "
            f"elapsed {elapsed:.0f} s, eta {eta:.0f} s"
        )


def _render_claimed(index: int, b: _Batch) -> dict:
    """Render frame ``index``, whose lock this process holds (so its temporary folders are stale);
    returns its manifest record (already appended)."""
    name, out, cfg, replay, spec_paths = frame_name(index), b.out, b.cfg, b.replay, b.spec_paths
    record = {
        "frame": name,
        "index": index,
        "recipe": replay[index].recipe if spec_paths else b.recipe.name,
        "recipe_path": str(cfg.recipe_path),
        "seed": replay[index].dataset_seed if spec_paths else cfg.seed,
        "shard": f"{cfg.shard[0]}/{cfg.shard[1]}",
        "versions": b.versions,
        "render": dataclasses.asdict(cfg.render),
        "renderer": cfg.renderer,
        "pid": os.getpid(),
    }
    t0 = time.perf_counter()
    timings: dict = {}

    def record_frame() -> None:
        """The ``ok`` line, written as the folder is renamed into place (no signal between them)."""
        timings["total"] = time.perf_counter() - t0
        record.update(status="ok", timings_s={k: round(v, 4) for k, v in timings.items()})
        append_record(out, record)
        b.counts["ok"] += 1

    try:
        # The frame is assembled in a temporary folder (earlier, killed runs' ones removed: ours is
        # the claim) and renamed when complete; on any exception the folder is removed.
        with commit_frame_dir(out, index, on_commit=record_frame) as tmp:
            spec = replay[index] if spec_paths else sample(b.recipe, cfg.seed, index)
            t_sample = time.perf_counter() - t0
            record["frame_entropy"] = list(spec.frame_entropy)
            record["width"], record["height"] = spec.camera.width, spec.camera.height
            base_dir = b.base_dirs[index] if spec_paths else Path(b.recipe.path).parent
            timings.update(render_frame(b.scene, spec, base_dir, tmp, cfg, b.versions))
            timings["sample"] = t_sample
            if "_mitsuba" in timings:
                record["mitsuba"] = timings.pop("_mitsuba")
            _check_stop()
    except KeyboardInterrupt:
        if record.get("status") == "ok":  # finished and recorded; the signal acted just after
            b.log(f"interrupted after frame {name}, which was written")
            raise
        record.update(status="interrupted", timings_s={"total": round(time.perf_counter() - t0, 4)})
        with contextlib.suppress(OutputError):
            append_record(out, record)
        b.log(f"interrupted at frame {name}; it was not written")
        raise
    except Exception as exc:  # a failed frame is recorded and the batch goes on
        _stop_if_unwritable(exc, out, name, b.counts)
        record.update(
            status="failed",
            error=f"{type(exc).__name__}: {exc}",
            traceback=traceback.format_exc(limit=6),
            timings_s={"total": round(time.perf_counter() - t0, 4)},
        )
        b.counts["failed"] += 1
        append_record(out, record)
    return record


def _stop_if_unwritable(exc: Exception, out: Path, name: str, counts: dict) -> None:
    """A frame failed: when the dataset folder cannot take writes (disk full, read-only, no
    permission) every further frame would fail too, so stop with an :class:`OutputError` instead."""
    cause = exc if isinstance(exc, OutputError) else None
    if cause is None and isinstance(exc, OSError):
        translated = output_error(exc, out)
        cause = translated if isinstance(translated, OutputError) else None
    if cause is None:
        try:  # Blender reports a failed image write as "did not write": ask the file system
            probe_writable(out)
        except OutputError as probe:
            cause = probe
    if cause is not None:
        raise OutputError(
            f"{out}: stopped at frame {name}, which was discarded: {cause}. The {counts['ok']} frame(s) "
            "finished in this run and all earlier ones are intact; free space (or make the folder "
            "writable) and rerun the same command to resume"
        ) from None
