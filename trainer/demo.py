"""The demo pipeline end to end on a small built-in default (``make demo``, ``dtof demo``).

Stages (each skips work already done, so an interrupted demo resumes where it stopped):

1. render   the three recipes (indoor room, tabletop, street) into ``renders/demo/<recipe>/``
            (``studio.options`` in a fresh process, :mod:`trainer.fresh_process`: bpy never
            shares a process with torch);
2. simulate two physical sensors (VL53L5CX 8x8 transient with multipath, Apple-LiDAR-like dots by
            ray casting) on the held-out frames and a few training frames
            (``sensors.simulate`` in a fresh process: Mitsuba's variant is process-wide state);
3. train    ``dtof_tiny`` on CPU on the training frames (image-space simulator online, mixed with
            the physical maps), checkpoint at ``runs/demo/checkpoint.pt``;
4. eval     the held-out frames under random500, the noise protocols, both physical sensors and
            the sparsity sweep, model against nearest-neighbour fill and IP-Basic;
5. real     the real RGB-D dev set of ``trainer.real_eval`` (``../shared/real-samples/rgbd-open3d``,
            scored, never trained on): 500 random points of the sensor's own depth per frame,
            point seeds 0-4, the model against linear interpolation and nearest fill; skipped with
            a note where the folder is absent;
6. report   ``renders/demo/report.html`` with the tables and pictures.

:func:`run_demo` runs them all and returns a :class:`DemoResult`.
"""

from __future__ import annotations

import dataclasses
import os
import time
from dataclasses import dataclass
from pathlib import Path

from frameio import frame_dir, list_frames, sensor_path
from frameio.errors import ConfigError

REPO = Path(__file__).resolve().parent.parent


@dataclass(frozen=True)
class DemoConfig:
    """Sizes and seeds of the demo (fixed so that its result is reproducible)."""

    root: str = "renders/demo"
    """Folder of the demo datasets and of report.html."""
    run_dir: str = "runs/demo"
    """Training run folder (checkpoint.pt, TensorBoard logs, eval/)."""
    recipes: tuple[str, ...] = ("indoor_room", "tabletop", "street")
    """Scene recipes (``scenes/<name>.toml``), one dataset each."""
    frames_per_recipe: int = 16
    """Frames rendered per recipe (training + held out)."""
    held_out: int = 3
    """Last frames of each recipe kept out of training and evaluated."""
    width: int = 128
    """Render width, pixels."""
    height: int = 96
    """Render height, pixels."""
    samples: int = 16
    """Cycles samples per pixel."""
    seed: int = 0
    """Dataset, training and protocol seed."""
    sensors: tuple[tuple[str, str], ...] = (("vl53l5cx_8x8", "transient"), ("apple_lidar", "ray"))
    """Physical sensors simulated: (preset, mode)."""
    physical_train_frames: int = 3
    """Training frames per recipe that also get physical sensor maps (mixed into training)."""
    iterations: int = 1500
    """Training steps of dtof_tiny."""
    batch_size: int = 4
    """Samples per step."""
    lr: float = 1e-3
    """Learning rate of both parameter groups (the tiny model trains from scratch, no DINOv2)."""
    crop_pixels: tuple[int, int] = (3000, 6000)
    """Training crop areas, pixels."""
    tokens_per_patch: float = 2.0
    """Token cap per native 14x14 patch (trainer.train.TrainConfig.max_tokens_per_patch)."""
    sweep_points: tuple[int, ...] = (50, 100, 250, 500, 1000)
    """Point counts of the sparsity sweep (the images have about 12k pixels)."""
    pipeline: str = "flash:64-1500"
    """Online simulator of the training crops (3-6k pixels): 64-1500 random points, i.e. the
    density range of the random-point protocols (500 points on 12k pixels ~ 200 on a 5k crop)."""
    residual_guided: bool = True
    """Train dtof_tiny with ``residual_depth`` and ``guidance`` (docs/model.md): from scratch in a
    few CPU minutes the plain model does not learn to use the sparse depth at all."""
    depth_fill: str = "linear"
    """Residual base of the depth head under ``residual_guided``: ``"linear"`` (Delaunay
    interpolation of the points, the base of ``models/small-cpu.pt``; with it the model's
    correction transfers to real images, docs/studies/transfer.md) or the paper's ``"nearest"``
    fill (with it, since the furnished scenes, the demo model no longer beat even nearest fill on
    real images: issue 26)."""
    real_root: str = "../shared/real-samples/rgbd-open3d"
    """Real RGB-D dev set (``trainer.real_eval`` layout), relative to the repository or absolute."""
    real_points: int = 500
    """Random sensor points per real frame."""
    real_seeds: tuple[int, ...] = (0, 1, 2, 3, 4)
    """Point seeds of the real-frame scores (one table row per method, the range over these)."""
    real_frames: int = 0
    """Score only the first N real frames (0: all eight)."""
    working_max_side: int = 192
    """Longer side, pixels, at which the demo model completes larger images (``TrainConfig.
    working_max_side``, carried by the checkpoint: ``dtof eval``, ``dtof infer`` and the real-frame
    scores use it; the 128x96 renders are completed at their own size). Training never reads it.
    192: 500 points on 192x144 lie in the training crops' density range; measured on the real dev
    set (docs/trainer.md, "Demo") it beat 128 (the render size) and 160 in delta<1.025."""


