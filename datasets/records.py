"""Frame records, readers and checks of the dataset importers: what a format's ``scan`` returns
(:class:`SourceFrame`) and its ``load`` decodes (:class:`FrameData`), the format description
(:class:`DatasetFormat`), the small readers a format's ``load`` uses (errors name the file and the
expected layout: :class:`LayoutError`) and the check every decoded frame passes before it is written.
"""

from __future__ import annotations

import dataclasses
import json
import os
import sys
from collections.abc import Callable, Sequence
from pathlib import Path

import numpy as np

from datasets.options import DepthRange
from frameio import (
    FrameError,
    as_rgb,
    decode_image,
)

IMPORTER_VERSION = 1
"""The version every format's output starts at (:attr:`DatasetFormat.version`). Versions are per
format: a format's ``version`` is bumped when its output for the same source changes, and
``import.json``, ``spec.json`` and ``camera.json`` record it, so an output folder written by
another version of that format's importer is refused on resume (:func:`plan_import`) instead of
mixing old and new frames; the other formats' imports resume as before."""


class LayoutError(FrameError):
    """A source dataset that is not in its published layout or encoding; names the file."""


@dataclasses.dataclass
class SourceFrame:
    """One frame of a source dataset as found by a format's ``scan`` (picklable, no arrays)."""

    source_id: str
    """Stable id of the frame in the dataset (e.g. its relative path without suffix); frames are
    numbered in the sorted order of these ids."""
    files: dict[str, str]
    """Role (``rgb``, ``depth``, ``intrinsics``, ...) -> absolute path of the file."""
    meta: dict = dataclasses.field(default_factory=dict)
    """Whatever else ``load`` needs (JSON-able: an index into a container file, a K, a split)."""

    @classmethod
    def found(
        cls,
        fmt: str,
        source_id: str,
        files: dict[str, str | os.PathLike],
        meta: dict | None = None,
        of: str = "",
    ) -> SourceFrame:
        """The record of a frame whose ``files`` a ``scan`` built, each checked to exist first
        (:func:`frame_files`: the first missing one is a :class:`LayoutError` naming it)."""
        return cls(source_id, frame_files(fmt, files, of), dict(meta or {}))


@dataclasses.dataclass
class FrameData:
    """One decoded frame, in our units, before it is written."""

    rgb: np.ndarray
    """HxWx3 uint8 sRGB."""
    z_depth: np.ndarray
    """HxW float32 planar depth in metres; 0 (or NaN, inf, negative) = no value."""
    K: np.ndarray
    """3x3 intrinsics in pixels of this image, OpenCV convention, pixel centres at integers."""
    valid: np.ndarray | None = None
    """HxW bool: the ground truth is usable (False on sky, holes, invalid codes, outside a
    benchmark's range); never where ``z_depth`` holds no value. None: wherever it holds one."""
    world_from_camera: np.ndarray | None = None
    """4x4 camera-to-world (OpenCV axes, metres) when the dataset gives poses; None = identity."""
    native: dict | None = None
    """The real sensor's own sparse input: ``depth`` and ``confidence`` (HxW float32 at image
    resolution) plus the sensor's native records (written to ``dtof/native.npz``)."""
    extra: dict = dataclasses.field(default_factory=dict)
    """JSON-able facts for ``spec.json`` (depth encoding, scale, which conversions were made)."""
    depth_range: DepthRange | None = None
    """A benchmark's valid ground-truth range for this frame (``VALID_RANGE.of_frame(meta)``):
    :meth:`valid_mask` keeps only ``min_m < z < max_m`` and ``spec.json`` records it as
    ``valid_depth_range_m``. None: no range (every z > 0 counts)."""

    def valid_mask(self) -> np.ndarray:
        """HxW bool: where the ground truth is usable: only where ``z_depth`` holds a finite value
        > 0, there where ``valid`` says so (everywhere when ``valid`` is None) and inside
        ``depth_range`` when one is given. Read this, not ``valid``, which may be None."""
        z = np.asarray(self.z_depth)
        mask = np.isfinite(z) & (z > 0)
        if self.depth_range is not None:
            mask &= self.depth_range.mask(z)
        return mask if self.valid is None else mask & np.asarray(self.valid, dtype=bool)

    def spec_facts(self) -> dict:
        """The JSON-able facts ``spec.json`` records for this frame: ``extra``, plus
        ``valid_depth_range_m`` (``[min_m, max_m]``, max None = no cap) when a range is given."""
        if self.depth_range is None:
            return dict(self.extra)
        return {**self.extra, "valid_depth_range_m": self.depth_range.as_list()}


