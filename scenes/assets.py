"""User asset libraries of a recipe's ``[assets]`` table: scanning and checks without Blender.

Three optional folders (docs/studio.md, "User asset libraries"):

- ``textures``: one folder per material in the ambientCG or Poly Haven layout. A map's kind is the
  last word of its file name once resolution/format words are dropped (``2k``, ``4K-JPG``,
  ``jpg``...), words split at ``_``, ``-``, spaces and dots:

  ============  =================================================  =====================================
  map           ambientCG (``Wood049_2K_Color.jpg``)               Poly Haven (``oak_veneer_diff_2k.jpg``)
  ============  =================================================  =====================================
  colour        ``Color``                                          ``diff``, ``col``, ``albedo``
  roughness     ``Roughness``                                      ``rough``
  normal        ``NormalGL`` / ``NormalDX``                        ``nor_gl`` / ``nor_dx``
  displacement  ``Displacement``                                   ``disp``, ``height``
  ============  =================================================  =====================================

  Other spellings found in libraries are accepted too (``basecolor``, ``base_color``, ``diffuse``,
  ``colour``, ``roughness``, ``normal``, ``nrm`` (OpenGL), ``bump``). Ambient occlusion,
  metalness, opacity, ARM and preview images are ignored. A folder that holds image files but no
  colour map is an error; a folder holding several resolutions uses the first file per map in
  sorted order.
- ``hdris``: ``.exr`` / ``.hdr`` equirectangular environment maps; the header is checked (OpenEXR
  magic number and the ``channels`` / ``dataWindow`` attributes; Radiance ``#?RADIANCE`` /
  ``#?RGBE`` signature and a ``-Y h +X w`` resolution line), then every pixel is decoded
  (``scenes/asset_decode.py``; texture maps too), so that a truncated file is refused by name here
  instead of crashing Blender's image loader during the first frame.
- ``models``: ``.obj``, ``.gltf``, ``.glb``, ``.fbx``, ``.ply``, ``.blend`` files, optionally in
  category sub-folders (``chair/``, ``plant/``, ...; plural folder names work): the category sets
  the size range and where the model goes (:data:`MODEL_CATEGORIES`). Blender-side checks (the file
  imports, its bounding box is not empty) are in ``studio/assets.py``.

Every failure is a :class:`scenes.schema.RecipeError`-style message naming the file, raised when
the recipe is loaded, before any frame. :func:`file_record` fingerprints the files a frame uses
(SHA-256, cached per path/size/mtime) for ``spec.json``. Standard library, numpy and ``frameio``.
"""

from __future__ import annotations

import dataclasses
import hashlib
import os
import re
from pathlib import Path

from scenes.asset_decode import DecodeError, check_decodes

IMAGE_SUFFIXES = (".jpg", ".jpeg", ".png", ".exr", ".tif", ".tiff", ".hdr", ".webp", ".bmp", ".tga")
HDRI_SUFFIXES = (".exr", ".hdr")
MODEL_SUFFIXES = (".obj", ".gltf", ".glb", ".fbx", ".ply", ".blend")

_MAP_WORDS = {
    "color": "color",
    "colour": "color",
    "col": "color",
    "diff": "color",
    "diffuse": "color",
    "albedo": "color",
    "basecolor": "color",
    "rough": "roughness",
    "roughness": "roughness",
    "normalgl": "normal_gl",
    "norgl": "normal_gl",
    "normal": "normal_gl",
    "nor": "normal_gl",
    "nrm": "normal_gl",
    "normalopengl": "normal_gl",
    "normaldx": "normal_dx",
    "nordx": "normal_dx",
    "normaldirectx": "normal_dx",
    "displacement": "displacement",
    "disp": "displacement",
    "height": "displacement",
    "bump": "displacement",
}
"""Last word(s) of a map's file name (lower case, joined) -> map kind."""
_RESOLUTION = re.compile(r"^(\d+k|\d+|jpg|jpeg|png|exr|tif|tiff|webp|lq|hq|sq)$")

