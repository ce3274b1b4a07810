"""File I/O shared by every stage: float EXR maps, 16-bit PNGs, atomic writes.

Conventions (``docs/format.md``):

- Float maps are single-part float32 OpenEXR files. A scalar map (HxW) has one channel, ``Y``;
  a 3-vector map (HxWx3) has channels ``R``, ``G``, ``B``. The reader also accepts what other tools
  write: any single channel, ``R,G,B[,A]`` or ``X,Y,Z``; half floats are promoted to float32.
- Every writer is atomic: it writes to a temporary file beside the target and renames it, so a
  killed process never leaves a half-written file under the final name.
"""

from __future__ import annotations

import json
import os
import tempfile
from collections.abc import Callable
from pathlib import Path

import numpy as np


class FrameError(ValueError):
    """Bad or missing input data. The message names the file, key or value at fault."""


# --------------------------------------------------------------------------- atomic writes


def _atomic(path: str | os.PathLike, write: Callable[[str], None], suffix: str = "") -> Path:
    """Call ``write(tmp_path)`` and rename the result to ``path``; remove the temp file on failure.

    The temporary name is hidden (``.NAME.tmp-XXXX.SUFFIX``) and keeps the real suffix so that
    writers choosing a format by extension (OpenCV) work.
    """
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(prefix=f".{path.stem}.tmp-", suffix=suffix or path.suffix, dir=path.parent)
    os.close(fd)
    try:
        write(tmp)
        os.replace(tmp, path)
    except BaseException:
        if os.path.exists(tmp):
            os.unlink(tmp)
        raise
    return path


def atomic_write_bytes(path: str | os.PathLike, data: bytes) -> Path:
    """Write ``data`` to ``path`` atomically."""

    def write(tmp: str) -> None:
        with open(tmp, "wb") as f:
            f.write(data)
            f.flush()
            os.fsync(f.fileno())

    return _atomic(path, write)


def atomic_write_text(path: str | os.PathLike, text: str) -> Path:
    """Write UTF-8 ``text`` to ``path`` atomically."""
    return atomic_write_bytes(path, text.encode("utf-8"))


def write_json(path: str | os.PathLike, obj) -> Path:
    """Write ``obj`` as indented JSON atomically."""
    return atomic_write_text(path, json.dumps(obj, indent=2, sort_keys=False) + "\n")


def read_json(path: str | os.PathLike) -> dict:
    """Read a JSON object; errors name the file."""
    path = Path(path)
    try:
        with open(path, encoding="utf-8") as f:
            return json.load(f)
    except FileNotFoundError:
        raise FrameError(f"{path}: file not found") from None
    except json.JSONDecodeError as exc:
        raise FrameError(f"{path}: not valid JSON ({exc})") from None


def save_npz_atomic(path: str | os.PathLike, **arrays) -> Path:
    """``numpy.savez_compressed`` to ``path`` atomically (the name must end in ``.npz``)."""
    path = Path(path)
    if path.suffix != ".npz":
        raise ValueError(f"{path}: an npz file name must end in .npz")

    def write(tmp: str) -> None:
        with open(tmp, "wb") as f:
            np.savez_compressed(f, **arrays)

    return _atomic(path, write)


# --------------------------------------------------------------------------- EXR


def write_exr(path: str | os.PathLike, array: np.ndarray) -> Path:
    """Write a float map as single-part float32 EXR (ZIP compression), atomically.

    ``array``: HxW (one channel ``Y``) or HxWx3 (channels ``R``, ``G``, ``B``). Values are stored
    as float32 exactly; NaN/inf are rejected because on disk "no value" is 0 (design.md 3).
    """
    import OpenEXR

    array = np.asarray(array)
    if array.ndim == 3 and array.shape[2] == 1:
        array = array[:, :, 0]
    if not (array.ndim == 2 or (array.ndim == 3 and array.shape[2] == 3)):
        raise ValueError(f"{path}: write_exr takes HxW or HxWx3, got shape {array.shape}")
    array = np.ascontiguousarray(array, dtype=np.float32)
    if not np.isfinite(array).all():
        raise ValueError(f"{path}: refusing to write NaN/inf to EXR (use 0 for 'no value')")
    if array.ndim == 2:
        channels = {"Y": array}
    else:
        channels = {c: np.ascontiguousarray(array[:, :, i]) for i, c in enumerate("RGB")}
    header = {"compression": OpenEXR.ZIP_COMPRESSION, "type": OpenEXR.scanlineimage}

    def write(tmp: str) -> None:
        with OpenEXR.File(header, channels) as f:
            f.write(tmp)

    return _atomic(path, write, suffix=".exr")


