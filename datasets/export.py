"""Our frames out, in the layouts other depth-completion code reads: the machinery every exporter
shares (``dtof export FORMAT SRC --out DIR``; formats in ``docs/datasets.md``).

A format module (``datasets/<format>.py``, beside its importer) defines ``EXPORT``, an
:class:`ExportFormat` (``exporter_format(__name__, title=..., layout=..., ...)`` binds its
``NAME`` and its ``export_assign``, ``export_write`` and ``export_finish``) with three functions:

- ``assign(frames, settings) -> list[dict]``: from every frame's camera (:class:`FrameInfo`, read
  before anything is written) the JSON-able target of each frame: its split, its group (a KITTI
  drive, a VOID sequence), the file names it gets. Raises :class:`ExportError` when the layout
  cannot hold the frames (e.g. one TUM sequence, two cameras).
- ``write(files, frame, target, settings)``: write one frame's files through ``files`` (a
  :class:`FileSet`: every file atomic, removed again if the frame fails).
- ``finish(files, targets, records, settings)``: once every frame is done, write what the layout
  keeps per dataset or per group: split lists, index files, per-drive calibration.

:func:`plan_export` checks everything before the first byte is written (the format, the source
folder, every frame's camera and sparse input, whether the output holds another export), writes
the export's own metadata ``dtof_export.json`` and leaves out the frames already done;
:func:`export_frames` writes frames in this process (a ``farm`` worker runs the same function on
its share); :func:`finish_export` writes the per-dataset files. :func:`export_dataset` does all
three. A frame is done when its record ``.dtof_export/NNNNNN.json`` exists (written last), so a
killed export resumes where it stopped; loaders see a complete export once the list files exist.

Inputs (``settings``): ``sparse`` feeds a format's sparse-depth field (KITTI's ``velodyne_raw``,
VOID's ``sparse_depth``): ``dtof/<preset>`` is the frames' own measurement (``dtof simulate``, or
``dtof/native`` of an imported dataset) or ``pattern:<P>`` an image-space pattern drawn from the
ground truth by the code of ``dtof sparsify`` (frame ``i`` gets seed ``seed + i``). ``zones``
feeds zone records (ZJUL5's ``hist_data``, ``fr``, ``mask``) from a flash zone sensor's
measurement. A format that cannot hold an input given to it refuses it by name.
"""

from __future__ import annotations

import dataclasses
import math
import os
import sys
import time
from collections.abc import Callable, Iterable
from pathlib import Path

import numpy as np

from frameio import (
    FrameError,
    atomic_write,
    atomic_write_text,
    ensure_dir,
    frame_name,
    load_frame,
    read_camera,
    read_json,
    read_measurement,
    select_frames,
    sensor_path,
    write_json,
    write_png16,
    write_rgb,
)
from frameio.camera import refuse_distorted
from frameio.errors import ConfigError

EXPORTER_VERSION = 1
"""Bumped when an exporter writes different bytes for the same frames."""
METADATA = "dtof_export.json"
"""The export's own metadata file, at the top of the output folder."""
STATE_DIR = ".dtof_export"
"""Hidden folder of per-frame records (``NNNNNN.json``) and the export's ``manifest.jsonl``."""
INPUTS = ("sparse", "zones")
FLAGS = {"sparse": "--sparse", "zones": "--zones"}
WHAT = {
    "sparse": "a sparse depth image",
    "zones": "zone records (hist_data / fr / mask of a flash zone sensor)",
}
TIMESTAMP_BASE_S = 1_000_000_000.0
"""Timestamps of layouts that name frames by time (TUM, VOID): ``base + index / fps`` seconds, so
that every name has the same number of digits and sorts in frame order."""


class ExportError(FrameError):
    """An export that cannot be made as asked; names the frame, file or option at fault."""


# --------------------------------------------------------------------------- descriptions


@dataclasses.dataclass(frozen=True)
class FrameInfo:
    """One source frame as the planner sees it: its camera, no pixels."""

    index: int
    folder: str
    K: np.ndarray
    width: int
    height: int
    world_from_camera: np.ndarray


@dataclasses.dataclass
class ExportFrame:
    """One frame, decoded, as a format's ``write`` gets it."""

    index: int
    folder: Path
    rgb: np.ndarray
    """HxWx3 uint8 sRGB."""
    z_depth: np.ndarray
    """HxW float32 planar depth in metres, 0 where there is no valid ground truth."""
    K: np.ndarray
    world_from_camera: np.ndarray
    sparse: np.ndarray | None = None
    """HxW float32 sparse z-depth in metres (0 = none), when a sparse input was given."""
    zones: dict | None = None
    """The zone sensor's measurement (:func:`frameio.read_measurement`), when zones were given."""
    zones_path: Path | None = None


