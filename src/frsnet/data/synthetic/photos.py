"""Photographs the generator textures layers with and turns into single-photo pairs.

Two sources: :func:`natural_images`, the photographs scikit-image ships (the default, what the
generator always used), and :class:`PhotoFolder`, a folder of real photographs read lazily and
bounded in memory, normally the cache scripts/fetch_photos.py fills from Debian wallpaper packages
(``$FRSNET_PHOTO_DIR`` or ``~/.cache/frsnet/photos``, see docs/synthetic.md). :func:`photo_source`
resolves the dataset option ``photos=skimage|auto|none|PATH``; :func:`photos_for` gives the photos.
"""
from __future__ import annotations

import os
from collections import OrderedDict
from pathlib import Path

import numpy as np


_PHOTO_NAMES = ("astronaut", "coffee", "chelsea", "rocket", "immunohistochemistry", "hubble_deep_field",
                "colorwheel", "camera", "coins", "brick", "grass", "gravel", "moon", "text", "page")
_PHOTO_CACHE: dict[str, list[np.ndarray]] = {}


def natural_images() -> list[np.ndarray]:
    """The photographs scikit-image ships, as float32 ``(H, W, 3)`` in [0, 1]; cached.

    Returns an empty list (callers fall back to procedural textures) when scikit-image or its
    data files are missing.
    """
    if "images" in _PHOTO_CACHE:
        return _PHOTO_CACHE["images"]
    images: list[np.ndarray] = []
    try:
        import skimage.data as skdata
    except ImportError:
        skdata = None
    if skdata is not None:
        for name in _PHOTO_NAMES:
            try:
                a = np.asarray(getattr(skdata, name)())
            except Exception:  # a missing data file must not break generation
                continue
            if a.ndim == 2:
                a = np.repeat(a[:, :, None], 3, axis=2)
            a = a[:, :, :3].astype(np.float32)
            a /= 255.0 if a.max() > 1.5 else 1.0
            images.append(np.ascontiguousarray(a))
    _PHOTO_CACHE["images"] = images
    return images


# ----------------------------------------------------------------------------------------------
# the photo cache (scripts/fetch_photos.py): real photographs from Debian wallpaper packages
# ----------------------------------------------------------------------------------------------
PHOTO_EXTS = (".jpg", ".jpeg", ".png", ".webp")
PHOTOS_PER_PAIR = 4  # photos a layered pair draws from a folder; its photo textures share them


def default_photo_dir() -> Path:
    """``$FRSNET_PHOTO_DIR`` if set, else ``~/.cache/frsnet/photos`` (where scripts/fetch_photos.py writes)."""
    return Path(os.environ.get("FRSNET_PHOTO_DIR") or Path.home() / ".cache" / "frsnet" / "photos")


def folder_files(root: str | os.PathLike, kinds: tuple[str, ...] | None = ("photo",)) -> list[str]:
    """Image file names in ``root``, sorted: those ``MANIFEST.tsv`` lists with ``kind`` in ``kinds``
    (``None``: any kind; a manifest without a ``kind`` column: all), else every image file."""
    root = Path(root)
    manifest = root / "MANIFEST.tsv"
    if manifest.is_file():
        lines = [ln.rstrip("\n").split("\t") for ln in manifest.read_text().splitlines() if ln.strip()]
        head, rows = lines[0], lines[1:]
        ki = head.index("kind") if "kind" in head else None
        names = [r[0] for r in rows if ki is None or kinds is None or (len(r) > ki and r[ki] in kinds)]
        return sorted(n for n in names if (root / n).is_file())
    return sorted(p.name for p in root.iterdir() if p.suffix.lower() in PHOTO_EXTS and p.is_file())