@dataclasses.dataclass(frozen=True)
class DatasetFormat:
    """A published dataset layout that ``dtof import`` reads."""

    name: str
    """Registry name (``dtof import NAME``)."""
    title: str
    """Dataset name and what the importer takes from it."""
    layout: str
    """The expected layout, one line, quoted in every layout error."""
    scan: Callable[[Path, str | None, dict], list[SourceFrame]]
    load: Callable[[SourceFrame], FrameData]
    splits: tuple[str, ...] = ()
    """Accepted ``--split`` values (the first is the default); empty = no splits."""
    options: dict[str, str] | None = None
    """The options the format reads: key -> what it means (``--option KEY=VALUE``,
    ``--intrinsics``); :func:`plan_import` refuses any other key before the scan
    (:func:`check_options`). None: the format's ``scan`` checks its own."""
    role: str = "benchmark"
    """``train``, ``benchmark`` or ``raw`` (real RGB-D sequences)."""
    changes: tuple[str, ...] = ()
    """One line per version after the first: what changed (quoted when a resume is refused). A
    format's output version is bumped by adding its line here (:attr:`version`)."""

    @property
    def version(self) -> int:
        """Version of this format's output (:data:`IMPORTER_VERSION`, 1, plus one per line of
        ``changes``): bumped when the frames written for the same source change."""
        return IMPORTER_VERSION + len(self.changes)


def importer_format(module: str, title: str, layout: str, **declared) -> DatasetFormat:
    """The :class:`DatasetFormat` of the format module ``module`` (its ``__name__``, at the end of
    the module): ``name`` is the module's ``NAME``, ``scan`` and ``load`` its functions of those
    names, the contract every format module keeps; ``title``, ``layout`` and the other fields
    (``splits``, ``options``, ``role``, ``changes``) as declared."""
    mod = sys.modules[module]
    return DatasetFormat(name=mod.NAME, title=title, layout=layout, scan=mod.scan, load=mod.load, **declared)


def format_version(fmt: DatasetFormat | str) -> int:
    """The output version of ``fmt`` (a format or its registry name)."""
    if isinstance(fmt, str):
        from datasets.registry import get_format

        fmt = get_format(fmt)
    return fmt.version


# --------------------------------------------------------------------------- small readers


def layout_error(fmt: DatasetFormat | str, path: str | os.PathLike, problem: str) -> LayoutError:
    """A :class:`LayoutError` naming ``path``, the problem and the format's expected layout."""
    if isinstance(fmt, str):
        from datasets.registry import get_format

        fmt = get_format(fmt)
    return LayoutError(f"{path}: {problem} (expected {fmt.name} layout: {fmt.layout})")


def listed_path(fmt: str, src: str | os.PathLike, listing: str | os.PathLike, name: str) -> Path:
    """``src / name`` for a path ``name`` read from the index file ``listing`` (``data.json``,
    ``rgb.txt``, ``rgbd.match``...): relative and inside ``src``. An absolute path or one that
    leaves the source (``..``) is a :class:`LayoutError` naming the index file and the entry: an
    index never points the importer outside the dataset it was given (symlinks the dataset itself
    holds are followed: that is how large datasets are spread over disks)."""
    if not isinstance(name, str) or not name.strip():
        raise layout_error(fmt, listing, f"entry {name!r}: expected a file path relative to {src}")
    if Path(name).is_absolute() or name.startswith(("/", "\\")) or (len(name) > 1 and name[1] == ":"):
        raise layout_error(
            fmt, listing, f"entry {name!r}: expected a path relative to {src}, found an absolute path"
        )
    parts = Path(os.path.normpath(name)).parts
    if parts[:1] == ("..",):
        raise layout_error(
            fmt, listing, f"entry {name!r}: expected a path inside {src}, found one outside it"
        )
    return Path(src) / os.path.normpath(name)


