"""Reading stereo images: PNG, JPEG, PPM/PGM, TIFF, BMP; 8- or 16-bit; grey, RGB or RGBA.

Everything comes back as float32 ``(H, W, 3)`` in [0, 1]: grey is replicated to three channels,
alpha is dropped, 16-bit data is divided by 65535. Pillow decodes; 16-bit *colour* PNG/TIFF (which
Pillow reduces to 8 bits) are decoded with OpenCV when it is installed. An EXIF orientation tag
(cameras and phones store portrait shots as rotated landscape data) is applied, as image viewers and
OpenCV's ``imread`` do: the pair is matched, and its disparity written, the way it is displayed.
"""
from __future__ import annotations

import contextlib
import os
from pathlib import Path

import numpy as np

IMAGE_EXTENSIONS = (".png", ".jpg", ".jpeg", ".ppm", ".pgm", ".pnm", ".pbm", ".tif", ".tiff", ".bmp")


class ImageReadError(ValueError):
    """An image file is missing, unreadable, corrupt or truncated (message names the file)."""


@contextlib.contextmanager
def _no_pixel_limit():
    # Pillow refuses images above ~179 Mpx as "decompression bombs"; we run our own memory estimate
    # (frsnet.cli.predict) that knows what the prediction needs, so lift the generic limit here.
    from PIL import Image

    old = Image.MAX_IMAGE_PIXELS
    Image.MAX_IMAGE_PIXELS = None
    try:
        yield
    finally:
        Image.MAX_IMAGE_PIXELS = old


def _open(path: Path):
    from PIL import Image, UnidentifiedImageError

    if not path.exists():
        raise ImageReadError(f"{path}: no such file")
    if path.is_dir():
        raise ImageReadError(f"{path}: is a directory, not an image")
    if not path.is_file():  # a FIFO, socket or device: reading it could block forever
        raise ImageReadError(f"{path}: not a regular file (FIFO, socket or device), not an image")
    try:
        with _no_pixel_limit():
            return Image.open(path)
    except UnidentifiedImageError:
        raise ImageReadError(f"{path}: not a readable image (unknown or corrupt format)") from None
    except OSError as exc:
        raise ImageReadError(f"{path}: cannot read ({exc.strerror or exc})") from None


EXIF_ORIENTATION = 0x0112  # 1: as stored; 5-8 swap height and width (90 / 270 degree turns)


def _orientation(img) -> int:
    """The EXIF orientation tag of a PIL image (1, as stored, when absent or unreadable); nothing is
    decoded (Pillow's PNG ``getexif`` decodes the pixels to look for a late eXIf chunk: only one
    before them counts here)."""
    if img.format == "TIFF":  # Pillow's TIFF decoder handles the tag itself (exif_transpose then does nothing)
        return 1
    if img.format == "PNG" and "exif" not in img.info:
        return 1
    try:
        value = int(img.getexif().get(EXIF_ORIENTATION, 1))
    except Exception:  # a malformed EXIF block: read the pixels as stored
        return 1
    return value if 1 <= value <= 8 else 1


def upright(arr: np.ndarray, orientation: int) -> np.ndarray:
    """``arr (H, W[, C])`` as stored → as displayed for EXIF ``orientation`` 1-8 (PIL's
    ``ImageOps.exif_transpose``: 2 mirror, 3 half turn, 4 flip, 5 transpose, 6 quarter turn
    clockwise, 7 transverse, 8 quarter turn counter-clockwise); contiguous, a copy unless 1."""
    turned = {
        1: lambda a: a,
        2: lambda a: a[:, ::-1],
        3: lambda a: a[::-1, ::-1],
        4: lambda a: a[::-1],
        5: lambda a: a.swapaxes(0, 1),
        6: lambda a: np.rot90(a, -1),
        7: lambda a: a[::-1, ::-1].swapaxes(0, 1),
        8: lambda a: np.rot90(a, 1),
    }[orientation](arr)
    return np.ascontiguousarray(turned)