@dataclasses.dataclass(frozen=True)
class ExportFormat:
    """A published layout that ``dtof export`` writes."""

    name: str
    """Registry name (``dtof export NAME``; ``-`` and ``_`` are the same)."""
    title: str
    """Which loaders read it, one line."""
    layout: str
    """The layout written, one line."""
    assign: Callable[[list[FrameInfo], dict], list[dict]]
    write: Callable[[FileSet, ExportFrame, dict, dict], dict | None]
    finish: Callable[[FileSet, list[dict], list[dict], dict], None]
    holds: tuple[str, ...] = ()
    """Inputs the layout has a field for (``sparse``, ``zones``)."""
    needs: tuple[str, ...] = ()
    """Inputs it cannot be written without."""
    eval_split: str | None = None
    """Name of the evaluation split (``val``, ``test``); None = the layout has no splits."""
    eval_fraction: float = 0.0
    """Default share of the frames (the last ones) that go to the evaluation split."""
    options: dict = dataclasses.field(default_factory=dict)
    """Format options: key -> what it means (``--option KEY=VALUE``)."""


def exporter_format(module: str, title: str, layout: str, **declared) -> ExportFormat:
    """The :class:`ExportFormat` of the format module ``module`` (its ``__name__``, at the end of
    the module): ``name`` is the module's ``NAME``, ``assign``, ``write`` and ``finish`` its
    functions ``export_assign``, ``export_write`` and ``export_finish``, the contract every
    exporting module keeps; ``title``, ``layout`` and the other fields (``holds``, ``needs``,
    ``eval_split``, ``eval_fraction``, ``options``) as declared."""
    mod = sys.modules[module]
    return ExportFormat(
        name=mod.NAME,
        title=title,
        layout=layout,
        assign=mod.export_assign,
        write=mod.export_write,
        finish=mod.export_finish,
        **declared,
    )


# --------------------------------------------------------------------------- writing files


class FileSet:
    """Files of one frame (or of the finishing step) under ``root``, each written atomically;
    :meth:`discard` removes the ones written so far (a frame that failed half-way)."""

    def __init__(self, root: str | os.PathLike):
        self.root = Path(root)
        self.written: list[str] = []

    def path(self, rel: str) -> Path:
        return self.root / rel

    def _done(self, rel: str) -> str:
        self.written.append(rel)
        return rel

    def rgb_png(self, rel: str, rgb: np.ndarray) -> str:
        """8-bit RGB PNG."""
        write_rgb(self.path(rel), rgb)
        return self._done(rel)

    def png16(self, rel: str, array: np.ndarray) -> str:
        """16-bit greyscale PNG of an HxW uint16 array."""
        write_png16(self.path(rel), array)
        return self._done(rel)

    def text(self, rel: str, text: str) -> str:
        atomic_write_text(self.path(rel), text)
        return self._done(rel)

    def json(self, rel: str, obj) -> str:
        write_json(self.path(rel), obj)
        return self._done(rel)

    def h5(self, rel: str, datasets: dict[str, np.ndarray]) -> str:
        """An HDF5 file holding exactly ``datasets`` (name -> array, stored with the array's dtype
        and shape, uncompressed), written under a temporary name and renamed."""
        import h5py

        def write(tmp: str) -> None:
            with h5py.File(tmp, "w") as f:
                for key, value in datasets.items():
                    f.create_dataset(key, data=np.asarray(value))

        atomic_write(self.path(rel), write)
        return self._done(rel)

    def discard(self) -> None:
        for rel in self.written:
            try:
                self.path(rel).unlink()
            except FileNotFoundError:
                pass
        self.written.clear()


def encode_depth_png(z: np.ndarray, units_per_m: float) -> tuple[np.ndarray, int]:
    """``round(z * units_per_m)`` as HxW uint16, 0 = none; returns it and the number of valid
    pixels that do not fit (beyond 65535 units, or rounding to 0) and are written as none."""
    z = np.asarray(z, dtype=np.float64)
    valid = np.isfinite(z) & (z > 0)
    q = np.round(np.where(valid, z, 0.0) * units_per_m)
    bad = valid & ((q > 65535) | (q < 1))
    q[~valid | bad] = 0
    return q.astype(np.uint16), int(np.count_nonzero(bad))


