"""PNG (and binary Netpbm) in plain numpy + zlib, with OpenCV as an optional fast decoder.

- :func:`encode_png` / :func:`write_png`: 8- or 16-bit greyscale, RGB or RGBA, with per-row
  adaptive filtering (the libpng heuristic: the filter with the smallest sum of absolute values),
  so files are about as small as OpenCV's. Deterministic bytes for the same array.
- :func:`decode_png`: every standard non-interlaced PNG (greyscale, RGB, palette, with alpha;
  1-16 bits; all five row filters). Interlaced files need OpenCV.
- :func:`read_image` decodes with OpenCV when it can be imported (it is much faster on
  Paeth-filtered rows) and with :func:`decode_png` otherwise, e.g. inside Blender; both give the
  same array (tested). JPEG and other lossy formats need OpenCV.

Arrays are in RGB(A) channel order, never OpenCV's BGR.
"""

from __future__ import annotations

import os
import struct
import zlib
from pathlib import Path

import numpy as np

from frameio.atomic import atomic_write, atomic_write_encoded
from frameio.errors import FrameError

_SIGNATURE = b"\x89PNG\r\n\x1a\n"
_CHANNELS = {0: 1, 2: 3, 3: 1, 4: 2, 6: 4}  # colour type -> samples per pixel


# --------------------------------------------------------------------------- encoding


def _chunk(kind: bytes, data: bytes) -> bytes:
    crc = zlib.crc32(kind + data) & 0xFFFFFFFF
    return struct.pack(">I", len(data)) + kind + data + struct.pack(">I", crc)


def _filter_rows(rows: np.ndarray, bpp: int) -> np.ndarray:
    """Filter every row with the cheapest of the five PNG filters; returns (H, 1 + stride) uint8."""
    x = rows.astype(np.int16)
    a = np.zeros_like(x)
    a[:, bpp:] = x[:, :-bpp]
    b = np.zeros_like(x)
    b[1:] = x[:-1]
    c = np.zeros_like(x)
    c[1:, bpp:] = x[:-1, :-bpp]
    p = a + b - c
    pa, pb, pc = np.abs(p - a), np.abs(p - b), np.abs(p - c)
    paeth = np.where((pa <= pb) & (pa <= pc), a, np.where(pb <= pc, b, c))
    candidates = np.stack([x, x - a, x - b, x - ((a + b) >> 1), x - paeth]) & 0xFF  # (5, H, stride)
    signed = np.where(candidates > 127, 256 - candidates, candidates)  # |value| as a signed byte
    best = np.argmin(signed.sum(axis=2), axis=0)  # (H,)
    chosen = np.take_along_axis(candidates, best[None, :, None], axis=0)[0].astype(np.uint8)
    return np.concatenate([best.astype(np.uint8)[:, None], chosen], axis=1)


