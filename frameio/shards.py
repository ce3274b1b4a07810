"""Tar shards of frame folders, in the WebDataset layout, for streaming training and evaluation.

One sample is one frame: every file of the frame folder under one key, ``<key>.<file>`` with the
folder separators of sub-folders turned into dots (``rooms-000042.rgb.png``,
``rooms-000042.z_depth.exr``, ``rooms-000042.camera.json``, ``rooms-000042.dtof.vl53l5cx_8x8.npz``).
Keys are ``<dataset>-<NNNNNN>`` and never contain a dot, so WebDataset's "key up to the first dot"
rule splits them back exactly. The Mitsuba export ``scene/`` is left out unless asked for.

A shard folder holds ``shard-000000.tar``, ``shard-000001.tar``, ... and ``index.json``: for each
shard its file name, sample keys, byte size and SHA-256, plus the packing settings. Shards are
written under a temporary name, read back and verified member by member against the source files,
then renamed; the index is rewritten after every shard, so an interrupted ``dtof pack`` resumes
with the next shard and nothing is written twice. Reading never executes code: members are bytes,
decoded by this package's codecs (``.npz`` without pickles).
"""

from __future__ import annotations

import hashlib
import io
import json
import os
import re
import tarfile
from collections.abc import Callable, Iterable, Iterator
from pathlib import Path

from frameio.atomic import atomic_write, decode_json, ensure_dir, read_json, remove_stale_temps, write_json
from frameio.camera import camera_from_dict
from frameio.errors import ConfigError, FrameError
from frameio.frame import Frame, frame_from_files
from frameio.layout import CAMERA, FIELDS, SCENE_DIR, SENSOR_DIR, list_frames

INDEX = "index.json"
SHARD_NAME = "shard-{:06d}.tar"
FORMAT = "dtof-studio-shards"
FORMAT_VERSION = 1
_KEY_SAFE = re.compile(r"[^A-Za-z0-9_-]+")


def sample_key(dataset_name: str, frame_name: str) -> str:
    """``<dataset>-<frame>`` with every character outside ``[A-Za-z0-9_-]`` replaced by ``_``."""
    return f"{_KEY_SAFE.sub('_', dataset_name)}-{_KEY_SAFE.sub('_', frame_name)}"


def frame_members(folder: Path, include_scene: bool = False) -> list[tuple[str, Path]]:
    """``(member suffix, file)`` for the files of a frame folder that go into its sample, sorted."""
    out = []
    for path in sorted(folder.rglob("*")):
        rel = path.relative_to(folder)
        if not path.is_file() or rel.name.startswith("."):
            continue
        if rel.parts[0] == SCENE_DIR and not include_scene:
            continue
        out.append((".".join(rel.parts), path))
    return out


def plan(dataset_dirs: Iterable[str | os.PathLike], shard_size: int) -> list[list[tuple[str, Path]]]:
    """The deterministic shard plan: ``[[(key, frame folder), ...], ...]`` in dataset, frame order."""
    if shard_size < 1:
        raise ConfigError(f"shard size {shard_size}: expected a whole number >= 1")
    frames, seen = [], {}
    for d in dataset_dirs:
        d = Path(d)
        for folder in list_frames(d):
            key = sample_key(d.resolve().name, folder.name)
            if key in seen:
                raise FrameError(
                    f"{folder}: sample key {key!r} also used by {seen[key]}; rename a dataset folder"
                )
            seen[key] = folder
            frames.append((key, folder))
    return [frames[i : i + shard_size] for i in range(0, len(frames), shard_size)]


def _sha256(data: bytes) -> str:
    return hashlib.sha256(data).hexdigest()


SAMPLE_FIELDS = ("rgb", "z_depth", "mask")
"""The maps a training or evaluation sample is decoded with (:func:`frame_from_sample`)."""