def float_text(x: float) -> str:
    """The shortest text that reads back as the same float64 (``repr``)."""
    return repr(float(x))


def matrix_text(M: np.ndarray) -> str:
    """``numpy.savetxt`` text of a matrix (``%.18e``, one row per line): exact in float64."""
    return "".join(" ".join(f"{v:.18e}" for v in row) + "\n" for row in np.atleast_2d(M))


def frame_timestamp(index: int, fps: float) -> float:
    """Seconds of frame ``index`` in layouts that name frames by time (:data:`TIMESTAMP_BASE_S`)."""
    return TIMESTAMP_BASE_S + index / float(fps)


def rotation_to_quaternion(R: np.ndarray) -> np.ndarray:
    """Unit quaternion ``(qx, qy, qz, qw)``, ``qw >= 0``, of a 3x3 rotation (Shepperd's method)."""
    R = np.asarray(R, dtype=np.float64)
    t = np.trace(R)
    if t > 0:
        s = 2.0 * math.sqrt(t + 1.0)
        q = [(R[2, 1] - R[1, 2]) / s, (R[0, 2] - R[2, 0]) / s, (R[1, 0] - R[0, 1]) / s, 0.25 * s]
    elif R[0, 0] > R[1, 1] and R[0, 0] > R[2, 2]:
        s = 2.0 * math.sqrt(1.0 + R[0, 0] - R[1, 1] - R[2, 2])
        q = [0.25 * s, (R[0, 1] + R[1, 0]) / s, (R[0, 2] + R[2, 0]) / s, (R[2, 1] - R[1, 2]) / s]
    elif R[1, 1] > R[2, 2]:
        s = 2.0 * math.sqrt(1.0 + R[1, 1] - R[0, 0] - R[2, 2])
        q = [(R[0, 1] + R[1, 0]) / s, 0.25 * s, (R[1, 2] + R[2, 1]) / s, (R[0, 2] - R[2, 0]) / s]
    else:
        s = 2.0 * math.sqrt(1.0 + R[2, 2] - R[0, 0] - R[1, 1])
        q = [(R[0, 2] + R[2, 0]) / s, (R[1, 2] + R[2, 1]) / s, 0.25 * s, (R[1, 0] - R[0, 1]) / s]
    q = np.array(q)
    q /= np.linalg.norm(q)
    return -q if q[3] < 0 else q


def check_rigid(info: FrameInfo, fmt: str) -> None:
    """Refuse a camera pose that is not a rotation plus a translation (a layout storing poses as
    quaternions or [R|t] would silently change it)."""
    M = info.world_from_camera
    R = M[:3, :3]
    if (
        not np.allclose(R.T @ R, np.eye(3), atol=1e-6)
        or abs(np.linalg.det(R) - 1.0) > 1e-6
        or not np.allclose(M[3], [0, 0, 0, 1])
    ):
        raise ExportError(
            f"{Path(info.folder) / 'camera.json'}: world_from_camera is not a rigid transform; "
            f"{fmt} stores camera poses as rotation + translation"
        )


def camera_key(info: FrameInfo) -> tuple:
    """Frames with equal keys share one camera (K and image size)."""
    return (info.width, info.height, *np.asarray(info.K, np.float64).ravel().tolist())


def split_frames(infos: list[FrameInfo], settings: dict, eval_split: str | None) -> list[str | None]:
    """The split of each frame: the last ``round(eval_fraction * N)`` frames (in frame order) are
    the evaluation split, the others ``train``; None for layouts without splits."""
    if eval_split is None:
        return [None] * len(infos)
    n = len(infos)
    n_eval = int(round(float(settings["eval_fraction"]) * n))
    return ["train"] * (n - n_eval) + [eval_split] * n_eval


def group_by_camera(infos: list[FrameInfo], splits: list[str | None]) -> list[int]:
    """A group number per frame: frames of one split with one camera share a group, numbered in
    order of their first frame (a KITTI drive's calibration, a VOID sequence's K.txt)."""
    groups: dict[tuple, int] = {}
    out = []
    for info, split in zip(infos, splits):
        key = (split, camera_key(info))
        out.append(groups.setdefault(key, len(groups)))
    return out


# --------------------------------------------------------------------------- inputs


