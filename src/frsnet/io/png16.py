"""16-bit greyscale PNG: KITTI-convention disparity maps and millimetre depth maps.

KITTI stores disparity as ``uint16 = round(disparity * 256)`` with 0 meaning "no value", so the
resolution is 1/256 px and the range (0, 255.996] px. Depth maps use the same container with
``uint16 = round(depth_m * 1000)`` (millimetres, up to 65.535 m, 0 = no depth).

The encoder is a small explicit PNG writer (zlib + CRC, "Up" row filter) so the output is exactly
the 16-bit big-endian greyscale that KITTI's devkit and every image library read; decoding uses
Pillow (or OpenCV as a fallback).
"""
from __future__ import annotations

import os
import struct
import zlib
from pathlib import Path

import numpy as np

_PNG_SIGNATURE = b"\x89PNG\r\n\x1a\n"
ROWS = 256
"""Rows converted / encoded at a time (bounded scratch memory for maps of any size)."""
DISP_SCALE = 256.0  # KITTI: stored value per pixel of disparity
MAX_DISPARITY = 65535 / DISP_SCALE  # the largest disparity the 16-bit PNG holds (255.996 px)
DEPTH_SCALE = 1000.0  # stored value per metre (millimetres)


def _chunk(kind: bytes, payload: bytes) -> bytes:
    return struct.pack(">I", len(payload)) + kind + payload + struct.pack(">I", zlib.crc32(kind + payload))


def encode_png16(values: np.ndarray, text: dict[str, str] | None = None) -> bytes:
    """Encode a uint16 ``(H, W)`` array as a 16-bit greyscale PNG (bytes)."""
    a = np.asarray(values)
    if a.ndim != 2 or a.dtype != np.uint16:
        raise ValueError(f"encode_png16 expects a uint16 (H, W) array, got {a.dtype} {a.shape}")
    h, w = a.shape
    if h == 0 or w == 0:
        raise ValueError(f"encode_png16: empty array {a.shape}")
    # "Up" filter (type 2): each byte minus the byte above, modulo 256; the first row is unfiltered
    # relative to an implicit zero row. Smooth disparity maps compress far better this way.
    # Streamed ROWS rows at a time, so a 16K map needs a few MB of scratch, not a few copies of itself.
    z = zlib.compressobj(6)
    parts = []
    prev = np.zeros((1, 2 * w), np.uint8)
    for y0 in range(0, h, ROWS):
        raw = a[y0:y0 + ROWS].astype(">u2").view(np.uint8).reshape(-1, 2 * w)
        up = raw.copy()
        up[0] -= prev[0]
        up[1:] -= raw[:-1]
        prev = raw[-1:]
        parts.append(z.compress(np.concatenate([np.full((len(raw), 1), 2, np.uint8), up], axis=1).tobytes()))
    parts.append(z.flush())
    ihdr = struct.pack(">IIBBBBB", w, h, 16, 0, 0, 0, 0)  # 16-bit, greyscale, deflate, no interlace
    out = [_PNG_SIGNATURE, _chunk(b"IHDR", ihdr)]
    for key, val in (text or {}).items():
        out.append(_chunk(b"tEXt", key.encode("latin-1") + b"\0" + val.encode("latin-1")))
    out += [_chunk(b"IDAT", b"".join(parts)), _chunk(b"IEND", b"")]
    return b"".join(out)


def write_png16(path: str | os.PathLike, values: np.ndarray, text: dict[str, str] | None = None) -> None:
    """Write a uint16 ``(H, W)`` array as a 16-bit greyscale PNG, atomically."""
    from .atomic import atomic_write_bytes

    atomic_write_bytes(path, encode_png16(values, text))


def read_png16(path: str | os.PathLike) -> np.ndarray:
    """Read a 16-bit (or 8-bit) greyscale PNG as a uint16 ``(H, W)`` array (raw stored values)."""
    from PIL import Image

    path = Path(path)
    with Image.open(path) as img:
        if img.mode not in ("I;16", "I;16B", "I;16L", "I", "L"):
            raise ValueError(f"{path}: expected a greyscale PNG, got mode {img.mode}")
        arr = np.asarray(img)
    if arr.dtype != np.uint16:
        if arr.min(initial=0) < 0 or arr.max(initial=0) > 65535:
            raise ValueError(f"{path}: values outside the 16-bit range")
        arr = arr.astype(np.uint16)
    return arr


def _by_row_blocks(values: np.ndarray, encode) -> np.ndarray:
    """``encode`` (float64 block -> uint16 block) applied ROWS rows at a time: bounded scratch memory
    on maps of any size."""
    out = np.empty(values.shape, np.uint16)
    for y0 in range(0, values.shape[0], ROWS):
        out[y0:y0 + ROWS] = encode(values[y0:y0 + ROWS].astype(np.float64))
    return out


def disparity_to_uint16(disp: np.ndarray) -> np.ndarray:
    """KITTI encoding of a float disparity ``(H, W)`` in px: ``round(d * 256)``, 0 where invalid.

    Invalid = not finite or ``<= 0``. Valid disparities below 1/256 px are stored as 1 (so they stay
    valid) and those above 65535/256 px saturate at 65535.
    """
    disp = np.asarray(disp)
    if disp.ndim != 2:
        raise ValueError(f"disparity must be (H, W), got {disp.shape}")

    def encode(d: np.ndarray) -> np.ndarray:
        out = np.zeros(d.shape, np.uint16)
        valid = np.isfinite(d) & (d > 0)
        out[valid] = np.clip(np.rint(d[valid] * DISP_SCALE), 1, 65535).astype(np.uint16)
        return out

    return _by_row_blocks(disp, encode)


def write_disparity_png(path: str | os.PathLike, disp: np.ndarray) -> None:
    """Write a disparity map ``(H, W)`` in px as a KITTI 16-bit PNG (atomic)."""
    write_png16(path, disparity_to_uint16(disp))


def read_disparity_png(path: str | os.PathLike) -> tuple[np.ndarray, np.ndarray]:
    """Read a KITTI disparity PNG: ``(disp, valid)``, float32 ``(H, W)`` px and bool ``(H, W)``."""
    v = read_png16(path)
    return (v.astype(np.float32) / np.float32(DISP_SCALE)), v > 0


def depth_to_uint16(depth_m: np.ndarray) -> np.ndarray:
    """Millimetre encoding of a depth map ``(H, W)`` in metres; 0 where invalid or beyond 65.535 m.

    Depths out of range are dropped rather than clamped: a clamped value would be a wrong depth.
    """
    depth_m = np.asarray(depth_m)
    if depth_m.ndim != 2:
        raise ValueError(f"depth must be (H, W), got {depth_m.shape}")

    def encode(z: np.ndarray) -> np.ndarray:
        mm = np.zeros(z.shape, np.float64)
        ok = np.isfinite(z) & (z > 0)
        mm[ok] = np.rint(z[ok] * DEPTH_SCALE)
        mm[mm > 65535] = 0
        return mm.astype(np.uint16)

    return _by_row_blocks(depth_m, encode)


def write_depth_png(path: str | os.PathLike, depth_m: np.ndarray) -> None:
    """Write a depth map ``(H, W)`` in metres as a 16-bit millimetre PNG (atomic)."""
    write_png16(path, depth_to_uint16(depth_m))


def read_depth_png(path: str | os.PathLike) -> np.ndarray:
    """Read a millimetre depth PNG as float32 metres ``(H, W)``; 0 where there is no depth."""
    return read_png16(path).astype(np.float32) / np.float32(DEPTH_SCALE)