def check_frame_files(folder: Path, files: dict[str, bytes]) -> None:
    """Decode the files of a frame that ``dtof train`` and ``dtof eval`` read from its sample:
    ``camera.json``, the maps of :data:`SAMPLE_FIELDS` (against the camera's size), the
    measurements ``dtof/*.npz``, and parse its other JSON files; other maps (normals, albedo,
    labels) and ``scene/`` are copied as bytes (decoding every EXR would triple the time of a
    pack). ``files``: path relative to ``folder`` -> bytes. A corrupt file is a
    :class:`FrameError` naming it, so that :func:`pack` refuses it instead of shipping it to a
    training run."""
    from frameio.measurement import decode_measurement

    camera = camera_from_dict(decode_json(files[CAMERA], folder / CAMERA), folder / CAMERA)
    fields = [f for f in SAMPLE_FIELDS if FIELDS[f][0] in files]
    frame_from_files(
        folder, camera, files.__getitem__, fields, lambda n: str(folder / n), allow_distortion=True
    )
    for rel, data in files.items():
        if rel.startswith(f"{SENSOR_DIR}/") and rel.endswith(".npz"):
            decode_measurement(data, str(folder / rel), (camera.height, camera.width))
        elif rel.endswith(".json") and rel != CAMERA and not rel.startswith(f"{SCENE_DIR}/"):
            decode_json(data, folder / rel)


def _write_tar(tmp: str, samples: list[tuple[str, Path]], include_scene: bool) -> dict[str, str]:
    digests = {}
    with tarfile.open(tmp, "w", format=tarfile.USTAR_FORMAT) as tar:
        for key, folder in samples:
            members = [
                (suffix, path, path.read_bytes()) for suffix, path in frame_members(folder, include_scene)
            ]
            check_frame_files(
                folder, {path.relative_to(folder).as_posix(): data for _, path, data in members}
            )
            for suffix, _path, data in members:
                info = tarfile.TarInfo(f"{key}.{suffix}")
                info.size, info.mtime, info.mode = len(data), 0, 0o644  # reproducible bytes
                tar.addfile(info, io.BytesIO(data))
                digests[info.name] = _sha256(data)
    with tarfile.open(tmp, "r") as tar:  # verify what landed on disk before it gets its name
        names = tar.getnames()
        if sorted(names) != sorted(digests):
            raise FrameError(f"{tmp}: shard members differ from the frames packed into it")
        for member in tar.getmembers():
            if _sha256(tar.extractfile(member).read()) != digests[member.name]:
                raise FrameError(f"{tmp}: member {member.name} does not match its source file")
    return digests


def write_shard(
    path: str | os.PathLike, samples: list[tuple[str, Path]], include_scene: bool = False
) -> dict:
    """Write and verify one shard atomically; returns its index entry."""
    path = Path(path)
    for _key, folder in samples:
        if not (folder / CAMERA).is_file():
            raise FrameError(f"{folder}: not a finished frame (no {CAMERA})")
    atomic_write(path, lambda tmp: _write_tar(tmp, samples, include_scene), suffix=".tar")
    return {
        "file": path.name,
        "samples": [k for k, _ in samples],
        "bytes": path.stat().st_size,
        "sha256": _sha256(path.read_bytes()),
    }


def read_index(shard_dir: str | os.PathLike) -> dict:
    """``index.json`` of a shard folder; errors name the file."""
    path = Path(shard_dir) / INDEX
    index = read_json(path)
    if index.get("format") != FORMAT or not isinstance(index.get("shards"), list):
        raise FrameError(f"{path}: not a dtof-studio shard index (format {index.get('format')!r})")
    return index