def parse_input(kind: str, text: str | None, seed: int = 0) -> dict | None:
    """``--sparse`` / ``--zones`` text -> its setting: ``{"kind": "measurement", "preset": P}``
    for ``dtof/<preset>``, ``{"kind": "pattern", "pattern": P, "seed": seed}`` for
    ``pattern:<P>`` (sparse only); None when not given."""
    if text is None:
        return None
    flag = FLAGS[kind]
    if text.startswith("dtof/"):
        preset = text[len("dtof/") :]
        if preset.endswith(".npz"):
            preset = preset[: -len(".npz")]
        try:
            sensor_path(".", preset)
        except ValueError:
            raise ConfigError(f"{flag} {text!r}: dtof/<preset> needs a plain preset name") from None
        return {"kind": "measurement", "preset": preset, "source": f"dtof/{preset}.npz"}
    if text.startswith("pattern:") and kind == "sparse":
        pattern = text[len("pattern:") :]
        _check_pattern(pattern, flag)
        if isinstance(seed, bool) or not isinstance(seed, int) or seed < 0:
            raise ConfigError(f"--seed {seed!r}: must be a non-negative integer")
        return {"kind": "pattern", "pattern": pattern, "seed": int(seed), "source": f"pattern:{pattern}"}
    want = "dtof/<preset> or pattern:<P>" if kind == "sparse" else "dtof/<preset> (a flash zone sensor)"
    raise ConfigError(f"{flag} {text!r}: expected {want}")


def _check_pattern(pattern: str, flag: str) -> None:
    from sensors.imagespace import PIPELINE_PRESETS
    from sensors.protocols import parse_protocol

    if pattern in PIPELINE_PRESETS:
        return
    try:
        parse_protocol(pattern)
    except ValueError:
        raise ConfigError(
            f"{flag} pattern:{pattern}: unknown pattern; choose random500, spatial, degradation, holes, "
            f"sweep:N or a preset ({', '.join(PIPELINE_PRESETS)}) as for dtof sparsify"
        ) from None


def check_zone_measurement(m: dict, path: str | os.PathLike) -> tuple[int, int]:
    """The (rows, cols) zone grid of a flash zone sensor's measurement; :class:`ExportError`
    naming the file when it holds no zone records."""
    kind = (m.get("meta", {}).get("preset", {}) or {}).get("geometry", {}).get("kind")
    need = ("target_distance_m", "target_sigma_m", "target_status", "sensor_K", "camera_from_sensor")
    missing = [k for k in need if k not in m]
    if kind not in (None, "flash") or missing:
        what = f"a {kind} sensor" if kind else "no zone sensor"
        raise ExportError(
            f"{path}: {what} measurement"
            + (f" (keys {', '.join(missing)} missing)" if missing else "")
            + "; --zones needs a flash zone sensor's records (e.g. dtof simulate --sensor vl53l5cx_8x8)"
        )
    d = np.asarray(m["target_distance_m"])
    if d.ndim != 3:
        raise ExportError(f"{path}: key target_distance_m must be (rows, cols, targets), got {d.shape}")
    return int(d.shape[0]), int(d.shape[1])


def _available_presets(folder: Path) -> str:
    found = sorted(p.stem for p in (folder / "dtof").glob("*.npz")) if (folder / "dtof").is_dir() else []
    return ", ".join(f"dtof/{p}" for p in found) or "none"


def _check_inputs(fmt: ExportFormat, settings: dict, folders: list[Path]) -> None:
    for kind in INPUTS:
        given = settings.get(kind)
        if given is not None and kind not in fmt.holds:
            holds = " and ".join(WHAT[k] for k in fmt.holds) or "no sensor input"
            raise ConfigError(
                f"{FLAGS[kind]} {given['source']}: {fmt.name} cannot hold {WHAT[kind]}; "
                f"the layout holds {holds}"
            )
        if given is None and kind in fmt.needs:
            raise ConfigError(
                f"{fmt.name} needs {WHAT[kind]}: give {FLAGS[kind]} dtof/<preset>"
                + (" or pattern:<P>" if kind == "sparse" else "")
                + f" (measurements in {folders[0]}: {_available_presets(folders[0])})"
            )
        if given is not None and given["kind"] == "measurement":
            for folder in folders:
                path = sensor_path(folder, given["preset"])
                if not path.is_file():
                    raise ExportError(
                        f"{path}: not found; {FLAGS[kind]} dtof/{given['preset']} needs it in every frame "
                        f"(this frame has {_available_presets(folder)}; "
                        f"dtof simulate --sensor {given['preset']})"
                    )
    zones = settings.get("zones")
    if zones is not None:
        path = sensor_path(folders[0], zones["preset"])
        check_zone_measurement(read_measurement(path), path)