MODEL_CATEGORIES: dict[str, tuple[tuple[float, float], float, str]] = {
    # category: ((height lo, hi) m, largest footprint side m, placement)
    "chair": ((0.75, 1.05), 0.7, "floor"),
    "table": ((0.70, 0.80), 2.0, "floor"),
    "desk": ((0.70, 0.80), 1.8, "floor"),
    "sofa": ((0.70, 0.95), 2.4, "floor"),
    "bed": ((0.45, 1.10), 2.2, "floor"),
    "cabinet": ((0.80, 2.00), 1.5, "floor"),
    "shelf": ((0.80, 2.20), 1.6, "floor"),
    "plant": ((0.30, 1.80), 0.9, "floor"),
    "lamp": ((1.20, 1.80), 0.5, "floor"),
    "tree": ((3.00, 8.00), 4.0, "floor"),
    "car": ((1.35, 1.90), 5.0, "road"),
    "bicycle": ((0.90, 1.15), 1.9, "floor"),
    "person": ((1.50, 1.95), 0.7, "floor"),
    "bottle": ((0.15, 0.35), 0.12, "top"),
    "cup": ((0.07, 0.12), 0.12, "top"),
    "mug": ((0.08, 0.12), 0.13, "top"),
    "bowl": ((0.05, 0.15), 0.30, "top"),
    "vase": ((0.15, 0.45), 0.30, "top"),
    "book": ((0.02, 0.30), 0.30, "top"),
    "laptop": ((0.015, 0.30), 0.40, "top"),
    "monitor": ((0.30, 0.60), 0.70, "top"),
    "keyboard": ((0.02, 0.05), 0.50, "top"),
    "toy": ((0.05, 0.30), 0.30, "top"),
    "object": ((0.10, 0.50), 0.50, "any"),
}
"""Model category (sub-folder name, singular) -> height range (metres), the largest side of its
footprint (metres) and where it is placed: ``floor`` (the room floor, the tabletop layout's
floor, the street's sidewalks; footprints do not overlap), ``top`` (table tops; on the floor
where there are none), ``road`` (the street's carriageway, parked cars avoided; elsewhere the
floor) or ``any`` (a table top when the layout has one, else the floor).
Models in the library's root folder or in a folder of another name are ``object``. A model is
scaled uniformly (its proportions kept) to fit a box of the sampled height and footprint."""


class AssetError(ValueError):
    """An asset library is unusable; the message names the file or folder. ``scenes.recipe``
    re-raises it as a ``RecipeError`` with the recipe file and key."""


@dataclasses.dataclass(frozen=True)
class TextureSet:
    """One material folder of a texture library: paths relative to the library root."""

    name: str
    """The folder's name (e.g. ``Wood049_2K-JPG``)."""
    maps: tuple[tuple[str, str], ...]
    """(map kind, relative path) for ``color`` and, when present, ``roughness``, ``normal_gl`` or
    ``normal_dx``, ``displacement``."""

    def map(self, kind: str) -> str:
        return dict(self.maps).get(kind, "")


@dataclasses.dataclass(frozen=True)
class AssetLibrary:
    """The scanned ``[assets]`` folders (absolute roots, relative entries, sorted)."""

    textures_root: str = ""
    textures: tuple[TextureSet, ...] = ()
    hdris_root: str = ""
    hdris: tuple[str, ...] = ()
    models_root: str = ""
    models: tuple[tuple[str, str], ...] = ()
    """(category, relative path)."""


def map_kind(filename: str) -> str:
    """The map kind (``color``, ``roughness``, ``normal_gl``, ``normal_dx``, ``displacement``) of a
    texture file name, or ``""`` for anything else (AO, metalness, previews)."""
    words = [w for w in re.split(r"[_\-\s.]+", Path(filename).stem.lower()) if w]
    while words and _RESOLUTION.match(words[-1]):
        words.pop()
    for n in (2, 1):  # "nor_gl", "base_color" before "gl", "color"
        if len(words) >= n:
            kind = _MAP_WORDS.get("".join(words[-n:]))
            if kind:
                return kind
    return ""


def category_of(rel_path: str) -> str:
    """A model's category from its first folder below the library root (``chairs/x.obj`` ->
    ``chair``); ``object`` for the root folder and unknown names."""
    parts = Path(rel_path).parts
    if len(parts) < 2:
        return "object"
    name = parts[0].lower().replace("-", "_").replace(" ", "_")
    for cand in (name, name[:-1] if name.endswith("s") else name, name[:-2] if name.endswith("es") else name):
        if cand in MODEL_CATEGORIES:
            return cand
    return "object"