def read_split_listing(fmt: str, src: str | os.PathLike, listing: Path, split: str) -> list[Path]:
    """The files that the JSON split listing ``listing`` names for ``split``:
    ``{"<split>": [{"filename": "<path relative to src>"}, ...]}``, the form of NLSPN's ``nyu.json``
    and DELTAR's ``data.json``; each path checked by :func:`listed_path`. Another form is a
    :class:`LayoutError` naming the listing and the expected form."""
    try:
        names = [e["filename"] for e in json.loads(read_text(fmt, listing, "split listing"))[split]]
    except (json.JSONDecodeError, KeyError, TypeError) as exc:
        raise layout_error(fmt, listing, f'expected {{"{split}": [{{"filename": ...}}]}} ({exc})') from None
    return [listed_path(fmt, src, listing, n) for n in names]


def require_file(fmt: str, path: str | os.PathLike, what: str) -> Path:
    """``path`` as a Path; a :class:`LayoutError` naming it when it is not a file."""
    path = Path(path)
    if not path.is_file():
        raise layout_error(fmt, path, f"{what} not found")
    return path


def read_text(fmt: str, path: str | os.PathLike, what: str) -> str:
    """The text of file ``path`` (UTF-8): index files, lists, calibration and pose tables. A
    :class:`LayoutError` naming it when it is missing or not text (``UnicodeDecodeError`` is a
    ``ValueError`` no reader expects, which ended in a traceback)."""
    path = require_file(fmt, path, what)
    data = path.read_bytes()
    try:
        return data.decode("utf-8")
    except UnicodeDecodeError as exc:
        raise layout_error(
            fmt,
            path,
            f"{what} is not a text file (byte {data[exc.start]:#04x} at offset {exc.start} is not UTF-8)",
        ) from None


def read_number_rows(fmt: str, path: str | os.PathLike, columns: int, what: str) -> np.ndarray:
    """A table of whitespace-separated numbers, ``columns`` per line (``#`` comments and blank lines
    skipped), as (N, columns) float64; a line that is not that is a :class:`LayoutError` naming
    the file and the line."""
    rows = []
    for n, line in enumerate(read_text(fmt, path, what).splitlines(), 1):
        line = line.split("#", 1)[0].strip()
        if not line:
            continue
        try:
            row = [float(x) for x in line.split()]
        except ValueError:
            row = []
        if len(row) != columns:
            raise layout_error(fmt, path, f"{what} line {n}: expected {columns} numbers, found {line[:60]!r}")
        rows.append(row)
    return np.array(rows, dtype=np.float64).reshape(-1, columns)


def require_dir(fmt: str, path: str | os.PathLike, what: str) -> Path:
    """``path`` as a Path; a :class:`LayoutError` naming it when it is not a folder."""
    path = Path(path)
    if not path.is_dir():
        raise layout_error(fmt, path, f"{what} folder not found")
    return path


def find_root(fmt: str, src: Path, wrappers: Sequence[str], markers: Sequence[str]) -> Path:
    """The dataset root below ``src``: the first of ``src / w`` for ``w`` in ``wrappers`` (``""``
    = ``src`` itself, e.g. the folder an archive unpacks into) that holds one of the folders
    ``markers``. None does: a :class:`LayoutError` naming the first marker folder and where it looked."""
    for wrapper in wrappers:
        cand = src / wrapper if wrapper else src
        if any((cand / m).is_dir() for m in markers):
            return cand
    looked = ", ".join(f"{w}/" if w else "." for w in wrappers)
    want = " or ".join(f"{m}/" for m in markers)
    raise layout_error(fmt, src / markers[0], f"folder not found: no {want} in {looked}")


def frame_files(fmt: str, files: dict[str, str | os.PathLike], of: str = "") -> dict[str, str]:
    """A :class:`SourceFrame`'s ``files`` (role -> path as str) from the paths a ``scan`` built,
    each checked in order to be a file: the first missing one is a :class:`LayoutError` naming it,
    ``"<role> file <of> not found"`` (``of`` says whose, e.g. ``"for <image name>"``)."""
    for role, path in files.items():
        if not Path(path).is_file():
            raise layout_error(fmt, path, f"{role} file {of} not found" if of else f"{role} file not found")
    return {role: str(path) for role, path in files.items()}