# --------------------------------------------------------------------------- plan


@dataclasses.dataclass
class ExportPlan:
    """What :func:`plan_export` prepared: the frames still to write and where."""

    format: str
    src: Path
    out: Path
    settings: dict
    targets: list[dict]
    """Every selected frame's target (``index``, ``split``, file names, ...), in frame order."""
    todo: list[int]
    """Indices of the frames not done yet."""
    skipped: int

    @property
    def state_dir(self) -> Path:
        return self.out / STATE_DIR

    def task_records(self) -> dict[int, dict]:
        """index -> target, for the frames still to do (what a farm task is handed)."""
        by_index = {t["index"]: t for t in self.targets}
        return {i: by_index[i] for i in self.todo}


@dataclasses.dataclass
class ExportResult:
    """What :func:`export_dataset` / :func:`finish_export` did."""

    out_dir: Path
    n_frames: int
    written: int
    skipped: int
    seconds: float
    summary: dict


def record_path(out: str | os.PathLike, index: int) -> Path:
    """``OUT/.dtof_export/NNNNNN.json``: written last, so its presence means frame done."""
    return Path(out) / STATE_DIR / f"{frame_name(index)}.json"


def _check_out(out: Path, record: dict, src: Path) -> None:
    """Refuse an output folder that holds another export, other files or the source itself."""
    if out.exists() and not out.is_dir():
        raise ExportError(f"{out}: is a file; --out must be a folder")
    if out.resolve() == src.resolve():
        raise ExportError(f"{out}: is the source dataset; give another --out")
    meta = out / METADATA
    if meta.is_file():
        old = read_json(meta)
        for key in ("format", "source", "frames", "settings", "exporter_version"):
            if old.get(key) != record[key]:
                raise ExportError(
                    f"{meta}: this folder holds an export with another {key} "
                    f"({str(old.get(key))[:80]!r}, asked {str(record[key])[:80]!r}); use another --out"
                )
        return
    if out.is_dir():
        others = sorted(p.name for p in out.iterdir())
        if others:
            raise ExportError(
                f"{out}: holds {', '.join(others[:5])}{' ...' if len(others) > 5 else ''} but no {METADATA}: "
                "not an export of these frames; give an empty or new --out"
            )


def _settings(fmt: ExportFormat, sparse, zones, eval_fraction, seed, options) -> dict:
    from datasets.base import check_options

    if eval_fraction is not None and fmt.eval_split is None:
        raise ConfigError(f"--eval-fraction {eval_fraction}: {fmt.name} has no splits")
    f = fmt.eval_fraction if eval_fraction is None else eval_fraction
    if isinstance(f, bool) or not isinstance(f, int | float) or not 0.0 <= float(f) <= 1.0:
        raise ConfigError(f"--eval-fraction {f!r}: must be a number in 0..1")
    options = dict(check_options(fmt.name, dict(options or {}), fmt.options))
    return {
        "sparse": parse_input("sparse", sparse, seed),
        "zones": parse_input("zones", zones, seed),
        "eval_fraction": float(f) if fmt.eval_split else None,
        "options": options,
    }


