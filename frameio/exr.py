"""OpenEXR in plain numpy + zlib (Blender's bundled Python has no OpenEXR module).

- :func:`encode_exr` / :func:`write_exr`: single-part scanline float32 EXR, ZIP compression
  (16 lines per block): an HxW map as one channel ``Y``, an HxWx3 map as ``R``, ``G``, ``B``.
  Files are bit-exact float32 and read back identically by the OpenEXR library (tested).
- :func:`decode_exr_channels` / :func:`read_exr_channels`: every channel of a scanline EXR
  (single- or multi-part, NONE / RLE / ZIPS / ZIP compression, half / float / uint pixels), which
  covers what Blender and this project write. Files with another compression (PIZ, PXR24, B44,
  DWA) or tiles are read through the OpenEXR library when it is installed, else refused with the
  file named.
- :func:`read_exr`: the project's map layout (``docs/format.md``): HxW for a scalar map, HxWx3 for
  ``R,G,B`` or ``X,Y,Z``; layer prefixes such as ``ViewLayer.Depth.Z`` are matched on their last
  component; half floats are promoted to float32.
"""

from __future__ import annotations

import os
import struct
import zlib
from pathlib import Path

import numpy as np

from frameio.atomic import atomic_write_encoded
from frameio.errors import FrameError

_MAGIC = 20000630
_LINES_PER_BLOCK = {0: 1, 1: 1, 2: 1, 3: 16}  # NONE, RLE, ZIPS, ZIP
_PIXEL_DTYPES = {0: np.dtype("<u4"), 1: np.dtype("<f2"), 2: np.dtype("<f4")}


class ExrUnsupported(FrameError):
    """A valid EXR that uses a feature the numpy decoder does not implement."""


# --------------------------------------------------------------------------- decoding


def _read_header(buf: bytes, pos: int) -> tuple[dict, int]:
    header = {}
    while True:
        end = buf.index(b"\0", pos)
        name = buf[pos:end].decode("latin-1")
        pos = end + 1
        if not name:
            return header, pos
        end = buf.index(b"\0", pos)
        type_name = buf[pos:end].decode("latin-1")
        pos = end + 1
        (size,) = struct.unpack_from("<i", buf, pos)
        pos += 4
        header[name] = (type_name, buf[pos : pos + size])
        pos += size


def _parse_channels(value: bytes) -> list[tuple[str, int]]:
    channels, pos = [], 0
    while value[pos] != 0:
        end = value.index(b"\0", pos)
        name = value[pos:end].decode("utf-8")
        pixel_type, _plinear, xs, ys = struct.unpack_from("<iB3xii", value, end + 1)
        if xs != 1 or ys != 1:
            raise ExrUnsupported(f"channel {name}: subsampled channels")
        channels.append((name, pixel_type))
        pos = end + 1 + 16
    return channels


def _unpredict(t: np.ndarray) -> bytes:
    """Undo the EXR byte predictor (differences + 128) and the even/odd byte split."""
    if len(t):
        t = np.cumsum(t.astype(np.int64) - 128 + np.r_[128, np.zeros(len(t) - 1, np.int64)]) & 0xFF
        t = t.astype(np.uint8)
    half = (len(t) + 1) // 2
    out = np.empty_like(t)
    out[0::2], out[1::2] = t[:half], t[half:]
    return out.tobytes()


def _undo_rle(raw: bytes, expected: int) -> bytes:
    out = bytearray()
    i = 0
    while i < len(raw):
        n = struct.unpack_from("<b", raw, i)[0]
        i += 1
        if n < 0:
            out += raw[i : i - n]
            i -= n
        else:
            out += raw[i : i + 1] * (n + 1)
            i += 1
    return _unpredict(np.frombuffer(bytes(out[:expected]), dtype=np.uint8))


