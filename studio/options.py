"""The render options of ``dtof render`` and ``studio/render.py``: the flags, and the
:class:`studio.batch.BatchConfig` they build (:func:`config_from_args`, :func:`render_args` for
callers without a command line), and :func:`run` (one process; what a farm worker runs).

The same arguments work as ``dtof render ...``, ``python studio/render.py ...`` and
``blender -b -P studio/render.py -- ...``. Blender's bundled Python runs this module: stdlib
only at import (no numpy, cv2 or torch); bpy is imported only in :func:`render`.

Frames: ``--count N`` renders indices ``--start .. --start + N - 1``; ``--frames SELECTION``
(the syntax of :mod:`frameio.selection`, e.g. ``0:4,7``) renders exactly those indices instead.
``--frames`` replaces ``--start`` (giving both is refused); with ``--frames`` the ``--count`` is
the size of the dataset, needed only by an open-ended selection such as ``5:``, and every
selected index must be below it.
"""

from __future__ import annotations

import argparse
import sys

from frameio.command import FRAMES_HELP, frames_type, non_negative_int, positive_int

MITSUBA_SPP = 64
"""Default samples per pixel of ``--renderer mitsuba`` (no denoiser unless ``--mitsuba-denoise``)."""


def shard_type(text: str) -> tuple[int, int]:
    """argparse ``type=`` of ``--shard i/N``: ``(i, N)`` with ``0 <= i < N``."""
    try:
        i, n = (int(x) for x in text.split("/"))
    except ValueError:
        raise argparse.ArgumentTypeError(f"--shard {text!r}: expected i/N, e.g. 0/4") from None
    if n < 1 or not 0 <= i < n:
        raise argparse.ArgumentTypeError(f"--shard {text!r}: need 0 <= i < N")
    return i, n


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """The flags of ``studio/render.py`` and of ``dtof render`` (which adds its ``--engine`` flags
    after them): what to render, the RGB render's quality (:func:`_add_quality_arguments`), the
    Mitsuba export and renderer."""
    parser.add_argument("--recipe", help="recipe TOML, e.g. scenes/indoor_room.toml (optional with --spec)")
    parser.add_argument(
        "--count", type=positive_int, help="number of frames in the dataset (required without --spec)"
    )
    parser.add_argument(
        "--spec",
        nargs="+",
        metavar="SPEC_JSON",
        help="replay these spec.json files instead of sampling (each to its own index)",
    )
    parser.add_argument("--seed", type=non_negative_int, default=0, help="dataset seed (default 0)")
    parser.add_argument("--out", required=True, help="dataset folder, e.g. renders/NAME")
    parser.add_argument("--start", type=non_negative_int, default=None, help="first frame index (default 0)")
    parser.add_argument(
        "--frames", type=frames_type, metavar="SEL", help=f"{FRAMES_HELP}; instead of --start"
    )
    parser.add_argument(
        "--shard", type=shard_type, default=(0, 1), help="render frames with index %% N == i (i/N)"
    )
    parser.add_argument("--width", type=positive_int, help="override the recipe's image width, pixels")
    parser.add_argument("--height", type=positive_int, help="override the recipe's image height, pixels")
    _add_quality_arguments(parser)
    _add_mitsuba_arguments(parser)
    parser.add_argument("--verbose", action="store_true", help="show Cycles' own console output")


def _add_quality_arguments(parser: argparse.ArgumentParser) -> None:
    """The Cycles RGB render's quality flags (defaults: ``studio.passes_defaults.DEFAULTS``)."""
    from studio.passes_defaults import DEFAULTS, DENOISE_PREFILTERS, DENOISE_QUALITIES, SAMPLING_PATTERNS

    parser.add_argument(
        "--samples",
        type=positive_int,
        default=None,
        help=f"Cycles samples per pixel of the RGB render (default {DEFAULTS['samples']}); with "
        "--renderer mitsuba the Mitsuba samples unless --mitsuba-spp is given",
    )
    parser.add_argument(
        "--adaptive-threshold",
        type=float,
        default=DEFAULTS["adaptive_threshold"],
        help="adaptive sampling noise threshold, 0 = off (default %(default)s); measured at 0.05: no "
        "effect at 16 or 32 spp (every pixel takes every sample), at 64 spp pixels stop at 48",
    )
    parser.add_argument(
        "--no-denoise", action="store_true", help="disable OpenImageDenoise on the RGB render"
    )
    for key, choices, text in (
        (
            "denoise_quality",
            DENOISE_QUALITIES,
            "OpenImageDenoise network (cheaper ones cost 0.4-1 dB PSNR, docs/studio.md)",
        ),
        ("denoise_prefilter", DENOISE_PREFILTERS, "cleaning of the denoiser's albedo/normal guides"),
        (
            "sampling_pattern",
            SAMPLING_PATTERNS,
            "Cycles' sampling pattern (BLUE_NOISE: Sobol dithered across pixels)",
        ),
    ):
        parser.add_argument(
            "--" + key.replace("_", "-"),
            type=str.upper,
            choices=choices,
            default=DEFAULTS[key],
            help=f"{text}: {', '.join(choices)} (default %(default)s; case-insensitive)",
        )
    parser.add_argument(
        "--light-tree",
        choices=("on", "off"),
        type=str.lower,
        default="on" if DEFAULTS["light_tree"] else "off",
        help="Cycles' light tree (each shading point samples the lamp likely to matter there); off: "
        "lamps sampled by power, cheaper per sample, noisier with several lamps (default %(default)s)",
    )
    parser.add_argument(
        "--max-bounces",
        type=non_negative_int,
        default=DEFAULTS["max_bounces"],
        help="total light bounces (default %(default)s)",
    )
    parser.add_argument("--diffuse-bounces", type=non_negative_int, default=DEFAULTS["diffuse_bounces"])
    parser.add_argument("--glossy-bounces", type=non_negative_int, default=DEFAULTS["glossy_bounces"])
    parser.add_argument(
        "--transmission-bounces", type=non_negative_int, default=DEFAULTS["transmission_bounces"]
    )
    parser.add_argument("--device", choices=("cpu", "gpu"), default="cpu", help="Cycles device (default cpu)")
    parser.add_argument("--threads", type=non_negative_int, default=0, help="CPU threads, 0 = all")
    parser.add_argument(
        "--view-transform",
        default=DEFAULTS["view_transform"],
        help="colour view transform of rgb.png (default %(default)s)",
    )