def _files(root: Path, suffixes: tuple[str, ...]) -> list[Path]:
    out = []
    for dirpath, dirnames, filenames in os.walk(root):
        dirnames[:] = sorted(d for d in dirnames if not d.startswith("."))
        out += [Path(dirpath) / f for f in sorted(filenames) if Path(f).suffix.lower() in suffixes]
    return out


def _check_image(path: Path) -> None:
    head = _head(path, 8)
    magic = {
        ".png": (b"\x89PNG\r\n\x1a\n",),
        ".jpg": (b"\xff\xd8\xff",),
        ".jpeg": (b"\xff\xd8\xff",),
        ".exr": (b"\x76\x2f\x31\x01",),
        ".tif": (b"II*\x00", b"MM\x00*"),
        ".tiff": (b"II*\x00", b"MM\x00*"),
    }.get(path.suffix.lower())
    if magic and not any(head.startswith(m) for m in magic):
        raise AssetError(f"{path}: not a {path.suffix.lower()[1:].upper()} image (wrong header)")
    if path.suffix.lower() == ".exr":
        check_hdri(path)
    else:
        _check_pixels(path)


def _check_pixels(path: Path) -> None:
    try:
        check_decodes(path)
    except DecodeError as exc:
        raise AssetError(f"{path}: {exc}") from None
    except OSError as exc:
        raise AssetError(f"{path}: cannot read ({exc.strerror})") from None


def _head(path: Path, n: int) -> bytes:
    try:
        with open(path, "rb") as f:
            return f.read(n)
    except OSError as exc:
        raise AssetError(f"{path}: cannot read ({exc.strerror})") from None


def scan_textures(root: str | Path) -> tuple[TextureSet, ...]:
    """Every folder under ``root`` that holds image files is one material; see the module docstring."""
    root = Path(root)
    folders: dict[Path, list[Path]] = {}
    for f in _files(root, IMAGE_SUFFIXES):
        folders.setdefault(f.parent, []).append(f)
    if not folders:
        raise AssetError(f"{root}: texture folder has no image files ({', '.join(IMAGE_SUFFIXES)})")
    sets = []
    for folder, files in sorted(folders.items()):
        maps: dict[str, Path] = {}
        for f in files:
            kind = map_kind(f.name)
            if kind and kind not in maps:
                maps[kind] = f
        if "normal_gl" in maps:
            maps.pop("normal_dx", None)
        if "color" not in maps:
            names = ", ".join(f.name for f in files[:6])
            raise AssetError(
                f"{folder}: texture folder without a colour map (a file named like Wood049_2K_Color.jpg "
                f"or oak_diff_2k.jpg; found {names})"
            )
        for f in maps.values():
            _check_image(f)
        rel = tuple(sorted((k, f.relative_to(root).as_posix()) for k, f in maps.items()))
        sets.append(TextureSet(name=folder.name if folder != root else root.name, maps=rel))
    return tuple(sets)


def check_hdri(path: str | Path) -> None:
    """Raise :class:`AssetError` unless ``path`` is a readable OpenEXR or Radiance HDR file: its
    header first, then every pixel (``scenes.asset_decode``)."""
    path = Path(path)
    buf = _head(path, 65536)
    if path.suffix.lower() == ".exr" or buf.startswith(b"\x76\x2f\x31\x01"):
        if not buf.startswith(b"\x76\x2f\x31\x01") or len(buf) < 8:
            raise AssetError(f"{path}: not an OpenEXR file (wrong magic number)")
        names, pos = set(), 8
        while pos < len(buf) and buf[pos] != 0:
            end = buf.find(b"\0", pos)
            tend = buf.find(b"\0", end + 1)
            if end < 0 or tend < 0 or tend + 5 > len(buf):
                raise AssetError(f"{path}: corrupt OpenEXR header")
            names.add(buf[pos:end].decode("latin-1"))
            size = int.from_bytes(buf[tend + 1 : tend + 5], "little")
            pos = tend + 5 + size
        if pos >= len(buf) or not {"channels", "dataWindow"} <= names:
            raise AssetError(f"{path}: corrupt OpenEXR header (no channels/dataWindow attribute)")
        _check_pixels(path)
        return
    if not (buf.startswith(b"#?RADIANCE") or buf.startswith(b"#?RGBE")):
        raise AssetError(f"{path}: not a Radiance HDR file (no #?RADIANCE signature)")
    lines = buf.split(b"\n")
    try:
        blank = lines.index(b"")
        res = lines[blank + 1].split()
        ok = len(res) == 4 and res[0] in (b"-Y", b"+Y") and res[2] in (b"+X", b"-X")
        w, h = int(res[3]), int(res[1])
    except (ValueError, IndexError):
        ok, w, h = False, 0, 0
    if not ok or w <= 0 or h <= 0:
        raise AssetError(f"{path}: corrupt Radiance HDR header (no '-Y <height> +X <width>' line)")
    _check_pixels(path)