def _decode_part(buf: bytes, header: dict, offsets, multipart: bool) -> dict[str, np.ndarray]:
    chans = _parse_channels(header["channels"][1])
    comp = header["compression"][1][0]
    xmin, ymin, xmax, ymax = struct.unpack("<iiii", header["dataWindow"][1])
    lpb = _LINES_PER_BLOCK[comp]
    height, width = ymax - ymin + 1, xmax - xmin + 1
    arrays = {name: np.zeros((height, width), dtype=_PIXEL_DTYPES[pt]) for name, pt in chans}
    for off in offsets:
        p = off + (4 if multipart else 0)
        y, size = struct.unpack_from("<ii", buf, p)
        raw = buf[p + 8 : p + 8 + size]
        rows = min(lpb, ymin + height - y)
        expected = rows * width * sum(_PIXEL_DTYPES[pt].itemsize for _, pt in chans)
        if size == expected or comp == 0:
            data = raw
        elif comp in (2, 3):
            data = _unpredict(np.frombuffer(zlib.decompress(raw), dtype=np.uint8))
        else:
            data = _undo_rle(raw, expected)
        if len(data) != expected:
            raise FrameError(f"chunk at y={y} decodes to {len(data)} bytes, expected {expected}")
        q = 0
        for r in range(rows):
            for name, pt in chans:
                dt = _PIXEL_DTYPES[pt]
                arrays[name][y - ymin + r] = np.frombuffer(data, dtype=dt, count=width, offset=q)
                q += width * dt.itemsize
    return arrays


def decode_exr_channels(buf: bytes) -> dict[str, np.ndarray]:
    """Every channel of the scanline EXR in ``buf`` as ``{name: HxW float32 | uint32}``.

    Raises :class:`ExrUnsupported` for tiled/deep files and compressions other than
    NONE/RLE/ZIPS/ZIP, :class:`FrameError` for data that is not a valid EXR.
    """
    if len(buf) < 8 or struct.unpack_from("<i", buf, 0)[0] != _MAGIC:
        raise FrameError("not an OpenEXR file (bad magic number)")
    version = struct.unpack_from("<i", buf, 4)[0]
    if version & 0x200 or version & 0x800:
        raise ExrUnsupported("tiled or deep EXR")
    multipart = bool(version & 0x1000)
    try:
        pos, headers = 8, []
        while True:
            header, pos = _read_header(buf, pos)
            headers.append(header)
            if not multipart:
                break
            if buf[pos] == 0:
                pos += 1
                break
        parts = []
        for h in headers:
            comp = h["compression"][1][0]
            if comp not in _LINES_PER_BLOCK:
                raise ExrUnsupported(f"compression type {comp}")
            ymin, ymax = struct.unpack("<iiii", h["dataWindow"][1])[1::2]
            n_chunks = (ymax - ymin + _LINES_PER_BLOCK[comp]) // _LINES_PER_BLOCK[comp]
            if "chunkCount" in h:
                n_chunks = struct.unpack("<i", h["chunkCount"][1])[0]
            parts.append((h, struct.unpack_from(f"<{n_chunks}Q", buf, pos)))
            pos += 8 * n_chunks
        out = {}
        for h, offsets in parts:
            for name, arr in _decode_part(buf, h, offsets, multipart).items():
                out[name] = arr.astype(np.float32) if arr.dtype.kind == "f" else arr
        return out
    except ExrUnsupported:
        raise
    except (KeyError, IndexError, ValueError, struct.error, zlib.error) as exc:
        raise FrameError(f"corrupt or truncated EXR ({exc})") from None


def _read_with_openexr(path: Path) -> dict[str, np.ndarray]:
    import OpenEXR  # optional: only for compressions the numpy decoder does not implement

    with OpenEXR.File(str(path), separate_channels=True) as f:
        return {name: np.asarray(ch.pixels) for name, ch in f.channels().items()}


def read_exr_channels(path: str | os.PathLike) -> dict[str, np.ndarray]:
    """All channels of an EXR file (every part) as ``{name: HxW array}``; errors name the file."""
    path = Path(path)
    if not path.is_file():
        raise FrameError(f"{path}: file not found")
    try:
        return decode_exr_channels(path.read_bytes())
    except ExrUnsupported as exc:
        try:
            return _read_with_openexr(path)
        except ImportError:
            raise FrameError(f"{path}: {exc} needs the OpenEXR package (pip install OpenEXR)") from None
        except Exception as exc2:
            raise FrameError(f"{path}: not a readable OpenEXR file ({exc2})") from None
    except FrameError as exc:
        raise FrameError(f"{path}: {exc}") from None


def channels_to_map(channels: dict[str, np.ndarray], path: str | os.PathLike = "EXR") -> np.ndarray:
    """The project's map layout of a channel dict: HxW (one channel) or HxWx3 (RGB / XYZ)."""
    if not channels:
        raise FrameError(f"{path}: EXR file has no channels")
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