def _add_mitsuba_arguments(parser: argparse.ArgumentParser) -> None:
    """The Mitsuba export's and the Mitsuba renderer's flags."""
    from studio.passes_defaults import DEFAULTS, DENOISE_QUALITIES

    parser.add_argument("--no-mitsuba", action="store_true", help="do not write scene/ (Mitsuba export)")
    parser.add_argument(
        "--bump",
        action="store_true",
        help="relief of the procedural materials (Cycles bump nodes, Mitsuba normal maps); slower renders",
    )
    parser.add_argument(
        "--bake-px",
        type=non_negative_int,
        default=DEFAULTS["bake_px"],
        help="pixels per pattern period of the textures baked for the Mitsuba export "
        "(0 = uniform materials there; default %(default)s)",
    )
    parser.add_argument(
        "--renderer",
        choices=("cycles", "mitsuba"),
        default=None,
        help="who renders rgb.png and the ground truth: Blender/Cycles or Mitsuba 3 from the exported "
        "scene/ (Blender still builds and exports it); default: the recipe's [recipe] renderer "
        "(cycles unless it says mitsuba)",
    )
    parser.add_argument(
        "--mitsuba-python",
        metavar="PATH",
        help="Python with mitsuba installed, for --renderer mitsuba (default: this interpreter if it "
        "has mitsuba, else <repo>/.venv/bin/python)",
    )
    parser.add_argument(
        "--mitsuba-variant",
        help="Mitsuba variant for --renderer mitsuba "
        "(default: cuda_ad_rgb where a GPU is usable, else llvm_ad_rgb)",
    )
    parser.add_argument(
        "--mitsuba-spp",
        type=positive_int,
        default=None,
        help=f"samples per pixel of the Mitsuba RGB render (default --samples if given, else {MITSUBA_SPP})",
    )
    parser.add_argument(
        "--mitsuba-denoise",
        type=str.upper,
        choices=DENOISE_QUALITIES,
        default=None,
        metavar="QUALITY",
        help="denoise the Mitsuba render with Open Image Denoise at this quality: "
        f"{', '.join(DENOISE_QUALITIES)} (default: none; measured +1.7-3.5 dB PSNR at 16-64 spp, "
        "docs/benchmarks.md)",
    )


def frame_indices(args) -> tuple[int, ...] | None:
    """The explicit frame indices of ``--frames`` (None without it); raises ``ValueError`` for
    ``--frames`` with ``--start`` and for selections outside ``--count``, saying what to write."""
    from frameio.errors import ConfigError

    sel = args.frames
    if sel is None:
        return None
    if args.start is not None:
        stop = args.start + (args.count or 1)
        raise ConfigError(
            f"--start {args.start} and --frames {sel.text} both choose the frames; write the "
            f"range as --frames START:STOP (e.g. --frames {args.start}:{stop})"
        )
    if args.count is None and not sel.bounded:
        raise ConfigError(f"--frames {sel.text} is open-ended: give --count (the dataset size)")
    indices = sel.indices() if sel.bounded else sel.indices(args.count)
    if args.count is not None and indices and indices[-1] >= args.count:
        raise ConfigError(
            f"--frames {sel.text} selects frame {indices[-1]}, outside a dataset of "
            f"--count {args.count} frames (indices 0..{args.count - 1})"
        )
    if not indices:
        raise ConfigError(f"--frames {sel.text} selects no frame of the --count {args.count}")
    return tuple(indices)