def _decode_file(fmt: str, path: str | os.PathLike, what: str) -> tuple[Path, np.ndarray]:
    """``path`` (which must exist) and its decoded image; errors name the file."""
    path = require_file(fmt, path, what)
    try:
        return path, decode_image(path.read_bytes(), path)
    except FrameError:
        raise layout_error(fmt, path, f"{what} is not a readable image") from None


def read_image(fmt: str, path: str | os.PathLike, what: str = "image") -> np.ndarray:
    """An 8-bit colour image (PNG/JPEG/PPM) as HxWx3 uint8 RGB; errors name the file."""
    path, image = _decode_file(fmt, path, what)
    if image.dtype == np.uint16:
        image = (image // 257).astype(np.uint8)
    if image.dtype != np.uint8:
        raise layout_error(fmt, path, f"{what} must be an 8-bit image, got {image.dtype}")
    return as_rgb(image)


def read_png_u16(fmt: str, path: str | os.PathLike, what: str = "depth PNG") -> np.ndarray:
    """A single-channel uint16 PNG as HxW uint16; wrong dtype or channel count names the file."""
    path, image = _decode_file(fmt, path, what)
    if image.ndim != 2 or image.dtype != np.uint16:
        raise layout_error(
            fmt, path, f"{what} must be a single-channel 16-bit PNG, got {image.dtype} shape {image.shape}"
        )
    return image


def read_rgb_and_depth(
    fmt: str, src: SourceFrame, rgb_what: str = "RGB image", depth_what: str = "depth PNG", read_depth=None
) -> tuple[np.ndarray, np.ndarray]:
    """The colour image and the raw depth image of ``src`` (``files["rgb"]``, ``files["depth"]``),
    checked to be the same size. ``read_depth(path)`` reads the depth (default: a uint16 PNG)."""
    rgb = read_image(fmt, src.files["rgb"], rgb_what)
    raw = read_depth(src.files["depth"]) if read_depth else read_png_u16(fmt, src.files["depth"], depth_what)
    if raw.shape != rgb.shape[:2]:
        raise layout_error(fmt, src.files["depth"], f"depth is {raw.shape}, the image {rgb.shape[:2]}")
    return rgb, raw


def png_depth_m(raw: np.ndarray, metres_per_unit: float) -> np.ndarray:
    """Depth PNG values (uint16, 0 = none) -> HxW float32 metres, ``value * metres_per_unit``
    computed in float32 (KITTI and VOID 1/256, TUM 1/5000, Redwood 0.001, Virtual KITTI 0.01)."""
    return raw.astype(np.float32) * np.float32(metres_per_unit)


def read_png_layers(
    fmt: str, src: SourceFrame, hw: tuple[int, int], layers: dict[str, str], label: str = "depth"
) -> list[np.ndarray]:
    """The single-channel uint16 PNGs ``src.files[role]`` of each role of ``layers`` (role -> what
    the file is, quoted in errors), read in order, then each checked to be the image's size ``hw``
    (rows, columns): a mismatch names the file, ``"<label> is WxH, the image WxH"``."""
    arrays = [read_png_u16(fmt, src.files[role], what) for role, what in layers.items()]
    for role, a in zip(layers, arrays):
        if a.shape != tuple(hw):
            problem = f"is {a.shape[1]}x{a.shape[0]}, the image {hw[1]}x{hw[0]}"
            raise layout_error(fmt, src.files[role], f"{label} {problem}" if label else problem)
    return arrays


def read_npy(
    fmt: str,
    path: str | os.PathLike,
    what: str,
    hw: tuple[int, int] | None = None,
    dtypes: tuple = (np.floating,),
) -> np.ndarray:
    """A ``.npy`` array (no pickles); errors name the file. With ``hw``, an image layer of that
    size: a trailing channel of 1 squeezed, dtype of one of ``dtypes`` (:func:`check_depth_array`)."""
    path = require_file(fmt, path, what)
    try:
        array = np.load(path, allow_pickle=False)
    except Exception as exc:
        raise layout_error(fmt, path, f"{what} is not a readable .npy file ({exc})") from None
    return array if hw is None else check_depth_array(fmt, path, array, hw, what, dtypes)


def read_h5(fmt: str, path: str | os.PathLike, keys: Sequence[str], optional: Sequence[str] = ()) -> dict:
    """Datasets ``keys`` (required) and ``optional`` of an HDF5 file as numpy arrays."""
    import h5py

    path = require_file(fmt, path, "HDF5 file")
    try:
        f = h5py.File(path, "r")
    except Exception as exc:
        raise layout_error(fmt, path, f"not a readable HDF5 file ({exc})") from None
    with f:
        missing = [k for k in keys if k not in f]
        if missing:
            have = ", ".join(f.keys())
            raise layout_error(fmt, path, f"HDF5 key(s) {', '.join(missing)} missing (has {have})")
        out = {}
        for k in list(keys) + [k for k in optional if k in f]:
            try:
                out[k] = np.asarray(f[k])
            except Exception as exc:  # noqa: BLE001 - h5py raises OSError, KeyError, TypeError...
                raise layout_error(fmt, path, f"HDF5 key {k!r}: content is corrupt ({exc})") from None
        return out


def read_pfm(
    fmt: str, path: str | os.PathLike, what: str = "PFM depth", hw: tuple[int, int] | None = None
) -> np.ndarray:
    """A greyscale PFM (``Pf``) as HxW float32, top row first (PFM stores bottom row first); with
    ``hw``, one of that size (else a :class:`LayoutError` naming the file)."""
    path = require_file(fmt, path, what)
    with open(path, "rb") as f:
        header = f.readline().strip()
        if header not in (b"Pf", b"PF"):
            raise layout_error(fmt, path, f"{what}: not a PFM file (header {header[:8]!r})")
        try:
            width, height = (int(x) for x in f.readline().split())
            scale = float(f.readline().strip())
        except ValueError:
            raise layout_error(fmt, path, f"{what}: malformed PFM header") from None
        channels = 3 if header == b"PF" else 1
        dtype = "<f4" if scale < 0 else ">f4"
        data = np.frombuffer(f.read(), dtype=dtype)
    if data.size != width * height * channels:
        raise layout_error(fmt, path, f"{what}: {data.size} floats for a {width}x{height}x{channels} PFM")
    data = data.reshape(height, width, channels)[::-1]
    depth = np.ascontiguousarray(data[:, :, 0], dtype=np.float32)
    return depth if hw is None else check_depth_array(fmt, path, depth, hw, what)


def read_matrix_text(fmt: str, path: str | os.PathLike, shape: tuple[int, int], what: str) -> np.ndarray:
    """A whitespace-separated matrix of exactly ``shape`` (e.g. a 3x3 K on one or three lines)."""
    path = require_file(fmt, path, what)
    try:
        values = np.array(read_text(fmt, path, what).split(), dtype=np.float64)
    except ValueError:
        raise layout_error(fmt, path, f"{what}: expected {shape[0]}x{shape[1]} numbers") from None
    if values.size != shape[0] * shape[1]:
        raise layout_error(fmt, path, f"{what}: expected {shape[0] * shape[1]} numbers, found {values.size}")
    return values.reshape(shape)


def ray_to_z(ray_distance_m: np.ndarray, K: np.ndarray) -> np.ndarray:
    """Planar z-depth from the distance to the camera centre: ``z = r / |K^-1 (u, v, 1)|``."""
    h, w = ray_distance_m.shape
    u, v = np.meshgrid(np.arange(w, dtype=np.float64), np.arange(h, dtype=np.float64))
    Kinv = np.linalg.inv(K)
    x = Kinv[0, 0] * u + Kinv[0, 1] * v + Kinv[0, 2]
    y = Kinv[1, 1] * v + Kinv[1, 2]
    norm = np.sqrt(x * x + y * y + 1.0)
    return (ray_distance_m.astype(np.float64) / norm).astype(np.float32)


def check_depth_array(
    fmt: str,
    path: str | os.PathLike,
    depth: np.ndarray,
    hw: tuple[int, int] | None,
    what: str = "depth",
    dtypes: tuple = (np.floating,),
) -> np.ndarray:
    """Squeeze a trailing channel of 1 and check dtype kind and shape; errors name the file."""
    depth = np.asarray(depth)
    if depth.ndim == 3 and depth.shape[2] == 1:
        depth = depth[:, :, 0]
    if not any(np.issubdtype(depth.dtype, d) for d in dtypes):
        kinds = ", ".join(d.__name__ for d in dtypes)
        raise layout_error(fmt, path, f"{what} has dtype {depth.dtype}, expected {kinds}")
    if depth.ndim != 2 or (hw is not None and depth.shape != tuple(hw)):
        want = f"{hw[0]}x{hw[1]}" if hw is not None else "HxW"
        raise layout_error(fmt, path, f"{what} has shape {depth.shape}, expected {want} (rows x columns)")
    return depth


def sparse_from_points(hw: tuple[int, int], uv: np.ndarray, z: np.ndarray) -> np.ndarray:
    """HxW float32 map with ``z`` at integer pixels ``uv`` (column, row); nearest wins on ties."""
    out = np.zeros(hw, np.float32)
    u = np.round(uv[:, 0]).astype(np.int64)
    v = np.round(uv[:, 1]).astype(np.int64)
    keep = (u >= 0) & (u < hw[1]) & (v >= 0) & (v < hw[0]) & np.isfinite(z) & (z > 0)
    order = np.argsort(-z[keep])
    out[v[keep][order], u[keep][order]] = z[keep][order]
    return out


def native_input(depth: np.ndarray, confidence: np.ndarray, sensor: str, **records) -> dict:
    """:attr:`FrameData.native` of a real sensor: its sparse ``depth`` (HxW float32 metres at image
    resolution, 0 = none) and ``confidence`` (HxW float32, 0..1), its own ``records`` (arrays as
    published) and its name, in the order ``dtof/native.npz`` stores them."""
    return {"depth": depth, "confidence": confidence, **records, "sensor": np.array(sensor)}


def sparse_png_input(
    raw: np.ndarray, metres_per_unit: float, sensor: str, validity: np.ndarray | None = None
) -> dict:
    """:func:`native_input` of a sparse depth PNG (uint16, metres = value * ``metres_per_unit``, 0 =
    none): depth where measured (the value is > 0 and, with a ``validity`` map, so is the map),
    confidence 1 there, 0 elsewhere."""
    measured = raw > 0 if validity is None else (validity > 0) & (raw > 0)
    depth = np.where(measured, png_depth_m(raw, metres_per_unit), 0.0).astype(np.float32)
    return native_input(depth, measured.astype(np.float32), sensor)


def _check_frame(fmt: str, src: SourceFrame, data: FrameData) -> FrameData:
    """Validate and clean a decoded frame (shapes, dtypes, finite K); errors name the source."""
    where = next(iter(src.files.values()), src.source_id)
    rgb = np.asarray(data.rgb)
    if rgb.ndim != 3 or rgb.shape[2] != 3 or rgb.dtype != np.uint8:
        raise layout_error(fmt, where, f"RGB must be HxWx3 uint8, got {rgb.dtype} {rgb.shape}")
    hw = rgb.shape[:2]
    z = np.asarray(data.z_depth, dtype=np.float32)
    if z.shape != hw:
        raise layout_error(
            fmt,
            src.files.get("depth", where),
            f"depth is {z.shape[1]}x{z.shape[0]} but the image is {hw[1]}x{hw[0]}",
        )
    valid = dataclasses.replace(data, z_depth=z).valid_mask()
    z = np.where(valid, z, 0.0).astype(np.float32)
    K = np.asarray(data.K, dtype=np.float64)
    if K.shape != (3, 3) or not np.isfinite(K).all() or K[0, 0] <= 0 or K[1, 1] <= 0:
        raise layout_error(
            fmt,
            src.files.get("intrinsics", where),
            f"intrinsics must be a 3x3 K with positive focal lengths, got {K.tolist()}",
        )
    M = np.eye(4) if data.world_from_camera is None else np.asarray(data.world_from_camera, np.float64)
    if M.shape != (4, 4) or not np.isfinite(M).all():
        raise layout_error(fmt, where, f"camera pose must be a finite 4x4 matrix, got shape {M.shape}")
    native = None
    if data.native is not None:
        native = dict(data.native)
        for key in ("depth", "confidence"):
            a = np.asarray(native[key], dtype=np.float32)
            if a.shape != hw:
                raise layout_error(fmt, where, f"native {key} is {a.shape}, the image is {hw}")
            native[key] = np.where(np.isfinite(a), a, 0.0).astype(np.float32)
        bad = native["depth"] <= 0
        native["depth"][bad] = 0.0
        native["confidence"][bad] = 0.0
    return dataclasses.replace(data, rgb=rgb, z_depth=z, valid=valid, K=K, world_from_camera=M, native=native)