def plan_export(
    fmt: ExportFormat | str,
    src: str | os.PathLike,
    out_dir: str | os.PathLike,
    sparse: str | None = None,
    zones: str | None = None,
    eval_fraction: float | None = None,
    seed: int = 0,
    options: dict | None = None,
    frames=None,
) -> ExportPlan:
    """Check the export of dataset ``src`` (frame folders) to ``out_dir`` in layout ``fmt`` and
    prepare the folder; writes no frame. Every refusal happens here, before anything is written:
    an unknown format or option, a source that is no dataset, a frame with lens distortion or
    without the sparse input asked for, an input the layout cannot hold, frames the layout cannot
    hold together, an output folder holding another export or other files. ``frames``: a frame
    selection (None = all)."""
    if isinstance(fmt, str):
        from datasets.registry import get_exporter

        fmt = get_exporter(fmt)
    src = Path(src)
    settings = _settings(fmt, sparse, zones, eval_fraction, seed, options)
    folders = select_frames(src, frames)
    infos = []
    for folder in folders:
        camera = read_camera(folder)
        refuse_distorted(camera, folder, f"{fmt.name} (a pinhole layout)")
        infos.append(
            FrameInfo(
                int(folder.name),
                str(folder.resolve()),
                camera.K,
                camera.width,
                camera.height,
                camera.world_from_camera,
            )
        )
    _check_inputs(fmt, settings, folders)
    targets = fmt.assign(infos, settings)
    for info, target in zip(infos, targets):
        target["index"] = info.index
        target["folder"] = info.folder
    out = Path(out_dir)
    record = {
        "format": fmt.name,
        "exporter_version": EXPORTER_VERSION,
        "source": str(src.resolve()),
        "frames": [i.index for i in infos],
        "settings": settings,
    }
    _check_out(out, record, src)
    ensure_dir(out)
    ensure_dir(out / STATE_DIR)
    if not (out / METADATA).is_file():
        write_json(
            out / METADATA,
            {
                **record,
                "title": fmt.title,
                "layout": fmt.layout,
                "inputs": _describe_inputs(fmt, settings),
                "targets": [{k: v for k, v in t.items() if k != "folder"} for t in targets],
                "complete": False,
            },
        )
    _remove_stale_temps(out)
    todo = [t["index"] for t in targets if not record_path(out, t["index"]).is_file()]
    return ExportPlan(fmt.name, src, out, settings, targets, todo, len(targets) - len(todo))


def _describe_inputs(fmt: ExportFormat, settings: dict) -> dict:
    """Which source feeds which field, for the metadata file."""
    out = {"rgb": "rgb.png", "depth": "z_depth.exr where mask.png is set (planar metres)"}
    for kind in INPUTS:
        s = settings.get(kind)
        if s is None:
            continue
        if s["kind"] == "measurement":
            out[kind] = f"{s['source']} ({'key depth' if kind == 'sparse' else 'target_* zone records'})"
        else:
            out[kind] = (
                f"{s['source']} from z_depth (sensors.sparsify.sparsify, seed {s['seed']} + frame index)"
            )
    return out


def _remove_stale_temps(out: Path) -> None:
    """Temporary files of atomic writes a killed run left (``.<name>.tmp-*``)."""
    for root, _dirs, files in os.walk(out):
        for name in files:
            if name.startswith(".") and ".tmp-" in name:
                try:
                    os.unlink(os.path.join(root, name))
                except FileNotFoundError:
                    pass


# --------------------------------------------------------------------------- frames


def _load(target: dict, settings: dict) -> ExportFrame:
    folder = Path(target["folder"])
    f = load_frame(folder, ("rgb", "z_depth", "mask"))
    z = np.where(f.mask, f.z_depth, 0.0).astype(np.float32)
    frame = ExportFrame(target["index"], folder, f.rgb, z, f.K, f.world_from_camera)
    hw = (f.height, f.width)
    sparse = settings.get("sparse")
    if sparse is not None:
        if sparse["kind"] == "measurement":
            frame.sparse = read_measurement(sensor_path(folder, sparse["preset"]), hw)["depth"]
        else:
            from sensors.sparsify import sparsify

            frame.sparse = sparsify(z, f.K, sparse["pattern"], sparse["seed"] + frame.index).astype(
                np.float32
            )
    zones = settings.get("zones")
    if zones is not None:
        path = sensor_path(folder, zones["preset"])
        frame.zones = read_measurement(path, hw)
        frame.zones_path = path
        check_zone_measurement(frame.zones, path)
    return frame


def _export_one(fmt: ExportFormat, out: Path, target: dict, settings: dict) -> dict:
    t0 = time.perf_counter()
    frame = _load(target, settings)
    t1 = time.perf_counter()
    files = FileSet(out)
    try:
        facts = fmt.write(files, frame, target, settings) or {}
        record = {
            "frame": frame_name(frame.index),
            "index": frame.index,
            "status": "ok",
            "split": target.get("split"),
            "files": list(files.written),
            **facts,
            "timings_s": {"load": round(t1 - t0, 4), "write": round(time.perf_counter() - t1, 4)},
        }
        write_json(record_path(out, frame.index), record)
    except BaseException:
        files.discard()
        raise
    return record


def _read_metadata(out: Path) -> dict:
    path = out / METADATA
    if not path.is_file():
        raise ExportError(f"{path}: not found; {out} is not an export folder (run dtof export to plan it)")
    return read_json(path)


