"""PFM (Portable Float Map) reading and writing.

Format: a text header ``PF`` (3 channels) or ``Pf`` (1 channel), then ``width height``, then a
scale whose sign gives the byte order (negative = little-endian), each on its own line; then raw
float32 samples, channels interleaved, rows stored **bottom-up** (the first row in the file is the
bottom row of the image). SceneFlow and Middlebury ship disparities in this format; Middlebury
uses ``inf`` for pixels without ground truth.
"""
from __future__ import annotations

import os

import numpy as np


def _read_token(f) -> bytes:
    """Next whitespace-delimited header token (the header is ASCII)."""
    tok = b""
    while True:
        c = f.read(1)
        if not c:
            return tok
        if c.isspace():
            if tok:
                return tok
            continue
        tok += c


def read_pfm(path: str | os.PathLike) -> np.ndarray:
    """Read a PFM file.

    Returns:
        float32 array, ``(H, W)`` for ``Pf`` files or ``(H, W, 3)`` for ``PF`` files, rows in the
        usual top-down order, in native byte order.

    Raises:
        FileNotFoundError: ``path`` does not exist.
        ValueError: the file is not a well-formed PFM file (message names the path).
    """
    path = os.fspath(path)
    with open(path, "rb") as f:
        magic = _read_token(f)
        if magic == b"PF":
            channels = 3
        elif magic == b"Pf":
            channels = 1
        else:
            raise ValueError(f"{path}: not a PFM file (header {magic[:8]!r}, expected 'PF' or 'Pf')")
        try:
            width = int(_read_token(f))
            height = int(_read_token(f))
            scale = float(_read_token(f))
        except ValueError as exc:
            raise ValueError(f"{path}: malformed PFM header ({exc})") from None
        if width <= 0 or height <= 0 or scale == 0.0:
            raise ValueError(f"{path}: malformed PFM header (width={width}, height={height}, scale={scale})")
        # _read_token consumed exactly one whitespace byte after the scale: the data starts here.
        dtype = np.dtype("<f4") if scale < 0 else np.dtype(">f4")
        count = width * height * channels
        data = np.frombuffer(f.read(count * 4), dtype=dtype)
    if data.size != count:
        raise ValueError(f"{path}: truncated PFM data ({data.size} of {count} floats)")
    shape = (height, width, 3) if channels == 3 else (height, width)
    return np.ascontiguousarray(data.reshape(shape)[::-1]).astype(np.float32)


def write_pfm(path: str | os.PathLike, array: np.ndarray, little_endian: bool = True) -> None:
    """Write ``array`` (``(H, W)``, ``(H, W, 1)`` or ``(H, W, 3)``, any float) as a PFM file.

    Rows are written bottom-up and the scale is ``-1`` (little-endian) or ``1`` (big-endian).
    """
    a = np.asarray(array)
    if a.ndim == 3 and a.shape[2] == 1:
        a = a[:, :, 0]
    if a.ndim == 2:
        magic = b"Pf"
    elif a.ndim == 3 and a.shape[2] == 3:
        magic = b"PF"
    else:
        raise ValueError(f"write_pfm expects (H, W), (H, W, 1) or (H, W, 3), got {a.shape}")
    if a.shape[0] == 0 or a.shape[1] == 0:
        raise ValueError(f"write_pfm: empty array {a.shape}")
    dtype = np.dtype("<f4") if little_endian else np.dtype(">f4")
    h, w = a.shape[:2]
    with open(os.fspath(path), "wb") as f:
        f.write(magic + b"\n" + f"{w} {h}\n".encode() + (b"-1\n" if little_endian else b"1\n"))
        for y1 in range(h, 0, -256):  # bottom-up, 256 rows at a time: no full-size copy
            f.write(np.ascontiguousarray(a[max(0, y1 - 256):y1][::-1], dtype=dtype).tobytes())
