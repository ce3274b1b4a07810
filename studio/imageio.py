"""EXR and PNG I/O in plain numpy + zlib, for Blender's bundled Python (no OpenEXR, no cv2).

- :func:`read_exr_channels` reads the scanline EXR files Blender writes (single- or multi-part,
  NONE/RLE/ZIPS/ZIP compression, half/float/uint channels) into ``{channel name: HxW array}``.
- :func:`write_exr` writes a single-part float32 ZIP-compressed EXR: an HxW map as one channel
  ``Y``, an HxWx3 map as channels ``R``, ``G``, ``B``, exactly what ``sensors.io.read_exr`` expects.
- :func:`write_png` writes 8- or 16-bit greyscale / RGB PNGs.

Both writers are atomic (temporary name beside the target, then ``os.replace``).
"""

from __future__ import annotations

import os
import struct
import zlib
from pathlib import Path

import numpy as np

_MAGIC = 20000630
_LINES_PER_BLOCK = {0: 1, 1: 1, 2: 1, 3: 16}
_PIXEL_DTYPES = {0: np.dtype("<u4"), 1: np.dtype("<f2"), 2: np.dtype("<f4")}


class ExrFormatError(ValueError):
    """An EXR file uses a feature this reader does not support, or is corrupt."""


def _atomic_write(path: Path, data: bytes) -> None:
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(f".{path.name}.tmp-{os.getpid()}")
    try:
        with open(tmp, "wb") as f:
            f.write(data)
        os.replace(tmp, path)
    except BaseException:
        if tmp.exists():
            tmp.unlink()
        raise


# --------------------------------------------------------------------------- EXR reading


def _read_header(buf: bytes, pos: int, path) -> tuple[dict, int]:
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
        value = buf[pos : pos + size]
        pos += size
        header[name] = (type_name, value)


def _parse_channels(value: bytes) -> list[tuple[str, int]]:
    channels, pos = [], 0
    while value[pos] != 0:
        end = value.index(b"\0", pos)
        name = value[pos:end].decode("utf-8")
        pixel_type, _plinear, xs, ys = struct.unpack_from("<iB3xii", value, end + 1)
        if xs != 1 or ys != 1:
            raise ExrFormatError(f"channel {name}: subsampled channels are not supported")
        channels.append((name, pixel_type))
        pos = end + 1 + 16
    return channels


def _undo_zip(raw: bytes) -> bytes:
    data = np.frombuffer(zlib.decompress(raw), dtype=np.uint8)
    # Predictor: stored bytes are differences + 128 (mod 256).
    t = np.cumsum(data.astype(np.int64) - 128 + np.r_[128, np.zeros(len(data) - 1, np.int64)])
    t = (t & 0xFF).astype(np.uint8) if len(data) else data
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
    t = np.frombuffer(bytes(out[:expected]), dtype=np.uint8)
    t = (np.cumsum(t.astype(np.int64) - 128 + np.r_[128, np.zeros(len(t) - 1, np.int64)]) & 0xFF).astype(
        np.uint8
    )
    half = (len(t) + 1) // 2
    res = np.empty_like(t)
    res[0::2], res[1::2] = t[:half], t[half:]
    return res.tobytes()


def read_exr_channels(path: str | os.PathLike) -> dict[str, np.ndarray]:
    """All channels of a scanline EXR (every part) as ``{name: HxW float32/uint32}``."""
    path = Path(path)
    buf = path.read_bytes()
    magic, version = struct.unpack_from("<ii", buf, 0)
    if magic != _MAGIC:
        raise ExrFormatError(f"{path}: not an OpenEXR file")
    if version & 0x200 or version & 0x800:
        raise ExrFormatError(f"{path}: tiled/deep EXR not supported")
    multipart = bool(version & 0x1000)
    pos = 8
    headers = []
    while True:
        header, pos = _read_header(buf, pos, path)
        headers.append(header)
        if not multipart:
            break
        if buf[pos] == 0:
            pos += 1
            break
    parts = []
    for h in headers:
        chans = _parse_channels(h["channels"][1])
        comp = h["compression"][1][0]
        if comp not in _LINES_PER_BLOCK:
            raise ExrFormatError(f"{path}: compression {comp} not supported (write NONE/RLE/ZIPS/ZIP)")
        xmin, ymin, xmax, ymax = struct.unpack("<iiii", h["dataWindow"][1])
        lpb = _LINES_PER_BLOCK[comp]
        height, width = ymax - ymin + 1, xmax - xmin + 1
        n_chunks = (height + lpb - 1) // lpb
        if "chunkCount" in h:
            n_chunks = struct.unpack("<i", h["chunkCount"][1])[0]
        offsets = struct.unpack_from(f"<{n_chunks}Q", buf, pos)
        pos += 8 * n_chunks
        arrays = {name: np.zeros((height, width), dtype=_PIXEL_DTYPES[pt]) for name, pt in chans}
        parts.append((chans, comp, xmin, ymin, width, height, lpb, offsets, arrays))
    for chans, comp, _xmin, ymin, width, height, lpb, offsets, arrays in parts:
        for off in offsets:
            p = off + (4 if multipart else 0)
            y, size = struct.unpack_from("<ii", buf, p)
            raw = buf[p + 8 : p + 8 + size]
            rows = min(lpb, ymin + height - y)
            expected = rows * width * sum(_PIXEL_DTYPES[pt].itemsize for _, pt in chans)
            if size == expected or comp == 0:
                data = raw
            elif comp in (2, 3):
                data = _undo_zip(raw)
            else:
                data = _undo_rle(raw, expected)
            if len(data) != expected:
                raise ExrFormatError(
                    f"{path}: chunk at y={y} decodes to {len(data)} bytes, expected {expected}"
                )
            q = 0
            for r in range(rows):
                for name, pt in chans:
                    dt = _PIXEL_DTYPES[pt]
                    n = width * dt.itemsize
                    arrays[name][y - ymin + r] = np.frombuffer(data, dtype=dt, count=width, offset=q)
                    q += n
    out = {}
    for *_, arrays in parts:
        for name, arr in arrays.items():
            out[name] = arr.astype(np.float32) if arr.dtype.kind == "f" else arr
    return out