def stage_render(cfg: DemoConfig) -> list[Path]:
    from trainer.fresh_process import render_recipe

    dirs = []
    for recipe in cfg.recipes:
        out = REPO / cfg.root / recipe
        dirs.append(out)
        done = list_frames(out, allow_empty=True) if out.is_dir() else []
        if len(done) >= cfg.frames_per_recipe:
            print(f"render: {out} has {len(done)} frames, skipping")
            continue
        print(f"render: {recipe} -> {out}", flush=True)
        counts = render_recipe(
            recipe, out, cfg.frames_per_recipe, cfg.seed, cfg.width, cfg.height, cfg.samples
        )
        if counts["failed"]:
            raise SystemExit(
                f"demo: rendering {out}: {counts['failed']} frame(s) failed (see its manifest.jsonl)"
            )
    return dirs


def _split(cfg: DemoConfig) -> tuple[int, int]:
    n_train = cfg.frames_per_recipe - cfg.held_out
    if n_train < 1 or cfg.held_out < 1:
        raise ConfigError(
            f"demo: need training and held-out frames: frames_per_recipe {cfg.frames_per_recipe} must "
            f"exceed held_out {cfg.held_out} >= 1"
        )
    from trainer.preprocess import DEPTH_FILLS

    if cfg.depth_fill not in DEPTH_FILLS:
        raise ConfigError(f"demo: depth_fill must be one of {DEPTH_FILLS}, got {cfg.depth_fill!r}")
    if cfg.working_max_side < 16:
        raise ConfigError(f"demo: working_max_side must be >= 16 pixels, got {cfg.working_max_side}")
    if not cfg.real_seeds or cfg.real_points < 1 or cfg.real_frames < 0:
        raise ConfigError(
            f"demo: the real-frame scores need point seeds and points: real_seeds {cfg.real_seeds!r}, "
            f"real_points {cfg.real_points}, real_frames {cfg.real_frames} (0 = all)"
        )
    return n_train, cfg.frames_per_recipe


def stage_simulate(cfg: DemoConfig, dirs: list[Path]) -> None:
    from trainer.fresh_process import simulate_dataset_in_fresh_process

    n_train, n_all = _split(cfg)
    frames = sorted(set(range(min(cfg.physical_train_frames, n_train))) | set(range(n_train, n_all)))
    spec = ",".join(str(i) for i in frames)
    for d in dirs:
        for preset, mode in cfg.sensors:
            missing = [i for i in frames if not sensor_path(frame_dir(d, i), preset).is_file()]
            if not missing:
                print(f"simulate: {d.name} already has {preset} for frames {spec}, skipping")
                continue
            simulate_dataset_in_fresh_process(str(d), preset, mode, frames=spec, seed=cfg.seed)