def config_from_args(args: argparse.Namespace):
    """The :class:`studio.batch.BatchConfig` of parsed render arguments (raises
    :class:`frameio.errors.ConfigError` for flags that contradict each other)."""
    from frameio.errors import ConfigError
    from studio.batch import BatchConfig
    from studio.passes import RenderSettings
    from studio.passes_defaults import DEFAULTS

    if args.adaptive_threshold < 0:
        raise ConfigError(f"--adaptive-threshold {args.adaptive_threshold}: must be >= 0")
    _check_replay_flags(args)
    frames = frame_indices(args)
    settings = RenderSettings(
        samples=DEFAULTS["samples"] if args.samples is None else args.samples,
        adaptive_threshold=args.adaptive_threshold,
        denoise=not args.no_denoise,
        denoise_quality=args.denoise_quality,
        denoise_prefilter=args.denoise_prefilter,
        sampling_pattern=args.sampling_pattern,
        light_tree=args.light_tree == "on",
        max_bounces=args.max_bounces,
        diffuse_bounces=args.diffuse_bounces,
        glossy_bounces=args.glossy_bounces,
        transmission_bounces=args.transmission_bounces,
        device=args.device,
        threads=args.threads,
        view_transform=args.view_transform,
    )
    if not args.spec and (args.recipe is None or (args.count is None and frames is None)):
        raise ConfigError("--recipe and --count (or --frames) are required (unless --spec is given)")
    renderer = args.renderer or recipe_renderer(args.recipe)
    mitsuba = None
    if renderer == "mitsuba":
        from studio.mitsuba.renderer import MitsubaSettings, resolve_mitsuba_python

        spp = args.mitsuba_spp or args.samples or MITSUBA_SPP  # --samples maps when --mitsuba-spp is absent
        if args.mitsuba_spp and args.samples:
            print(
                f"dtof render: --mitsuba-spp {args.mitsuba_spp} sets the Mitsuba samples; --samples "
                f"{args.samples} (Cycles') is not used",
                file=sys.stderr,
            )
        mitsuba = MitsubaSettings(
            python=resolve_mitsuba_python(args.mitsuba_python),
            variant=args.mitsuba_variant,
            spp=spp,
            denoise_quality=args.mitsuba_denoise,
            max_depth=args.max_bounces + 2,  # Cycles 0 bounces = Mitsuba max_depth 2 (direct light)
        )
    return BatchConfig(
        recipe_path=args.recipe,
        out_dir=args.out,
        count=args.count or (frames[-1] + 1 if frames else 1),
        seed=args.seed,
        start=args.start or 0,
        frames=frames,
        shard=args.shard,
        width=args.width,
        height=args.height,
        render=settings,
        export_mitsuba=not args.no_mitsuba,
        bake_px=args.bake_px,
        bump=args.bump,
        quiet=not args.verbose,
        renderer=renderer,
        mitsuba=mitsuba,
    )


def recipe_renderer(recipe_path) -> str:
    """The ``[recipe] renderer`` of the recipe file (validated, errors name the file and key);
    ``"cycles"`` without a recipe (``--spec`` replays: give ``--renderer`` to choose)."""
    if not recipe_path:
        return "cycles"
    from scenes.recipe import load_recipe

    return load_recipe(recipe_path).get("recipe", "renderer")


def _check_replay_flags(args) -> None:
    """With ``--spec``, flags that only choose sampled frames are refused, never ignored (``--width``,
    ``--height``, ``--shard`` and ``--frames`` apply to the replayed specs)."""
    from frameio.errors import ConfigError

    if not args.spec:
        return
    given = [
        f"--{name} {value}"
        for name, value in (("count", args.count), ("start", args.start))
        if value is not None
    ]
    if args.seed:
        given.append(f"--seed {args.seed}")
    if given:
        raise ConfigError(
            f"{', '.join(given)}: not used with --spec (each spec renders to its own index with its "
            "own seed); drop them, or use --frames/--shard to choose among the specs"
        )


def render_args(**values) -> argparse.Namespace:
    """The parsed arguments of a render with every flag at its default except ``values`` (flag
    names with ``_``, values as parsed: e.g. ``render_args(recipe="scenes/tabletop.toml",
    count=4, out="renders/x", samples=16)``), for :func:`config_from_args` and :func:`run` without
    a command line. Raises ``TypeError`` for a name that is no flag."""
    parser = argparse.ArgumentParser(add_help=False)
    add_arguments(parser)
    defaults = {a.dest: a.default for a in parser._actions}
    unknown = sorted(set(values) - set(defaults))
    if unknown:
        raise TypeError(f"render_args: no render option {', '.join(unknown)}")
    return argparse.Namespace(**{**defaults, **values})


def render(args: argparse.Namespace) -> dict:
    """Render the batch of ``args`` in this process (:func:`studio.batch.run_batch`; imports bpy);
    returns its counts (``ok``, ``failed``, ``skipped``, ``busy``)."""
    from studio.batch import run_batch

    return run_batch(config_from_args(args), spec_paths=args.spec)


def run(args: argparse.Namespace) -> int:
    """:func:`render`; 1 when some frames failed, else 0 (the exit status of a render command).
    Errors are raised (the caller's error path: ``frameio.command.run_guarded``)."""
    return 1 if render(args)["failed"] else 0