def decode_exr(buf: bytes, source: str | os.PathLike = "EXR") -> np.ndarray:
    """Decode EXR bytes to the project's map layout (see :func:`read_exr`); errors name ``source``."""
    try:
        return channels_to_map(decode_exr_channels(buf), source)
    except FrameError as exc:
        message = str(exc)
        raise FrameError(message if message.startswith(str(source)) else f"{source}: {message}") from None


def read_exr(path: str | os.PathLike) -> np.ndarray:
    """Read a float map: HxW float32 for one channel, HxWx3 for RGB(A)/XYZ; errors name the file."""
    return channels_to_map(read_exr_channels(path), path)


# --------------------------------------------------------------------------- encoding


def _attr(name: str, type_name: str, value: bytes) -> bytes:
    return name.encode() + b"\0" + type_name.encode() + b"\0" + struct.pack("<i", len(value)) + value


def _zip_block(data: bytes) -> bytes:
    a = np.frombuffer(data, dtype=np.uint8)
    t = np.concatenate([a[0::2], a[1::2]])
    d = t.astype(np.int16)
    d[1:] = (t[1:].astype(np.int16) - t[:-1].astype(np.int16) + 128) & 0xFF
    packed = zlib.compress(d.astype(np.uint8).tobytes(), 4)
    return packed if len(packed) < len(data) else data


def encode_exr(array: np.ndarray) -> bytes:
    """Bytes of a single-part float32 ZIP EXR of an HxW (``Y``) or HxWx3 (``R,G,B``) array.

    NaN and inf are refused: on disk "no value" is 0 (``docs/format.md``).
    """
    a = np.asarray(array, dtype=np.float32)
    if a.ndim == 3 and a.shape[2] == 1:
        a = a[:, :, 0]
    # Preconditions on a map our code made (readers refuse bad files with FrameError): plain ValueErrors.
    if a.ndim == 2:
        chans = {"Y": a}
    elif a.ndim == 3 and a.shape[2] == 3:
        chans = {"R": a[:, :, 0], "G": a[:, :, 1], "B": a[:, :, 2]}
    else:
        raise ValueError(f"write_exr takes HxW or HxWx3, got shape {a.shape}")
    if a.size == 0:
        raise ValueError("write_exr takes a non-empty map")
    if not np.isfinite(a).all():
        raise ValueError("refusing to write NaN/inf to EXR (use 0 for 'no value')")
    h, w = a.shape[:2]
    names = sorted(chans)
    chlist = b"".join(n.encode() + b"\0" + struct.pack("<iB3xii", 2, 0, 1, 1) for n in names) + b"\0"
    box = struct.pack("<iiii", 0, 0, w - 1, h - 1)
    header = (
        b"".join(
            [
                _attr("channels", "chlist", chlist),
                _attr("compression", "compression", bytes([3])),
                _attr("dataWindow", "box2i", box),
                _attr("displayWindow", "box2i", box),
                _attr("lineOrder", "lineOrder", bytes([0])),
                _attr("pixelAspectRatio", "float", struct.pack("<f", 1.0)),
                _attr("screenWindowCenter", "v2f", struct.pack("<ff", 0.0, 0.0)),
                _attr("screenWindowWidth", "float", struct.pack("<f", 1.0)),
            ]
        )
        + b"\0"
    )
    planes = np.stack([chans[n] for n in names], axis=1).astype("<f4")  # (H, C, W)
    chunks = []
    for y in range(0, h, 16):
        block = _zip_block(planes[y : y + 16].tobytes())
        chunks.append(struct.pack("<ii", y, len(block)) + block)
    offsets, pos = [], 8 + len(header) + 8 * len(chunks)
    for c in chunks:
        offsets.append(pos)
        pos += len(c)
    return (
        struct.pack("<ii", _MAGIC, 2) + header + struct.pack(f"<{len(offsets)}Q", *offsets) + b"".join(chunks)
    )


def write_exr(path: str | os.PathLike, array: np.ndarray) -> Path:
    """Write ``array`` (HxW or HxWx3) as a float32 EXR atomically (see :func:`encode_exr`)."""
    return atomic_write_encoded(path, encode_exr, array)