def read_exr(path: str | os.PathLike) -> np.ndarray:
    """Read a single-part EXR as float32: HxW for one channel, HxWx3 for RGB(A)/XYZ.

    Raises :class:`FrameError` naming the file when it is missing, unreadable or has a channel
    layout this project does not use.
    """
    import OpenEXR

    path = Path(path)
    if not path.is_file():
        raise FrameError(f"{path}: file not found")
    try:
        with OpenEXR.File(str(path), separate_channels=True) as f:
            channels = {name: np.asarray(ch.pixels) for name, ch in f.channels().items()}
    except Exception as exc:  # the binding raises plain RuntimeError/ValueError on corrupt data
        raise FrameError(f"{path}: not a readable OpenEXR file ({exc})") from None
    if not channels:
        raise FrameError(f"{path}: EXR file has no channels")
    # Tools prefix layer names ("ViewLayer.Depth.Z"); match on the last component.
    short = {name.split(".")[-1]: arr for name, arr in channels.items()}
    for triple in (("R", "G", "B"), ("X", "Y", "Z")):
        if all(c in short for c in triple):
            return np.stack([short[c] for c in triple], axis=-1).astype(np.float32, copy=False)
    if len(channels) == 1:
        return next(iter(channels.values())).astype(np.float32, copy=False)
    for c in ("Y", "Z", "V", "R"):
        if c in short:
            return short[c].astype(np.float32, copy=False)
    raise FrameError(f"{path}: unexpected EXR channels {sorted(channels)}")


# --------------------------------------------------------------------------- PNG


def _imwrite(path: Path, image: np.ndarray) -> Path:
    import cv2

    def write(tmp: str) -> None:
        if not cv2.imwrite(tmp, image):
            raise FrameError(f"{path}: OpenCV could not write the image")

    return _atomic(path, write, suffix=".png")


def write_png16(path: str | os.PathLike, array: np.ndarray) -> Path:
    """Write a single-channel uint16 PNG atomically (e.g. depth in millimetres, instance ids)."""
    array = np.asarray(array)
    if array.ndim != 2 or array.dtype != np.uint16:
        raise ValueError(f"{path}: write_png16 takes an HxW uint16 array, got {array.dtype} {array.shape}")
    return _imwrite(Path(path), array)


def _imread(path: str | os.PathLike, flags: int | None = None) -> np.ndarray:
    """``cv2.imread`` with errors that name the file (OpenCV itself returns None silently)."""
    import cv2

    path = Path(path)
    if not path.is_file():
        raise FrameError(f"{path}: file not found")
    image = cv2.imread(str(path), cv2.IMREAD_UNCHANGED if flags is None else flags)
    if image is None:
        raise FrameError(f"{path}: not a readable image (corrupt or unsupported format)")
    return image


def read_png16(path: str | os.PathLike) -> np.ndarray:
    """Read a single-channel 16-bit PNG as HxW uint16; errors name the file."""
    image = _imread(path)
    if image.ndim != 2 or image.dtype != np.uint16:
        raise FrameError(f"{path}: expected a single-channel 16-bit PNG, got {image.dtype} {image.shape}")
    return image


def write_rgb(path: str | os.PathLike, rgb: np.ndarray) -> Path:
    """Write an HxWx3 uint8 RGB image (PNG or JPEG by suffix) atomically."""
    import cv2

    rgb = np.asarray(rgb)
    if rgb.ndim != 3 or rgb.shape[2] != 3 or rgb.dtype != np.uint8:
        raise ValueError(f"{path}: write_rgb takes HxWx3 uint8, got {rgb.dtype} {rgb.shape}")
    path = Path(path)

    def write(tmp: str) -> None:
        if not cv2.imwrite(tmp, cv2.cvtColor(rgb, cv2.COLOR_RGB2BGR)):
            raise FrameError(f"{path}: OpenCV could not write the image")

    return _atomic(path, write, suffix=path.suffix)


def read_rgb(path: str | os.PathLike) -> np.ndarray:
    """Read an 8-bit colour image (PNG/JPEG) as HxWx3 uint8 RGB; errors name the file."""
    import cv2

    return cv2.cvtColor(_imread(path, cv2.IMREAD_COLOR), cv2.COLOR_BGR2RGB)


def read_mask(path: str | os.PathLike) -> np.ndarray:
    """Read an 8-bit mask PNG as HxW bool (non-zero = True)."""
    image = _imread(path)
    if image.ndim == 3:
        image = image[:, :, 0]
    return image > 0


def write_mask(path: str | os.PathLike, mask: np.ndarray) -> Path:
    """Write an HxW bool mask as 8-bit PNG (255 = True) atomically."""
    mask = np.asarray(mask)
    if mask.ndim != 2:
        raise ValueError(f"{path}: write_mask takes HxW, got shape {mask.shape}")
    return _imwrite(Path(path), np.where(mask, 255, 0).astype(np.uint8))
