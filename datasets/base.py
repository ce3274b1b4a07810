"""The machinery every dataset importer shares: frame records, checks, atomic frame folders,
resumable import.

A format module describes a published dataset layout with two functions:

- ``scan(src, split, options) -> list[SourceFrame]``: find every frame of the split in the
  source folder; raises :class:`LayoutError` (naming the missing file or folder and the expected
  layout) before anything is written.
- ``load(source_frame) -> FrameData``: decode one frame into arrays in our units (metres, planar
  z-depth, OpenCV intrinsics); raises :class:`LayoutError` naming the file at fault.

and ends with ``FORMAT = importer_format(__name__, title=..., layout=..., ...)``, which binds its
``NAME``, ``scan`` and ``load``; the ``options`` it declares (its ``OPTIONS``) are the only keys
:func:`plan_import` accepts for it. A benchmark format declares its published valid depth range
as a :class:`DepthRange` (``VALID_RANGE``).

:func:`plan_import` sorts the frames by their source id (so frame ``NNNNNN`` is always the same
source frame) and leaves out frames already finished in the output; :func:`import_frames` writes
the others, in this process (:func:`import_dataset` does both; ``dtof import --workers N`` hands the
planned frames to :mod:`farm` workers instead). Each frame folder is written under
``.NNNNNN.tmp-<pid>/`` and renamed when complete, so a killed or failed import never leaves a
folder that looks finished (``docs/format.md``); each frame is claimed first (``frameio.claim_frame``),
so two imports into one folder share its frames as renders do.

The machinery lives by concept in :mod:`datasets.records` (frame records, readers, checks),
:mod:`datasets.options` (format options), :mod:`datasets.writing` (claimed, atomic frame writes,
the manifest) and :mod:`datasets.resume` (plan, source fingerprint, versions); every name is
importable from here, as the format modules do.
"""

from __future__ import annotations

import dataclasses
import os
import time
from pathlib import Path

# The import machinery lives in four modules by concept; every name callers use is importable here.
from datasets.options import (  # noqa: F401
    DEPTH_RANGE_OPTIONS,
    DepthRange,
    _OptionsRead,
    check_options,
    depth_in_range,
    option_choice,
    option_depth_range,
    option_intrinsics,
)
from datasets.records import (  # noqa: F401
    IMPORTER_VERSION,
    DatasetFormat,
    FrameData,
    LayoutError,
    SourceFrame,
    _check_frame,
    check_depth_array,
    find_root,
    format_version,
    frame_files,
    importer_format,
    layout_error,
    listed_path,
    native_input,
    png_depth_m,
    ray_to_z,
    read_h5,
    read_image,
    read_matrix_text,
    read_npy,
    read_number_rows,
    read_pfm,
    read_png_layers,
    read_png_u16,
    read_rgb_and_depth,
    read_split_listing,
    read_text,
    require_dir,
    require_file,
    sparse_from_points,
    sparse_png_input,
)
from datasets.resume import (  # noqa: F401
    ImportPlan,
    _check_resume,
    _check_version,
    _finished_as,
    plan_import,
    source_fingerprint,
)
from datasets.writing import FramesWritten, _import_one, import_frames, write_frame  # noqa: F401
from frameio import atomic_write_text


@dataclasses.dataclass
class ImportResult:
    """What :func:`import_dataset` did."""

    out_dir: Path
    n_frames: int
    """Frames of the source split (all finished in ``out_dir`` after a successful run)."""
    written: int
    """Frames written by this run."""
    skipped: int
    """Frames already finished by an earlier run."""
    seconds: float
    left: int = 0
    """Frames another live process (a second ``dtof import`` into this folder) held: left to it."""


def import_dataset(
    fmt: DatasetFormat | str,
    src: str | os.PathLike,
    out_dir: str | os.PathLike,
    *,
    progress: bool = False,
    **plan_args,
) -> ImportResult:
    """Import ``src`` (a dataset in the published layout of ``fmt``, a format or its registry
    name) into frame folders under ``out_dir``, in this process: :func:`plan_import` (``plan_args``
    are its keyword arguments: ``split``, ``options``, ``limit``), then :func:`import_frames` (the first
    error stops the run).

    Resumable (finished frames are skipped), deterministic (frame ``NNNNNN`` is the N-th source
    frame in sorted id order). ``options`` are format specific (``docs/datasets.md``), e.g.
    ``{"intrinsics": "fx,fy,cx,cy"}`` for the raw formats. Parallel and cluster imports are
    ``dtof import --workers N`` / ``--engine ray``: the command line plans here and hands the
    frames to :mod:`farm` (``farm.import_job``), whose workers call :func:`import_frames`.
    """
    t0 = time.perf_counter()
    plan = plan_import(fmt, src, out_dir, **plan_args)
    done = import_frames(plan.format, plan.out_dir, plan.todo, plan.src_root, progress=progress)
    seconds = time.perf_counter() - t0
    return ImportResult(plan.out_dir, plan.n_frames, done.written, plan.skipped, seconds, len(done.left))


__all__ = [
    "DatasetFormat",
    "FrameData",
    "ImportPlan",
    "ImportResult",
    "LayoutError",
    "SourceFrame",
    "atomic_write_text",
    "import_dataset",
    "import_frames",
    "plan_import",
]