# --------------------------------------------------------------------------- EXR writing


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
    """Bytes of a single-part float32 ZIP EXR of an HxW (``Y``) or HxWx3 (``R,G,B``) array."""
    a = np.asarray(array, dtype=np.float32)
    if a.ndim == 3 and a.shape[2] == 1:
        a = a[:, :, 0]
    if a.ndim == 2:
        chans = {"Y": a}
    elif a.ndim == 3 and a.shape[2] == 3:
        chans = {"R": a[:, :, 0], "G": a[:, :, 1], "B": a[:, :, 2]}
    else:
        raise ValueError(f"write_exr takes HxW or HxWx3, got shape {a.shape}")
    if not np.isfinite(a).all():
        raise ValueError("refusing to write NaN/inf to EXR (0 means 'no value')")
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
    start = 8 + len(header) + 8 * len(chunks)
    offsets, pos = [], start
    for c in chunks:
        offsets.append(pos)
        pos += len(c)
    return (
        struct.pack("<ii", _MAGIC, 2) + header + struct.pack(f"<{len(offsets)}Q", *offsets) + b"".join(chunks)
    )


def write_exr(path: str | os.PathLike, array: np.ndarray) -> Path:
    """Write ``array`` (HxW or HxWx3) as a float32 EXR atomically (see :func:`encode_exr`)."""
    path = Path(path)
    try:
        data = encode_exr(array)
    except ValueError as exc:
        raise ValueError(f"{path}: {exc}") from None
    _atomic_write(path, data)
    return path


# --------------------------------------------------------------------------- PNG


def _chunk(kind: bytes, data: bytes) -> bytes:
    return (
        struct.pack(">I", len(data)) + kind + data + struct.pack(">I", zlib.crc32(kind + data) & 0xFFFFFFFF)
    )


def encode_png(array: np.ndarray) -> bytes:
    """PNG bytes of HxW or HxWx3 uint8/uint16 (greyscale / RGB)."""
    a = np.asarray(array)
    if a.dtype not in (np.uint8, np.uint16) or a.ndim not in (2, 3) or (a.ndim == 3 and a.shape[2] != 3):
        raise ValueError(f"write_png takes HxW or HxWx3 uint8/uint16, got {a.dtype} {a.shape}")
    h, w = a.shape[:2]
    depth = 8 if a.dtype == np.uint8 else 16
    color_type = 0 if a.ndim == 2 else 2
    rows = a.astype(">u2" if depth == 16 else np.uint8).reshape(h, -1).view(np.uint8)
    raw = np.concatenate([np.zeros((h, 1), np.uint8), rows], axis=1).tobytes()
    ihdr = struct.pack(">IIBBBBB", w, h, depth, color_type, 0, 0, 0)
    return (
        b"\x89PNG\r\n\x1a\n"
        + _chunk(b"IHDR", ihdr)
        + _chunk(b"IDAT", zlib.compress(raw, 6))
        + _chunk(b"IEND", b"")
    )


def write_png(path: str | os.PathLike, array: np.ndarray) -> Path:
    """Write ``array`` as PNG atomically (see :func:`encode_png`)."""
    path = Path(path)
    try:
        data = encode_png(array)
    except ValueError as exc:
        raise ValueError(f"{path}: {exc}") from None
    _atomic_write(path, data)
    return path