def encode_png(array: np.ndarray, level: int = 6) -> bytes:
    """PNG bytes of HxW, HxWx3 or HxWx4 uint8/uint16 (greyscale / RGB / RGBA)."""
    a = np.asarray(array)
    if a.ndim == 3 and a.shape[2] == 1:
        a = a[:, :, 0]
    # The writers' checks are preconditions on arrays our code made (readers refuse bad files with
    # FrameError): a failure is a bug, so they stay plain ValueErrors.
    if (
        a.dtype not in (np.uint8, np.uint16)
        or a.ndim not in (2, 3)
        or (a.ndim == 3 and a.shape[2] not in (3, 4))
    ):
        raise ValueError(f"write_png takes HxW, HxWx3 or HxWx4 uint8/uint16, got {a.dtype} {a.shape}")
    if a.size == 0:
        raise ValueError("write_png takes a non-empty image")
    h, w = a.shape[:2]
    depth = 8 if a.dtype == np.uint8 else 16
    color_type = {2: 0, 3: {3: 2, 4: 6}.get(a.shape[-1])}[a.ndim]
    channels = _CHANNELS[color_type]
    rows = np.ascontiguousarray(a.astype(">u2") if depth == 16 else a).reshape(h, -1).view(np.uint8)
    raw = _filter_rows(rows, channels * depth // 8).tobytes()
    ihdr = struct.pack(">IIBBBBB", w, h, depth, color_type, 0, 0, 0)
    return (
        _SIGNATURE + _chunk(b"IHDR", ihdr) + _chunk(b"IDAT", zlib.compress(raw, level)) + _chunk(b"IEND", b"")
    )


def write_png(path: str | os.PathLike, array: np.ndarray) -> Path:
    """Write ``array`` as PNG atomically (see :func:`encode_png`)."""
    return atomic_write_encoded(path, encode_png, array)


# --------------------------------------------------------------------------- decoding


def _paeth_row(line: np.ndarray, prev: np.ndarray, bpp: int) -> np.ndarray:
    out = line.astype(np.int32)
    up = prev.astype(np.int32)
    for i in range(len(out)):
        a = int(out[i - bpp]) if i >= bpp else 0
        b = int(up[i])
        c = int(up[i - bpp]) if i >= bpp else 0
        p = a + b - c
        pa, pb, pc = abs(p - a), abs(p - b), abs(p - c)
        pred = a if (pa <= pb and pa <= pc) else (b if pb <= pc else c)
        out[i] = (out[i] + pred) & 0xFF
    return out.astype(np.uint8)


def _sub_row(line: np.ndarray, bpp: int) -> np.ndarray:
    # A row is whole pixels (bpp = 1 below 8 bits), so the Sub filter is a per-channel cumsum mod 256.
    return np.cumsum(line.reshape(-1, bpp), axis=0, dtype=np.uint8).reshape(-1)


def _average_row(line: np.ndarray, prev: np.ndarray, bpp: int) -> np.ndarray:
    out = line.astype(np.int32)
    up = prev.astype(np.int32)
    for i in range(len(out)):
        left = int(out[i - bpp]) if i >= bpp else 0
        out[i] = (out[i] + ((left + up[i]) >> 1)) & 0xFF
    return out.astype(np.uint8)


def _unfilter(data: np.ndarray, h: int, stride: int, bpp: int) -> np.ndarray:
    data = data.reshape(h, stride + 1)
    rows = np.empty((h, stride), np.uint8)
    prev = np.zeros(stride, np.uint8)
    for y in range(h):
        kind, line = int(data[y, 0]), data[y, 1:]
        if kind == 0:
            cur = line
        elif kind == 1:
            cur = _sub_row(line, bpp)
        elif kind == 2:
            cur = (line.astype(np.uint16) + prev).astype(np.uint8)
        elif kind == 3:
            cur = _average_row(line, prev, bpp)
        elif kind == 4:
            cur = _paeth_row(line, prev, bpp)
        else:
            raise FrameError(f"row {y} has an invalid PNG filter type {kind}")
        rows[y] = cur
        prev = cur
    return rows


def decode_png(buf: bytes) -> np.ndarray:
    """Decode PNG bytes to HxW, HxWx2/3/4 uint8 or uint16 (palette images expand to RGB(A))."""
    if not buf.startswith(_SIGNATURE):
        raise FrameError("not a PNG file (bad signature)")
    pos, idat, palette, trns, ihdr = 8, [], None, None, None
    try:
        while pos < len(buf):
            (length,) = struct.unpack_from(">I", buf, pos)
            kind = buf[pos + 4 : pos + 8]
            data = buf[pos + 8 : pos + 8 + length]
            pos += 12 + length
            if kind == b"IHDR":
                ihdr = struct.unpack(">IIBBBBB", data)
            elif kind == b"PLTE":
                palette = np.frombuffer(data, np.uint8).reshape(-1, 3)
            elif kind == b"tRNS":
                trns = np.frombuffer(data, np.uint8)
            elif kind == b"IDAT":
                idat.append(data)
            elif kind == b"IEND":
                break
        if ihdr is None:
            raise FrameError("PNG has no IHDR chunk")
        w, h, depth, color_type, _comp, _filt, interlace = ihdr
        if interlace:
            raise FrameError("interlaced PNG needs OpenCV (pip install opencv-python-headless)")
        if color_type not in _CHANNELS or depth not in (1, 2, 4, 8, 16):
            raise FrameError(f"unsupported PNG colour type {color_type} / bit depth {depth}")
        samples = _CHANNELS[color_type]
        stride = (w * samples * depth + 7) // 8
        raw = np.frombuffer(zlib.decompress(b"".join(idat)), np.uint8)
        if raw.size != h * (stride + 1):
            raise FrameError(f"PNG image data is {raw.size} bytes, expected {h * (stride + 1)}")
    except (struct.error, zlib.error, ValueError) as exc:
        if isinstance(exc, FrameError):
            raise
        raise FrameError(f"corrupt or truncated PNG ({exc})") from None
    rows = _unfilter(raw, h, stride, max(1, samples * depth // 8))
    if depth == 16:
        pixels = rows.view(">u2").astype(np.uint16).reshape(h, w, samples)
    elif depth == 8:
        pixels = rows.reshape(h, w, samples)
    else:
        bits = np.unpackbits(rows, axis=1).reshape(h, -1, depth)[:, : w * samples]
        weights = (1 << np.arange(depth - 1, -1, -1)).astype(np.uint8)
        pixels = (bits * weights).sum(axis=2).astype(np.uint8).reshape(h, w, samples)
        if color_type == 0:  # scale grey to 8 bits as every decoder does
            pixels = (pixels.astype(np.uint16) * 255 // ((1 << depth) - 1)).astype(np.uint8)
    if color_type == 3:
        if palette is None:
            raise FrameError("palette PNG without a PLTE chunk")
        index = pixels[:, :, 0]
        rgb = palette[np.minimum(index, len(palette) - 1)]
        if trns is not None:
            alpha = np.full(len(palette), 255, np.uint8)
            alpha[: len(trns)] = trns[: len(palette)]
            return np.concatenate([rgb, alpha[index][:, :, None]], axis=2)
        return rgb
    return pixels[:, :, 0] if samples == 1 else pixels


def decode_netpbm(buf: bytes) -> np.ndarray:
    """Decode a binary PGM (P5) or PPM (P6), 8 or 16 bits (big-endian), to HxW or HxWx3."""
    magic = buf[:2]
    if magic not in (b"P5", b"P6"):
        raise FrameError("not a binary PGM/PPM file (P5/P6)")
    fields, pos = [], 2
    while len(fields) < 3:
        while buf[pos : pos + 1].isspace():
            pos += 1
        if buf[pos : pos + 1] == b"#":
            pos = buf.index(b"\n", pos) + 1
            continue
        end = pos
        while not buf[end : end + 1].isspace():
            end += 1
        fields.append(int(buf[pos:end]))
        pos = end
    pos += 1  # exactly one whitespace byte after maxval
    w, h, maxval = fields
    channels = 1 if magic == b"P5" else 3
    dtype = np.dtype(">u2") if maxval > 255 else np.dtype(np.uint8)
    n = w * h * channels
    if len(buf) - pos < n * dtype.itemsize:
        raise FrameError(f"Netpbm data is truncated ({len(buf) - pos} bytes for {w}x{h}x{channels})")
    pixels = np.frombuffer(buf, dtype=dtype, count=n, offset=pos).astype(dtype.newbyteorder("="))
    return pixels.reshape(h, w) if channels == 1 else pixels.reshape(h, w, 3)


# --------------------------------------------------------------------------- files


def _cv2():
    try:
        import cv2
    except ImportError:
        return None
    return cv2


def decode_image(buf: bytes, source: str | os.PathLike = "image") -> np.ndarray:
    """Decode image bytes as stored: HxW or HxWxC (RGB(A) order), uint8 or uint16.

    PNG and binary PGM/PPM decode without OpenCV; JPEG and the rest need it. Errors name ``source``.
    """
    cv2 = _cv2()
    if cv2 is not None:
        image = cv2.imdecode(np.frombuffer(buf, np.uint8), cv2.IMREAD_UNCHANGED) if buf else None
        if image is None:
            raise FrameError(f"{source}: not a readable image (corrupt or unsupported format)")
        if image.ndim == 3:
            code = {3: cv2.COLOR_BGR2RGB, 4: cv2.COLOR_BGRA2RGBA}.get(image.shape[2])
            image = cv2.cvtColor(image, code) if code is not None else image
        return image
    try:
        if buf.startswith(_SIGNATURE):
            return decode_png(buf)
        if buf[:2] in (b"P5", b"P6"):
            return decode_netpbm(buf)
    except FrameError as exc:
        raise FrameError(f"{source}: {exc}") from None
    raise FrameError(f"{source}: only PNG and PGM/PPM can be read without OpenCV")


def read_image(path: str | os.PathLike) -> np.ndarray:
    """Read an image file as stored (see :func:`decode_image`); errors name the file."""
    path = Path(path)
    if not path.is_file():
        raise FrameError(f"{path}: file not found")
    return decode_image(path.read_bytes(), path)


def as_rgb(image: np.ndarray) -> np.ndarray:
    """HxWx3 uint8 RGB of a decoded image (grey is replicated, alpha dropped, 16 bits -> 8)."""
    if image.dtype != np.uint8:
        image = (image >> 8).astype(np.uint8)  # 16-bit colour: keep the high byte, as OpenCV does
    if image.ndim == 2:
        image = np.repeat(image[:, :, None], 3, axis=2)
    elif image.shape[2] == 2:
        image = np.repeat(image[:, :, :1], 3, axis=2)
    return np.ascontiguousarray(image[:, :, :3])


def as_png16(image: np.ndarray, source: str | os.PathLike = "image") -> np.ndarray:
    """The HxW uint16 array of a decoded single-channel 16-bit image; errors name ``source``."""
    if image.ndim != 2 or image.dtype != np.uint16:
        raise FrameError(f"{source}: expected a single-channel 16-bit PNG, got {image.dtype} {image.shape}")
    return image


def as_mask(image: np.ndarray) -> np.ndarray:
    """HxW bool of a decoded mask image (non-zero in the first channel = True)."""
    return (image[:, :, 0] if image.ndim == 3 else image) > 0


def read_rgb(path: str | os.PathLike) -> np.ndarray:
    """Read an 8-bit colour image as HxWx3 uint8 RGB (grey is replicated, alpha dropped)."""
    return as_rgb(read_image(path))


def write_rgb(path: str | os.PathLike, rgb: np.ndarray, jpeg_quality: int = 95) -> Path:
    """Write an HxWx3 uint8 RGB image atomically: PNG natively, JPEG (``.jpg``/``.jpeg``) via OpenCV."""
    rgb = np.asarray(rgb)
    if rgb.ndim != 3 or rgb.shape[2] != 3 or rgb.dtype != np.uint8:
        raise ValueError(f"{path}: write_rgb takes HxWx3 uint8, got {rgb.dtype} {rgb.shape}")
    path = Path(path)
    if path.suffix.lower() == ".png":
        return write_png(path, rgb)
    cv2 = _cv2()
    if cv2 is None:
        raise FrameError(f"{path}: writing {path.suffix} needs OpenCV; use .png")

    def write(tmp: str) -> None:
        params = [cv2.IMWRITE_JPEG_QUALITY, int(jpeg_quality)]
        if not cv2.imwrite(tmp, cv2.cvtColor(rgb, cv2.COLOR_RGB2BGR), params):
            raise FrameError(f"{path}: OpenCV could not write the image")

    return atomic_write(path, write, suffix=path.suffix)


def read_png16(path: str | os.PathLike) -> np.ndarray:
    """Read a single-channel 16-bit PNG as HxW uint16 (depth in mm, ids); errors name the file."""
    return as_png16(read_image(path), path)


def write_png16(path: str | os.PathLike, array: np.ndarray) -> Path:
    """Write an HxW uint16 array as a 16-bit greyscale PNG atomically."""
    array = np.asarray(array)
    if array.ndim != 2 or array.dtype != np.uint16:
        raise ValueError(f"{path}: write_png16 takes an HxW uint16 array, got {array.dtype} {array.shape}")
    return write_png(path, array)


def read_mask(path: str | os.PathLike) -> np.ndarray:
    """Read a mask image as HxW bool (non-zero in the first channel = True)."""
    return as_mask(read_image(path))


def write_mask(path: str | os.PathLike, mask: np.ndarray) -> Path:
    """Write an HxW bool mask as an 8-bit PNG (255 = True) atomically."""
    mask = np.asarray(mask)
    if mask.ndim != 2:
        raise ValueError(f"{path}: write_mask takes HxW, got shape {mask.shape}")
    return write_png(path, np.where(mask, 255, 0).astype(np.uint8))