def image_size(path: str | os.PathLike) -> tuple[int, int]:
    """``(height, width)`` of an image as displayed (its EXIF orientation applied), from its header
    only (nothing is decoded)."""
    with _open(Path(path)) as img:
        return (img.width, img.height) if _orientation(img) >= 5 else (img.height, img.width)


def _is_16bit_colour(img) -> bool:
    if img.format == "PNG":
        # IHDR bit depth 16 with colour type 2 (RGB) or 6 (RGBA): Pillow keeps only 8 bits of these
        return img.mode in ("RGB", "RGBA") and _png_ihdr_16(img)
    if img.format == "TIFF":
        bits = img.tag_v2.get(258)  # BitsPerSample
        spp = img.tag_v2.get(277, 1)  # SamplesPerPixel
        if isinstance(bits, tuple):
            bits = max(bits)
        return bits == 16 and spp >= 3
    return False


def _png_ihdr_16(img) -> bool:
    fp = getattr(img, "filename", None)
    if not fp:
        return False
    with open(fp, "rb") as f:
        head = f.read(26)
    return len(head) == 26 and head[12:16] == b"IHDR" and head[24] == 16 and head[25] in (2, 6)


def _read_cv2_16bit(path: Path) -> np.ndarray | None:
    try:
        import cv2
    except ImportError:
        return None
    arr = cv2.imread(str(path), cv2.IMREAD_UNCHANGED)
    if arr is None or arr.dtype != np.uint16 or arr.ndim != 3:
        return None
    return arr[..., 2::-1] if arr.shape[2] >= 3 else arr  # BGR(A) -> RGB


def to_float_rgb(arr: np.ndarray, name: str = "image") -> np.ndarray:
    """Convert an ``(H, W)``, ``(H, W, 1|3|4)`` array to float32 ``(H, W, 3)`` in [0, 1].

    uint8 is divided by 255, uint16 by 65535, other integers by their type's maximum; floats must
    already be in [0, 1]. Grey is replicated, alpha dropped.
    """
    arr = np.asarray(arr)
    if arr.ndim == 2:
        arr = arr[..., None]
    if arr.ndim != 3 or arr.shape[2] not in (1, 2, 3, 4):
        raise ValueError(f"{name}: expected (H, W), (H, W, 1), (H, W, 3) or (H, W, 4), got {arr.shape}")
    if arr.shape[0] < 1 or arr.shape[1] < 1:
        raise ValueError(f"{name}: empty image {arr.shape}")
    if arr.shape[2] in (2, 4):  # grey+alpha or RGBA: drop alpha
        arr = arr[..., :-1]
    if arr.dtype == np.bool_:
        out = arr.astype(np.float32)
    elif np.issubdtype(arr.dtype, np.integer):
        if arr.dtype == np.uint8:
            scale = 255.0
        elif arr.dtype == np.uint16:
            scale = 65535.0
        elif np.issubdtype(arr.dtype, np.signedinteger) and arr.min(initial=0) < 0:
            raise ValueError(f"{name}: negative pixel values in a {arr.dtype} image")
        else:
            # 32-bit integer images (Pillow mode "I") usually hold 16-bit data
            scale = 65535.0 if arr.max(initial=0) <= 65535 else float(np.iinfo(arr.dtype).max)
        out = arr.astype(np.float32) / np.float32(scale)
    elif np.issubdtype(arr.dtype, np.floating):
        out = arr.astype(np.float32)
        if not np.isfinite(out).all():
            raise ValueError(f"{name}: non-finite pixel values")
        lo, hi = float(out.min()), float(out.max())
        if lo < -1e-3 or hi > 1.0 + 1e-3:
            raise ValueError(
                f"{name}: float images must be in [0, 1], got [{lo:.4g}, {hi:.4g}] "
                "(pass uint8 / uint16 arrays, or divide by 255)"
            )
        out = np.clip(out, 0.0, 1.0)
    else:
        raise ValueError(f"{name}: unsupported pixel type {arr.dtype}")
    if out.shape[2] == 1:
        out = np.repeat(out, 3, axis=2)
    return np.ascontiguousarray(out)