def export_frames(
    out_dir: str | os.PathLike,
    targets: Iterable[dict],
    progress: bool = False,
    keep_going: bool = False,
) -> tuple[int, dict[int, str]]:
    """Write the frames ``targets`` (from the plan) of the export planned in ``out_dir`` in this
    process, in order; returns ``(written, failed)``. The first error is raised unless
    ``keep_going`` (a farm task): then ``failed`` maps each failed index to its message. A failed
    frame leaves no file behind."""
    from datasets.registry import get_exporter

    out = Path(out_dir)
    meta = _read_metadata(out)
    fmt = get_exporter(meta["format"])
    targets = list(targets)
    bar = None
    if progress:
        from tqdm import tqdm

        bar = tqdm(total=len(targets), desc=f"export {fmt.name}", unit="frame", dynamic_ncols=True)
    written, failed = 0, {}
    try:
        for target in targets:
            try:
                _export_one(fmt, out, target, meta["settings"])
                written += 1
            except Exception as exc:
                if not keep_going:
                    raise
                failed[int(target["index"])] = f"{type(exc).__name__}: {exc}"
            if bar:
                bar.update()
    finally:
        if bar:
            bar.close()
    return written, failed


def finish_export(out_dir: str | os.PathLike) -> ExportResult:
    """Once every frame of the export in ``out_dir`` is done: write the layout's per-dataset files
    (split lists, indices, per-group calibration) and the summary in ``dtof_export.json``."""
    from datasets.registry import get_exporter

    t0 = time.perf_counter()
    out = Path(out_dir)
    meta = _read_metadata(out)
    fmt = get_exporter(meta["format"])
    targets = meta["targets"]
    missing = [t["index"] for t in targets if not record_path(out, t["index"]).is_file()]
    if missing:
        raise ExportError(
            f"{out}: frames {', '.join(frame_name(i) for i in missing[:10])} are not exported yet; "
            "rerun the same dtof export to finish"
        )
    records = [read_json(record_path(out, t["index"])) for t in targets]
    files = FileSet(out)
    fmt.finish(files, targets, records, meta["settings"])
    summary = _summary(records, files.written)
    write_json(out / METADATA, {**meta, "complete": True, "summary": summary})
    return ExportResult(out, len(targets), 0, 0, time.perf_counter() - t0, summary)


def _summary(records: list[dict], index_files: list[str]) -> dict:
    splits: dict[str, int] = {}
    counts: dict[str, int] = {}
    for r in records:
        splits[str(r.get("split"))] = splits.get(str(r.get("split")), 0) + 1
        for k, v in (r.get("counts") or {}).items():
            counts[k] = counts.get(k, 0) + int(v)
    warnings = sorted({w for r in records for w in r.get("warnings", [])})
    return {
        "frames": len(records),
        "splits": splits,
        "counts": counts,
        "index_files": index_files,
        "warnings": warnings,
    }


def export_dataset(
    fmt: ExportFormat | str,
    src: str | os.PathLike,
    out_dir: str | os.PathLike,
    *,
    progress: bool = False,
    **plan_args,
) -> ExportResult:
    """Export the frame folders of ``src`` to ``out_dir`` in layout ``fmt``, in this process:
    :func:`plan_export` (``plan_args`` are its keyword arguments: ``sparse``, ``zones``,
    ``eval_fraction``, ``seed``, ``options``, ``frames``), :func:`export_frames`,
    :func:`finish_export`. Resumable (done frames are skipped), deterministic (the same frames give
    the same bytes). ``dtof export --workers N`` / ``--engine ray`` hands the planned frames to
    :mod:`farm` instead."""
    t0 = time.perf_counter()
    plan = plan_export(fmt, src, out_dir, **plan_args)
    records = plan.task_records()
    written, _ = export_frames(plan.out, [records[i] for i in plan.todo], progress=progress)
    r = finish_export(plan.out)
    return ExportResult(
        plan.out, len(plan.targets), written, plan.skipped, time.perf_counter() - t0, r.summary
    )


__all__ = [
    "EXPORTER_VERSION",
    "ExportError",
    "ExportFormat",
    "ExportFrame",
    "ExportPlan",
    "ExportResult",
    "FileSet",
    "FrameInfo",
    "METADATA",
    "STATE_DIR",
    "encode_depth_png",
    "export_dataset",
    "export_frames",
    "finish_export",
    "plan_export",
    "record_path",
]