class PhotoFolder:
    """Photographs in a folder, read lazily: ``folder[i]`` is file ``i`` (sorted names) as float32
    ``(h, w, channels)`` in [0, 1] (``channels`` 4: RGBA, for cut-outs, :mod:`.objects`), downscaled
    to at most ``max_side`` px on its longer side.

    Decoded photos are kept (uint8) in a per-process least-recently-used cache of at most
    ``max_bytes``; the cache only saves time, so a pair's photos depend on the drawing rng alone,
    not on what this process has read before. :meth:`draw` picks a pair's photos.
    """

    def __init__(self, root: str | os.PathLike, kinds: tuple[str, ...] | None = ("photo",), max_side: int = 1024,
                 max_bytes: int = 256 << 20, channels: int = 3):
        self.root = Path(root)
        if not self.root.is_dir():
            raise FileNotFoundError(f"photo folder {self.root} does not exist (make it with scripts/fetch_photos.py)")
        if channels not in (3, 4):
            raise ValueError(f"channels must be 3 (RGB) or 4 (RGBA), got {channels!r}")
        self.channels = channels
        self.files = folder_files(self.root, kinds)
        if not self.files:
            raise ValueError(f"photo folder {self.root} holds no images"
                             + (f" of kind {'/'.join(kinds)}" if kinds else ""))
        self.max_side, self.max_bytes = int(max_side), int(max_bytes)
        self._cache: OrderedDict[int, np.ndarray] = OrderedDict()
        self._bytes = 0

    def __len__(self) -> int:
        return len(self.files)

    def load(self, i: int) -> np.ndarray:
        """File ``i`` as uint8 ``(h, w, channels)``, longer side <= ``max_side`` (Pillow, Lanczos); cached."""
        if i in self._cache:
            self._cache.move_to_end(i)
            return self._cache[i]
        from PIL import Image

        mode = "RGB" if self.channels == 3 else "RGBA"
        with Image.open(self.root / self.files[i]) as im:
            im.draft("RGB", (self.max_side, self.max_side))  # JPEG: decode at a reduced scale
            im = im.convert(mode)
            s = self.max_side / max(im.size)
            if s < 1:
                im = im.resize((max(1, round(im.width * s)), max(1, round(im.height * s))), Image.LANCZOS)
            a = np.ascontiguousarray(np.asarray(im, np.uint8))
        self._cache[i] = a
        self._bytes += a.nbytes
        while self._bytes > self.max_bytes and len(self._cache) > 1:
            _, old = self._cache.popitem(last=False)
            self._bytes -= old.nbytes
        return a

    def __getitem__(self, i: int) -> np.ndarray:
        return self.load(int(i)).astype(np.float32) / np.float32(255.0)

    def draw(self, rng: np.random.Generator, k: int) -> list[np.ndarray]:
        """``k`` photos (with replacement) chosen by ``rng``: a pair's own photo list."""
        return [self[i] for i in rng.integers(len(self), size=k)]


_FOLDERS: dict[tuple, PhotoFolder] = {}


def photo_source(spec: str | os.PathLike | None = "skimage") -> str:
    """Resolve a photo option to ``"skimage"``, ``"none"`` or an absolute folder path.

    ``"skimage"`` (or ``None``): scikit-image's photos, the generator as it always was;
    ``"none"``: procedural textures only; ``"auto"``: the photo cache (:func:`default_photo_dir`)
    when it holds photos, else ``"skimage"``; any other string: a folder of photos (error if it
    is missing or empty).
    """
    if spec is None or spec == "skimage":
        return "skimage"
    if spec == "none":
        return "none"
    return folder_source(spec, default_photo_dir(), "skimage", "photos", "skimage|auto|none")


def folder_source(spec: str | os.PathLike, cache: Path, fallback: str, option: str, choices: str) -> str:
    """A folder option resolved: ``"auto"`` → ``cache`` (absolute) when it holds images, else
    ``fallback``; any other ``spec`` → that folder (absolute), ``FileNotFoundError`` / ``ValueError``
    naming ``option`` if it is missing or empty (``choices``: the option's named values, for the message)."""
    if spec == "auto":
        return str(cache.resolve()) if cache.is_dir() and folder_files(cache) else fallback
    d = Path(spec).expanduser()
    if not d.is_dir():
        raise FileNotFoundError(f"{option}: {spec!r} is not {choices} or an existing folder")
    if not folder_files(d):
        raise ValueError(f"{option}: folder {d} holds no images")
    return str(d.resolve())


def cached_folder(source: str, **kwargs) -> PhotoFolder:
    """The process's :class:`PhotoFolder` of ``source`` built with ``kwargs`` (one per folder and settings)."""
    key = (source, tuple(sorted(kwargs.items())))
    if key not in _FOLDERS:
        _FOLDERS[key] = PhotoFolder(source, **kwargs)
    return _FOLDERS[key]


def photos_for(source: str) -> list[np.ndarray] | PhotoFolder:
    """The photos of a resolved :func:`photo_source`: a list (skimage, none) or a :class:`PhotoFolder`
    (one per process and folder)."""
    if source == "skimage":
        return natural_images()
    if source == "none":
        return []
    return cached_folder(source)