def pack(
    dataset_dirs: Iterable[str | os.PathLike],
    out_dir: str | os.PathLike,
    shard_size: int = 1000,
    include_scene: bool = False,
    progress: Callable[[int, int, str], None] | None = None,
) -> dict:
    """Pack the finished frames of ``dataset_dirs`` into shards in ``out_dir``, resumably.

    A shard that already exists with the planned samples and its recorded SHA-256 is kept; any
    other (stale, foreign, changed plan) is rewritten. Returns the index.
    ``progress(done, total, shard_file)`` is called after each shard.
    """
    out = Path(out_dir)
    ensure_dir(out)
    for stem in ("shard-*", Path(INDEX).stem):  # left by a run killed mid-write (SIGKILL, power cut)
        remove_stale_temps(out, stem)
    shards = plan(dataset_dirs, shard_size)
    settings = {"shard_size": shard_size, "include_scene": include_scene}
    previous = {}
    if (out / INDEX).is_file():
        old = read_index(out)
        if old.get("settings") == settings:
            previous = {e["file"]: e for e in old["shards"]}
    index = {"format": FORMAT, "format_version": FORMAT_VERSION, "settings": settings, "shards": []}
    for i, samples in enumerate(shards):
        name = SHARD_NAME.format(i)
        entry = previous.get(name)
        keys = [k for k, _ in samples]
        path = out / name
        if not (
            entry
            and entry["samples"] == keys
            and path.is_file()
            and _sha256(path.read_bytes()) == entry["sha256"]
        ):
            entry = write_shard(path, samples, include_scene)
        index["shards"].append(entry)
        write_json(out / INDEX, index)
        if progress:
            progress(i + 1, len(shards), name)
    for stale in sorted(out.glob("shard-*.tar")):
        if stale.name not in {e["file"] for e in index["shards"]}:
            stale.unlink()
    write_json(out / INDEX, index)
    return index


def split_member(name: str) -> tuple[str, str]:
    """``(key, suffix)`` of a member name: the key is everything before the first dot of the base name."""
    base = name.rsplit("/", 1)[-1]
    if "." not in base:
        raise FrameError(f"member {name!r} has no suffix after its key")
    key, suffix = base.split(".", 1)
    prefix = name[: len(name) - len(base)]
    return prefix + key, suffix


def iter_samples(
    source: str | os.PathLike | io.IOBase, name: str | None = None
) -> Iterator[tuple[str, dict[str, bytes]]]:
    """Stream ``(key, {suffix: bytes})`` from a shard (path or binary file object), in order.

    Raises :class:`FrameError` naming the shard when it is truncated or not a tar file.
    """
    label = name or str(source)
    try:
        tar = (
            tarfile.open(source, "r|*")
            if isinstance(source, (str, os.PathLike))
            else tarfile.open(fileobj=source, mode="r|*")
        )
    except (tarfile.TarError, OSError) as exc:
        raise FrameError(f"{label}: not a readable tar shard ({exc})") from None
    key, files = None, {}
    try:
        with tar:
            for member in tar:
                if not member.isfile():
                    continue
                k, suffix = split_member(member.name)
                if key is not None and k != key:
                    yield key, files
                    files = {}
                key = k
                files[suffix] = tar.extractfile(member).read()
            end = tar.offset
    except (tarfile.TarError, OSError, EOFError) as exc:
        raise FrameError(f"{label}: truncated or corrupt tar shard ({exc})") from None
    if isinstance(source, (str, os.PathLike)) and not _has_end_marker(Path(source), end):
        raise FrameError(
            f"{label}: truncated or corrupt tar shard (no end-of-archive marker after byte {end})"
        )
    if key is not None:
        yield key, files


def _has_end_marker(path: Path, offset: int) -> bool:
    """A complete tar file has two zero blocks after its last member (Python's tarfile stops
    silently at a truncated header, so a shard cut at a member boundary would look complete)."""
    with open(path, "rb") as f:
        f.seek(offset)
        return f.read(1024) == bytes(1024)


def frame_from_sample(
    key: str,
    files: dict[str, bytes],
    fields: Iterable[str] = SAMPLE_FIELDS,
    shard: str = "shard",
) -> Frame:
    """Decode a shard sample into a :class:`Frame` (``Frame.path`` is ``<shard>/<key>``).

    A sample without ``camera.json`` or a requested field raises :class:`FrameError` naming the
    shard and the sample.
    """

    where = f"{shard}:{key}"
    if CAMERA not in files:
        raise FrameError(f"{where}: sample has no {CAMERA}")
    try:
        camera = camera_from_dict(json.loads(files[CAMERA]), f"{where}.{CAMERA}")
    except (json.JSONDecodeError, UnicodeDecodeError) as exc:
        raise FrameError(f"{where}.{CAMERA}: not valid JSON ({exc})") from None

    def read(file_name: str) -> bytes:
        if file_name not in files:
            raise FrameError(f"{where}: sample has no {file_name}")
        return files[file_name]

    return frame_from_files(Path(shard) / key, camera, read, fields, lambda n: f"{where}.{n}")


