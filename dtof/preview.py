"""``dtof preview renders/NAME``: a contact sheet PNG and a small HTML index of a dataset
(library: :func:`sensors.preview.make_preview`, which adds the ``--sensor``/``--augment`` panels;
the drawing and the default panels are :mod:`viz.preview`).

Writes ``contact_sheet.png``, ``NNNNNN.png`` (one row per frame) and ``index.html`` into
``<dataset>/preview/`` (``preview_sensor-PRESET/``, ``preview_augment-PRESET/`` for those variants,
so that they do not overwrite each other), or into ``--out``. A panel whose map the frame lacks
(an imported frame has no normals) says so instead.
"""

from __future__ import annotations

import argparse

from dtof._args import FRAMES_HELP, frames_type


def add_arguments(parser: argparse.ArgumentParser) -> None:
    from viz.preview import DEFAULT_PANELS

    panels = ",".join(DEFAULT_PANELS)
    parser.add_argument("dataset", help="dataset folder, e.g. renders/NAME")
    parser.add_argument(
        "--out",
        help="output folder (default DATASET/preview, DATASET/preview_sensor-PRESET with --sensor, "
        "DATASET/preview_augment-PRESET with --augment)",
    )
    parser.add_argument("--frames", type=frames_type, metavar="SEL", help=f"{FRAMES_HELP} (default all)")
    parser.add_argument("--max-frames", type=int, default=16, help="at most this many frames (default 16)")
    parser.add_argument("--width", type=int, default=320, help="panel width in pixels (default 320)")
    parser.add_argument("--panels", default=panels, help=f"comma-separated panel kinds (default {panels})")
    parser.add_argument(
        "--sensor",
        default=None,
        metavar="PRESET",
        help="add the `dtof simulate` output dtof/PRESET.npz: sparse depth over the RGB and "
        "a few zone histograms with their detected peaks",
    )
    parser.add_argument(
        "--augment",
        default=None,
        metavar="PRESET",
        help="add image-space simulator panels: samples of the flash, sub-VGA and rotating "
        "families and of PRESET (e.g. paper_train) on each frame",
    )


def run(args) -> int:
    from sensors.preview import make_preview

    path = make_preview(
        args.dataset,
        args.out,
        tuple(p for p in args.panels.split(",") if p),
        max_frames=args.max_frames,
        width=args.width,
        frames=args.frames,
        sensor=args.sensor,
        augment=args.augment,
    )
    print(f"wrote {path} and {path.parent / 'index.html'}")
    return 0