def train_config(cfg: DemoConfig, dirs: list[Path]):
    from trainer.data import DataConfig
    from trainer.train import TrainConfig

    n_train, _ = _split(cfg)
    data = DataConfig(
        data_dirs=tuple(str(d) for d in dirs),
        frames=(0, n_train),
        pipeline=cfg.pipeline,
        sensor_presets=tuple(p for p, _ in cfg.sensors),
        physical_ratio=0.25,
        crop_pixels=cfg.crop_pixels,
        aspect_range=(0.75, 1.5),
    )
    return TrainConfig(
        data=data,
        out_dir=str(REPO / cfg.run_dir),
        model="dtof_tiny",
        model_overrides=(
            {"residual_depth": True, "guidance": True, "depth_fill": cfg.depth_fill}
            if cfg.residual_guided
            else {}
        ),
        iterations=cfg.iterations,
        batch_size=cfg.batch_size,
        lr_encoder=cfg.lr,
        lr_decoder=cfg.lr,
        lr_halving_steps=max(1, cfg.iterations // 3),
        warmup_fraction=0.2,
        max_tokens_per_patch=cfg.tokens_per_patch,
        seed=cfg.seed,
        checkpoint_every=250,
        log_every=25,
        image_every=250,
        num_workers=0,
        device="cpu",
        working_max_side=cfg.working_max_side,
    )


def stage_train(cfg: DemoConfig, dirs: list[Path]):
    from trainer.checkpoint import load_checkpoint, save_checkpoint
    from trainer.resume import RESUME_FREE_KEYS, config_differences
    from trainer.train import train

    tc = train_config(cfg, dirs)
    ckpt = Path(tc.out_dir) / "checkpoint.pt"
    if ckpt.is_file():
        payload = load_checkpoint(ckpt)
        stored = payload.get("train_config") or {}
        # the settings a resume may not change (trainer.resume): with another value the run is another run
        differ = config_differences(stored, tc.to_dict(), RESUME_FREE_KEYS)
        if differ:
            stale = ckpt.with_name("checkpoint.stale.pt")
            print(
                f"train: {ckpt} is from another training configuration ({differ[0]}); moved to {stale.name}"
            )
            os.replace(ckpt, stale)
        elif payload.get("step", 0) >= tc.iterations:
            if stored != tc.to_dict():  # e.g. working_max_side, which training never reads
                changed = config_differences(stored, tc.to_dict())
                payload["train_config"] = tc.to_dict()
                save_checkpoint(ckpt, payload)
                print(f"train: {ckpt}: restamped ({'; '.join(changed)})")
            print(f"train: {ckpt} is complete ({payload['step']} steps), skipping")
            return ckpt, [float(x) for x in payload.get("losses", [])]
    result = train(tc, resume=True)
    print(f"train: {result.steps} steps, {result.seconds:.0f} s this run")
    return result.checkpoint, result.losses


def stage_eval(cfg: DemoConfig, dirs: list[Path], ckpt: Path):
    from trainer.evaluate import default_methods, evaluate_protocol, run_evaluation, strip_examples

    n_train, n_all = _split(cfg)
    tc = train_config(cfg, dirs)
    rgb_tok, depth_tok = _eval_tokens(tc, cfg)
    methods = default_methods(ckpt, device="cpu", rgb_tokens=rgb_tok, depth_tokens=depth_tok)

    def held_out(_di, folder):
        return n_train <= int(folder.name) < n_all

    protocols = ["random500", "spatial", "degradation", "holes"] + [f"sensor:{p}" for p, _ in cfg.sensors]
    out = REPO / cfg.run_dir / "eval"
    res = run_evaluation(
        methods,
        dirs,
        protocols + ["sweep"],
        out,
        seed=cfg.seed,
        frame_filter=held_out,
        progress=False,
        sweep_points=cfg.sweep_points,
    )
    examples = evaluate_protocol(
        methods,
        dirs,
        "random500",
        seed=cfg.seed,
        frame_filter=held_out,
        progress=False,
        keep_outputs=len(dirs) * cfg.held_out,
    )["examples"]
    return res, examples, strip_examples


def stage_real(cfg: DemoConfig, ckpt: Path) -> dict | None:
    """Score the model on the real RGB-D dev set against linear interpolation and nearest fill
    (:func:`trainer.real_eval.evaluate_real_seeds`), the model completing at ``working_max_side``;
    writes ``<run_dir>/eval/real.md`` and ``real.json``. None (and a printed note)
    where ``cfg.real_root`` is absent."""
    from frameio import atomic_write_text, write_json
    from trainer import real_eval
    from trainer.baselines import BASELINES
    from trainer.infer import DepthCompleter

    root = REPO / cfg.real_root
    if not root.is_dir():
        print(f"real: no real RGB-D dev set at {root} (real_root): the real-frame table is left out")
        return None
    frames = real_eval.load_rgbd_open3d(root)[: cfg.real_frames or None]
    # the checkpoint's token counts, capped per native patch at the working size
    model = DepthCompleter.from_checkpoint(ckpt, device="cpu", working_max_side=cfg.working_max_side)
    methods = {
        f"{model.name} (demo)": model,
        "linear interpolation": BASELINES["linear"],
        "nearest fill": BASELINES["nearest"],
    }
    print(f"real: {len(frames)} real RGB-D frames, point seeds {list(cfg.real_seeds)}", flush=True)
    result = real_eval.evaluate_real_seeds(methods, frames, cfg.real_points, cfg.real_seeds)
    result["markdown"] = real_eval.markdown_real_seeds(result)
    out = REPO / cfg.run_dir / "eval"
    out.mkdir(parents=True, exist_ok=True)
    atomic_write_text(out / "real.md", result["markdown"])
    write_json(out / "real.json", result)
    return result


def real_headline(real: dict | None) -> str:
    """Model vs linear interpolation on the real frames (mean over the point seeds), e.g.
    ``real RGB-D (8 frames, 5 seeds): model Rel 3.9 % vs linear 4.3 % ...``; "" without them."""
    if not real:
        return ""
    methods = real["methods"]
    model = next(m for m in methods if m.endswith("(demo)"))
    a, b = methods[model]["mean"], methods["linear interpolation"]["mean"]
    rel_ok, delta_ok = a["rel"] <= b["rel"], a["delta_1025"] >= b["delta_1025"]
    verdict = "matches or beats" if rel_ok and delta_ok else "does NOT match"
    return (
        f"real RGB-D ({len(real['frames'])} frames, {len(real['seeds'])} point seeds): model Rel "
        f"{100 * a['rel']:.2f} % / δ<1.025 {100 * a['delta_1025']:.2f} % vs linear interpolation "
        f"{100 * b['rel']:.2f} % / {100 * b['delta_1025']:.2f} % ({verdict} it)"
    )


def _eval_tokens(tc, cfg: DemoConfig) -> tuple[int, int]:
    """Token counts at the evaluation resolution: the top of what training used there."""
    patches = cfg.width * cfg.height / 14**2
    factor = min(1.0, tc.max_tokens_per_patch * patches / tc.rgb_tokens[1])
    return max(4, int(round(tc.rgb_tokens[1] * factor))), max(4, int(round(tc.depth_tokens[1] * factor)))


def _contact_sheet(cfg: DemoConfig, dirs: list[Path], path: Path) -> None:
    """RGB and ground-truth z-depth of every frame (held-out frames last per recipe), each tile
    labelled with its recipe, frame and depth range."""
    from frameio import load_frame, write_rgb
    from viz.image import colorize_depth, label, tile

    n_train, n_all = _split(cfg)
    sheet = []
    for d in dirs:
        for i in range(n_all):
            f = load_frame(frame_dir(d, i))
            depth, (lo, hi) = colorize_depth(f.z_depth, valid=f.mask, return_range=True)
            held = " held out" if i >= n_train else ""
            sheet += [label(f.rgb, f"{d.name} {i}{held}"), label(depth, f"z {lo:.1f}-{hi:.1f} m")]
    write_rgb(path, tile(sheet, columns=8, height=cfg.height))


ERROR_MAP_MAX = 0.1
"""Relative error at which the error maps saturate (10 %)."""


def _depth_error_maps(cfg: DemoConfig, examples: list[dict], path: Path) -> list[str]:
    """Per held-out frame (a row): RGB | input | ground truth | each method | each method's relative
    error (0..10 %), column headers on top, one z-depth colour bar (metres) and one error bar per
    row. Returns the method names in column order."""
    import numpy as np

    from viz.figures import image_panels, save_figure
    from viz.image import colorize_depth, colorize_error, depth_range, overlay_points

    method_names = list(examples[0]["pred"]) if examples else []
    panels = []
    for r, ex in enumerate(examples):
        gt, mask = ex["gt"], ex["mask"]
        lo, hi = depth_range(gt, mask)
        n_in = int(np.count_nonzero(ex["sparse"] > 0))
        row = [
            {"image": ex["rgb"], "title": "RGB", "ylabel": ex["frame"]},
            {"image": overlay_points(ex["rgb"], ex["sparse"], lo, hi), "title": f"input ({n_in} points)"},
            {"image": colorize_depth(gt, lo, hi, mask), "title": "ground truth"},
        ]
        row += [{"image": colorize_depth(ex["pred"][m], lo, hi), "title": m} for m in method_names]
        for cell in row[1:]:
            cell["depth"] = (lo, hi)
        row += [
            {
                "image": colorize_error(
                    np.abs(ex["pred"][m] - gt) / np.maximum(gt, 1e-6), ERROR_MAP_MAX, mask
                ),
                "title": f"error: {m}",
                "error": (100 * ERROR_MAP_MAX, "relative error (%)"),
            }
            for m in method_names
        ]
        if r:  # column headers on the first row only
            for cell in row:
                cell["title"] = ""
        panels += row
    if panels:
        fig = image_panels(
            panels,
            title="held-out frames: depth (one colour range per row) and relative error",
            panel_width_in=1.7,
            columns=3 + 2 * len(method_names),
            dpi=100,
            outer_labels=True,
        )
        save_figure(fig, path)
    return method_names


def _sensor_overlays(cfg: DemoConfig, dirs: list[Path], path: Path) -> None:
    """Physical sensor measurements of the held-out frames drawn over their RGB, each titled with
    its frame and preset, with a colour bar in metres."""
    from frameio import load_frame, read_sensor_depth
    from viz.figures import image_panels, save_figure
    from viz.image import depth_range, overlay_points

    n_train, n_all = _split(cfg)
    panels = []
    for d in dirs:
        for i in range(n_train, n_all):
            folder = frame_dir(d, i)
            f = load_frame(folder)
            for preset, _ in cfg.sensors:
                npz = sensor_path(folder, preset)
                if npz.is_file():
                    sparse = read_sensor_depth(npz, f.z_depth.shape)
                    lo, hi = depth_range(sparse)
                    panels.append(
                        {
                            "image": overlay_points(f.rgb, sparse, lo, hi, radius_px=1),
                            "title": f"{d.name} {i}: {preset}",
                            "depth": (lo, hi),
                        }
                    )
    if panels:
        fig = image_panels(panels, "physical sensors on the held-out frames", 2.2, 2 * len(cfg.sensors), 100)
        save_figure(fig, path)


def _report_sections(
    cfg: DemoConfig, res: dict, method_names: list[str], timings: dict, real: dict | None = None
) -> list:
    """The report's sections for :func:`viz.html.write_html_page`."""
    from trainer.report import markdown_table_extra, markdown_table_main, markdown_table_noise

    results = res["results"]
    table_items = []
    for p, r in results.items():
        if p != "sweep":
            table_items += [f"Protocol {p}:", markdown_table_main(r)]
    stage_rows = "\n".join(f"| {k} | {v:.1f} |" for k, v in timings.items())
    config_rows = "\n".join(
        f"| `{k}` | {', '.join(map(str, v)) if isinstance(v, (list, tuple)) else v} |"
        for k, v in dataclasses.asdict(cfg).items()
    )
    summary = [
        headline(results),
        real_headline(real)
        or f"No real RGB-D dev set at `{cfg.real_root}`: the real-frame table is left out.",
        "Wall time of this run by stage (a stage that was already done takes about 0 s):",
        "| stage | seconds |\n|---|---|\n" + stage_rows,
        "Configuration (`trainer.demo.DemoConfig`):",
        "| setting | value |\n|---|---|\n" + config_rows,
    ]
    sections = [
        ("Summary", summary),
        ("Depth completion on held-out frames (Table 1 layout; Rel and δ<1.025 in %)", table_items),
        ("All metrics, random500", [markdown_table_extra(results["random500"])]),
    ]
    if real:
        sections.append(
            (
                "Real RGB-D frames (never trained on; Rel and δ<1.025 in %)",
                [
                    f"The demo model completes at {cfg.working_max_side} px on the longer side (its "
                    "working size), the baselines at the frames' own size.",
                    real["markdown"],
                ],
            )
        )
    if any(p in results for p in ("spatial", "degradation", "holes")):
        sections.append(("Robustness to noise (Table 2 layout; Rel %)", [markdown_table_noise(results)]))
    maps_caption = (
        "per held-out frame (a row): RGB | random500 input | ground truth | "
        + " | ".join(method_names)
        + " | relative error of each (black 0 to yellow 10 % and above)"
    )
    presets = ", ".join(p for p, _ in cfg.sensors)
    overlay_caption = f"held-out frames: {presets} measurements in the RGB camera"
    sheet_caption = f"RGB and z-depth of every frame; last {cfg.held_out} of each recipe held out"
    sections += [
        ("Sparsity sweep (Figure 5)", [("img", "report_files/sweep.png", "Rel vs number of input points")]),
        ("Depth and error maps", [("img", "report_files/depth_error_maps.png", maps_caption)]),
        ("Physical sensor overlays", [("img", "report_files/sensor_overlays.png", overlay_caption)]),
        ("Dataset", [("img", "report_files/contact_sheet.png", sheet_caption)]),
        ("Training", [("img", "report_files/training_loss.png", "dtof_tiny training loss")]),
    ]
    return sections


def stage_report(
    cfg: DemoConfig,
    dirs: list[Path],
    res: dict,
    examples: list[dict],
    losses: list[float],
    timings: dict[str, float],
    real: dict | None = None,
) -> Path:
    """Write ``<root>/report.html`` and its pictures under ``<root>/report_files/``."""
    import shutil

    from trainer.report import plot_training_loss
    from viz.html import write_html_page

    root = REPO / cfg.root
    pics = root / "report_files"
    pics.mkdir(parents=True, exist_ok=True)
    _contact_sheet(cfg, dirs, pics / "contact_sheet.png")
    method_names = _depth_error_maps(cfg, examples, pics / "depth_error_maps.png")
    _sensor_overlays(cfg, dirs, pics / "sensor_overlays.png")
    if losses:
        plot_training_loss(losses, pics / "training_loss.png")
    sweep_src = REPO / cfg.run_dir / "eval" / "sweep.png"
    if sweep_src.is_file():
        shutil.copyfile(sweep_src, pics / "sweep.png")
    sections = _report_sections(cfg, res, method_names, timings, real)
    return write_html_page(root / "report.html", "dtof-studio demo", sections)


def headline(results: dict) -> str:
    """Model vs nearest-neighbour fill per protocol, e.g. ``random500: model Rel 4.1 % vs ...``."""
    parts = []
    for p, r in results.items():
        if p == "sweep":
            continue
        methods = r["methods"]
        model = next((m for m in methods if m.endswith("(ours)")), None)
        if model is None or "nearest fill" not in methods:
            continue
        a, b = methods[model]["average"]["rel"], methods["nearest fill"]["average"]["rel"]
        verdict = "beats" if a < b else "does NOT beat"
        parts.append(f"{p}: model Rel {100 * a:.2f} % vs nearest fill {100 * b:.2f} % ({verdict})")
    return "; ".join(parts)


@dataclass(frozen=True)
class DemoResult:
    """What a demo run produced."""

    headline: str
    """Model vs nearest fill per protocol (:func:`headline`)."""
    real_headline: str
    """Model vs linear interpolation on the real RGB-D frames (:func:`real_headline`; "" without them)."""
    timings_s: dict
    """Wall time per stage, seconds."""
    checkpoint: Path
    """The trained model."""
    report: Path
    """``report.html``."""


def run_demo(cfg: DemoConfig = DemoConfig()) -> DemoResult:
    """Run every stage (each resumes what is done) and return the figures and paths."""
    os.environ.setdefault("MPLBACKEND", "Agg")
    _split(cfg)  # bad frame counts are refused before anything is rendered
    timings: dict[str, float] = {}

    def timed(name, fn, *args):
        t = time.perf_counter()
        out = fn(*args)
        timings[name] = time.perf_counter() - t
        return out

    dirs = timed("render", stage_render, cfg)
    timed("simulate", stage_simulate, cfg, dirs)
    ckpt, losses = timed("train", stage_train, cfg, dirs)
    res, examples, _ = timed("eval", stage_eval, cfg, dirs, ckpt)
    real = timed("real", stage_real, cfg, ckpt)
    report = timed("report", stage_report, cfg, dirs, res, examples, losses, timings, real)
    return DemoResult(headline(res["results"]), real_headline(real), dict(timings), Path(ckpt), report)