# --------------------------------------------------------------------------- random access and sources

REQUIRED_FILES = (CAMERA, "rgb.png", "z_depth.exr", "mask.png")
"""Members a training or evaluation sample must have (``<key>.<file>``)."""


def is_shard_source(source: str | os.PathLike) -> bool:
    """True for a shard folder (``index.json``), a ``.tar`` file or pattern (``SHARDS/*.tar``,
    ``shard-{000000..000009}.tar``), or a URL the ``webdataset`` library opens (``http://``,
    ``s3://``, ``pipe:...``); False for a frame-folder dataset."""
    s = str(source)
    if is_shard_url(s):
        return True
    if s.endswith(".tar") or any(c in s for c in "*?[{"):
        return ".tar" in s
    return (Path(s) / INDEX).is_file()


def is_shard_url(source: str | os.PathLike) -> bool:
    """A source that is streamed (not a local file): ``scheme://...`` (other than ``file://``) or
    ``pipe:COMMAND``."""
    s = str(source)
    return s.startswith("pipe:") or ("://" in s and not s.startswith("file://"))


def shard_files(source: str | os.PathLike) -> list[Path]:
    """The local shard files of a source, in order: a folder's ``index.json`` order (else its
    ``*.tar`` sorted), a glob or brace pattern expanded and sorted, or one file.
    Raises :class:`FrameError` naming the source when nothing matches."""
    import glob

    s = str(source)
    if s.startswith("file://"):
        s = s[len("file://") :]
    p = Path(s)
    if p.is_dir():
        if (p / INDEX).is_file():
            return [p / e["file"] for e in read_index(p)["shards"]]
        found = sorted(p.glob("*.tar"))
    elif "{" in s:
        from braceexpand import braceexpand  # a webdataset dependency, pure Python

        found = [Path(x) for x in braceexpand(s)]
    elif any(c in s for c in "*?["):
        found = [Path(x) for x in sorted(glob.glob(s))]
    else:
        found = [p]
    if not found:
        raise FrameError(f"{source}: no shard files")
    return found


def scan_shard(path: str | os.PathLike) -> tuple[dict[str, dict[str, tuple[int, int]]], int]:
    """``({key: {suffix: (data offset, size)}}, bytes)`` of a local shard, from its tar headers
    only (no member is read), keys in shard order.

    Raises :class:`FrameError` naming the shard when it is missing, not a tar file, truncated
    (a member runs past the end, or no end-of-archive marker) or holds a member without a key.
    """
    path = Path(path)
    try:
        size = path.stat().st_size
        with tarfile.open(path, "r:") as tar:
            members = tar.getmembers()
            end = tar.offset
    except FileNotFoundError:
        raise FrameError(f"{path}: shard file not found") from None
    except (tarfile.TarError, OSError, EOFError) as exc:
        raise FrameError(f"{path}: not a readable tar shard ({exc})") from None
    samples: dict[str, dict[str, tuple[int, int]]] = {}
    for m in members:
        if not m.isfile():
            continue
        if m.offset_data + m.size > size:
            raise FrameError(f"{path}: truncated tar shard (member {m.name} runs past byte {size})")
        key, suffix = split_member(m.name)
        samples.setdefault(key, {})[suffix] = (m.offset_data, m.size)
    if not _has_end_marker(path, end):
        raise FrameError(
            f"{path}: truncated or corrupt tar shard (no end-of-archive marker after byte {end})"
        )
    return samples, size