def pil_to_float_rgb(img, name: str = "image") -> np.ndarray:
    """A PIL image (any mode) as float32 ``(H, W, 3)`` in [0, 1]."""
    mode = img.mode
    if mode in ("P", "PA"):
        img = img.convert("RGBA" if "transparency" in img.info or mode == "PA" else "RGB")
    elif mode in ("CMYK", "YCbCr", "LAB", "HSV"):
        img = img.convert("RGB")
    elif mode == "1":
        img = img.convert("L")
    elif mode == "F":
        arr = np.asarray(img, dtype=np.float32)
        hi = float(arr.max()) if arr.size else 1.0
        return to_float_rgb(arr / np.float32(hi if hi > 1.0 else 1.0), name)
    arr = np.asarray(img)
    if mode.startswith("I;16"):
        arr = arr.astype(np.uint16)
    return to_float_rgb(arr, name)


_COMPACT_MODES = ("1", "L", "LA", "P", "PA", "RGB", "RGBA", "CMYK", "YCbCr", "LAB", "HSV")


def read_image(path: str | os.PathLike, compact: bool = False) -> np.ndarray:
    """Read an image file as float32 ``(H, W, 3)`` in [0, 1].

    ``compact``: an 8-bit file comes back as uint8 ``(H, W, 3)`` as decoded (a quarter of the memory;
    tiled prediction of very large images uses it); other depths stay float32.

    Raises :class:`ImageReadError` (a ``ValueError``) naming the file for a missing, unreadable,
    corrupt or truncated file.
    """
    path = Path(path)
    img = _open(path)
    try:
        with img, _no_pixel_limit():
            turn = _orientation(img)
            if _is_16bit_colour(img):
                arr = _read_cv2_16bit(path)
                if arr is not None:
                    return upright(to_float_rgb(arr, str(path)), turn)
            try:
                img.load()
            except (OSError, SyntaxError, ValueError) as exc:  # truncated / corrupt data
                msg = str(exc) or type(exc).__name__
                raise ImageReadError(f"{path}: corrupt or truncated image data ({msg})") from None
            except MemoryError:
                raise ImageReadError(
                    f"{path}: not enough memory to decode a {img.width}x{img.height} image"
                ) from None
            if compact and img.mode in _COMPACT_MODES:
                return upright(np.asarray(img if img.mode == "RGB" else img.convert("RGB")), turn)
            return upright(pil_to_float_rgb(img, str(path)), turn)
    except ValueError as exc:
        if isinstance(exc, ImageReadError):
            raise
        raise ImageReadError(str(exc)) from None


def write_image(path: str | os.PathLike, rgb: np.ndarray) -> None:
    """Write a uint8 ``(H, W, 3)`` (or ``(H, W)``) array atomically; format from the suffix."""
    from PIL import Image

    from .atomic import atomic_path

    arr = np.asarray(rgb)
    if arr.dtype != np.uint8:
        raise ValueError(f"write_image expects uint8, got {arr.dtype}")
    path = Path(path)
    fmt = Image.registered_extensions().get(path.suffix.lower())
    if fmt is None:
        raise ValueError(f"{path}: unknown image extension")
    with atomic_path(path) as tmp:
        Image.fromarray(arr).save(tmp, format=fmt)


def list_images(directory: str | os.PathLike) -> list[Path]:
    """Image files directly inside ``directory`` (by extension), sorted by file name."""
    d = Path(directory)
    return sorted(
        (p for p in d.iterdir() if p.is_file() and p.suffix.lower() in IMAGE_EXTENSIONS and not p.name.startswith(".")),
        key=lambda p: p.name,
    )