def scan_hdris(root: str | Path) -> tuple[str, ...]:
    root = Path(root)
    files = _files(root, HDRI_SUFFIXES)
    if not files:
        raise AssetError(f"{root}: HDRI folder has no .exr/.hdr files")
    for f in files:
        check_hdri(f)
    return tuple(f.relative_to(root).as_posix() for f in files)


def scan_models(root: str | Path) -> tuple[tuple[str, str], ...]:
    root = Path(root)
    files = _files(root, MODEL_SUFFIXES)
    if not files:
        raise AssetError(f"{root}: model folder has no {'/'.join(MODEL_SUFFIXES)} files")
    out = []
    for f in files:
        rel = f.relative_to(root).as_posix()
        if f.stat().st_size == 0:
            raise AssetError(f"{f}: empty model file")
        _check_model_header(f)
        out.append((category_of(rel), rel))
    return tuple(out)


_MODEL_MAGIC = {
    ".glb": (b"glTF",),
    ".ply": (b"ply\n", b"ply\r\n"),
    ".blend": (b"BLENDER", b"\x1f\x8b", b"\x28\xb5\x2f\xfd"),  # plain, gzip or zstd compressed
}
_BINARY = bytes(set(range(32)) - set(b"\t\n\r\f"))


def _check_model_header(path: Path) -> None:
    """A model file's header is its format's, as for images (Blender's importers skip what they
    do not understand: a binary file named .obj imported as an empty or partial mesh and
    rendered): the magic number of .glb, .ply, .blend; .obj and .gltf are text (.gltf JSON).
    FBX has no fixed header (binary or ASCII) and is left to the import check in Blender."""
    suffix = path.suffix.lower()
    head = _head(path, 65536)
    magic = _MODEL_MAGIC.get(suffix)
    if magic and not any(head.startswith(m) for m in magic):
        raise AssetError(f"{path}: not a {suffix[1:].upper()} model (wrong header)")
    if suffix in (".obj", ".gltf"):
        bad = next((i for i, b in enumerate(head) if b in _BINARY), None)
        if bad is not None:
            raise AssetError(
                f"{path}: {suffix} model is not text (binary byte {head[bad]:#04x} at offset {bad})"
            )
        if suffix == ".gltf" and not head.lstrip(b"\xef\xbb\xbf \t\r\n").startswith(b"{"):
            raise AssetError(f"{path}: not a glTF JSON file (does not start with '{{')")


def scan_library(textures: str = "", hdris: str = "", models: str = "") -> AssetLibrary:
    """Scan the given (absolute, existing) folders; empty strings are skipped."""
    return AssetLibrary(
        textures_root=textures,
        textures=scan_textures(textures) if textures else (),
        hdris_root=hdris,
        hdris=scan_hdris(hdris) if hdris else (),
        models_root=models,
        models=scan_models(models) if models else (),
    )


_HASHES: dict[tuple[str, int, int], str] = {}


def sha256_file(path: str | Path) -> str:
    """SHA-256 (hex) of a file, cached in this process by (path, size, mtime)."""
    path = Path(path)
    st = path.stat()
    key = (str(path), st.st_size, st.st_mtime_ns)
    if key not in _HASHES:
        h = hashlib.sha256()
        with open(path, "rb") as f:
            for block in iter(lambda: f.read(1 << 20), b""):
                h.update(block)
        _HASHES[key] = h.hexdigest()
    return _HASHES[key]


def file_record(library: str, root: str, rel: str) -> dict:
    """The ``scenes.spec.AssetSpec`` fields of one library file."""
    path = Path(root) / rel
    return {
        "library": library,
        "root": str(root),
        "path": rel,
        "sha256": sha256_file(path),
        "size_bytes": path.stat().st_size,
    }