class ShardSet:
    """Random access to the samples of local shards: a member index built from the tar headers,
    members read by offset. Works in forked or spawned data-loader workers (files are reopened
    per process).

    ``on_error``: ``"skip"`` leaves out a bad shard (truncated, foreign, unreadable) or a sample
    lacking one of ``required`` and lists why in :attr:`problems`; ``"stop"`` raises
    :class:`FrameError` naming the shard and sample.
    """

    def __init__(
        self,
        shards: Iterable[str | os.PathLike],
        required: Iterable[str] = REQUIRED_FILES,
        on_error: str = "stop",
    ):
        if on_error not in ("skip", "stop"):
            raise ConfigError(f"on_error {on_error!r}: expected skip or stop")
        self.paths = [Path(p) for p in shards]
        self.samples: list[tuple[int, str]] = []
        """``(shard number, key)`` of every usable sample, in shard order."""
        self.problems: list[str] = []
        """One line per bad shard or sample left out."""
        self._members: list[dict[str, dict[str, tuple[int, int]]]] = []
        self._files: dict[int, object] = {}
        self._pid = os.getpid()
        required = tuple(required)
        for n, path in enumerate(self.paths):
            try:
                members, _ = scan_shard(path)
            except FrameError as exc:
                if on_error == "stop":
                    raise
                self.problems.append(str(exc))
                members = {}
            self._members.append(members)
            for key, files in members.items():
                lacking = [f for f in required if f not in files]
                if lacking:
                    msg = f"{path}:{key}: sample has no {', '.join(lacking)}"
                    if on_error == "stop":
                        raise FrameError(msg)
                    self.problems.append(msg)
                    continue
                self.samples.append((n, key))

    def __len__(self) -> int:
        return len(self.samples)

    def __getstate__(self):  # open files do not travel to data-loader workers
        state = dict(self.__dict__)
        state["_files"] = {}
        return state

    def label(self, i: int) -> str:
        """``<shard path>:<key>`` of sample ``i`` (for errors)."""
        n, key = self.samples[i]
        return f"{self.paths[n]}:{key}"

    def suffixes(self, i: int) -> list[str]:
        n, key = self.samples[i]
        return list(self._members[n][key])

    def read(self, i: int, suffix: str) -> bytes:
        """The bytes of member ``<key>.<suffix>`` of sample ``i``."""
        n, key = self.samples[i]
        try:
            offset, size = self._members[n][key][suffix]
        except KeyError:
            raise FrameError(f"{self.label(i)}: sample has no {suffix}") from None
        if self._pid != os.getpid():
            self._files, self._pid = {}, os.getpid()
        f = self._files.get(n)
        if f is None:
            f = self._files[n] = open(self.paths[n], "rb")  # noqa: SIM115 - kept open for reuse
        f.seek(offset)
        data = f.read(size)
        if len(data) != size:
            raise FrameError(f"{self.label(i)}.{suffix}: shard ends inside this member")
        return data

    def frame(self, i: int, fields: Iterable[str] = ("rgb", "z_depth", "mask")) -> Frame:
        """Sample ``i`` decoded as a :class:`Frame` (errors name the shard and the member)."""
        n, key = self.samples[i]
        files = _LazyMembers(self, i)
        return frame_from_sample(key, files, fields, shard=str(self.paths[n]))


class _LazyMembers(dict):
    """The ``{suffix: bytes}`` mapping :func:`frame_from_sample` expects, read on first access."""

    def __init__(self, shards: ShardSet, i: int):
        super().__init__()
        self._shards, self._i = shards, i
        self._names = set(shards.suffixes(i))

    def __contains__(self, suffix) -> bool:
        return suffix in self._names

    def __getitem__(self, suffix: str) -> bytes:
        if not dict.__contains__(self, suffix):
            if suffix not in self._names:
                raise KeyError(suffix)
            dict.__setitem__(self, suffix, self._shards.read(self._i, suffix))
        return dict.__getitem__(self, suffix)


def open_url(url: str):
    """A binary stream of a shard at any URL the ``webdataset`` library opens (``http(s)://``,
    ``s3://`` through its pipes, ``pipe:COMMAND``, a local path)."""
    try:
        from webdataset.gopen import gopen
    except ImportError:
        raise FrameError(f"{url}: reading shards from URLs needs the webdataset package") from None
    try:
        return gopen(url, "rb")
    except Exception as exc:  # noqa: BLE001 - gopen raises ValueError, OSError, IOError...
        raise FrameError(f"{url}: cannot open shard ({exc})") from None
