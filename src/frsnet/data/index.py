"""Stereo pairs listed in an index manifest (``INDEX.tsv``): scoring mixed real data in one run.

The manifest is a tab-separated text file in the data root, one pair a line, with the columns::

    source_dir  scene  dataset  left  right  gt_left_disparity  gt_decoding  width  height

``left``/``right``/``gt_left_disparity`` are paths relative to ``root/source_dir``; ``dataset`` is the
group a pair is reported in (pooled metrics per value); ``width``/``height`` (px) are the images'
size, checked when a pair is read. An optional header line with exactly these names, blank lines
and lines starting with ``#`` are skipped. ``gt_decoding`` starts with one of the keys of
:data:`DECODINGS` (the rest, after a colon, is free text for people, e.g. ``png8: d=v/2,
0=invalid``; a ``d=v/N`` in it must agree with the key):

=========  =============================================  ======================================
key        file                                           disparity (px) / validity
=========  =============================================  ======================================
``png16``  16-bit single-channel PNG (KITTI)              ``v / 256``; ``v = 0`` is invalid
``png8``   8-bit single-channel PNG (Middlebury 2005/06)  ``v / 2``; ``v = 0`` is invalid
``pgm8``   8-bit single-channel PGM/PNG (Middlebury 2001) ``v / 8``; dense, every pixel valid
``pfm``    PFM, one channel (ETH3D, Middlebury 2014)      ``v``; ``inf``/NaN is invalid
=========  =============================================  ======================================

Items follow docs/contracts.md (``left``/``right`` float32 ``(3, H, W)`` in [0, 1], grey images
replicated to 3 channels; ``disp`` float32 ``(1, H, W)`` px, 0 where invalid; ``valid`` bool
``(1, H, W)``; ``name`` = ``source_dir/scene``) plus ``group`` = the ``dataset`` column.

A bad manifest line (column count, empty field, unknown decoding, non-integer size, missing file,
duplicate pair) raises a one-line ``ValueError`` ``"<manifest>:<line>: <what is wrong>"`` when the
dataset is built; a file that does not decode or has another size than listed raises one naming
the manifest line and the file when the pair is read.
"""
from __future__ import annotations

import os
import re
from pathlib import Path
from typing import NamedTuple

import numpy as np
from torch.utils.data import Dataset

from .datasets import make_item, read_image

MANIFEST = "INDEX.tsv"
COLUMNS = ("source_dir", "scene", "dataset", "left", "right", "gt_left_disparity", "gt_decoding",
           "width", "height")


class Decoding(NamedTuple):
    """How a ground-truth file's values ``v`` become disparities: ``d = v / divisor`` px."""

    file: str           # what the file must be: "png16" (16-bit), "png8" (8-bit), "pfm"
    divisor: float
    zero_invalid: bool  # v = 0 means "no ground truth" (integer formats)


DECODINGS = {
    "png16": Decoding("png16", 256.0, True),
    "png8": Decoding("png8", 2.0, True),
    "pgm8": Decoding("png8", 8.0, False),
    "pfm": Decoding("pfm", 1.0, False),
}

_DIVISOR_TEXT = re.compile(r"d\s*=\s*v\s*(?:/\s*([0-9]+(?:\.[0-9]*)?))?", re.IGNORECASE)


class IndexEntry(NamedTuple):
    """One manifest line; ``name`` first, as the other datasets' ``samples`` records."""

    name: str           # "source_dir/scene"
    line: int           # 1-based line number in the manifest
    dataset: str        # group label
    left: Path
    right: Path
    gt: Path
    decoding: str       # a key of DECODINGS
    width: int
    height: int


def parse_decoding(text: str) -> str:
    """``"png8: d=v/2, 0=invalid"`` -> ``"png8"``; ``ValueError`` (no location) when unknown/contradictory."""
    key, _, rest = text.partition(":")
    key = key.strip().lower()
    if key not in DECODINGS:
        raise ValueError(f"unknown gt_decoding {text!r} (expected one of {', '.join(DECODINGS)}, "
                         "optionally followed by ': description')")
    m = _DIVISOR_TEXT.search(rest)
    if m is not None:
        stated = float(m.group(1)) if m.group(1) else 1.0
        if stated != DECODINGS[key].divisor:
            raise ValueError(f"gt_decoding {text!r} says d=v/{stated:g} but {key} means "
                             f"d=v/{DECODINGS[key].divisor:g}")
    return key


def read_manifest(path: str | os.PathLike, root: str | os.PathLike | None = None,
                  check_files: bool = True) -> list[IndexEntry]:
    """Parse and check a manifest; paths are resolved against ``root`` (default: its folder).

    Raises:
        FileNotFoundError: no manifest at ``path``.
        ValueError: ``"<path>:<line>: ..."`` for the first bad line, or ``"<path>: no pairs"``.
    """
    path = Path(path)
    root = Path(root) if root is not None else path.parent
    if not path.is_file():
        raise FileNotFoundError(f"index: manifest {str(path)!r} not found (a tab-separated file with the "
                                f"columns {' '.join(COLUMNS)})")
    try:
        text = path.read_text(encoding="utf-8")
    except UnicodeDecodeError as exc:
        raise ValueError(f"{path}: not a UTF-8 text file ({exc.reason} at byte {exc.start})") from None
    entries: list[IndexEntry] = []
    seen: dict[str, int] = {}
    first = True
    for lineno, raw in enumerate(text.split("\n"), 1):
        line = raw.rstrip("\r")
        if not line.strip() or line.lstrip().startswith("#"):
            continue
        fields = [f.strip() for f in line.split("\t")]
        if first:
            first = False
            if tuple(fields) == COLUMNS:
                continue
            if fields[0] == COLUMNS[0]:
                raise ValueError(f"{path}:{lineno}: header {' '.join(fields)!r} differs from the expected "
                                 f"columns {' '.join(COLUMNS)!r}")
        entry = _parse_line(path, root, lineno, fields, check_files)
        if entry.name in seen:
            raise ValueError(f"{path}:{lineno}: pair {entry.name!r} is listed twice (also on line "
                             f"{seen[entry.name]})")
        seen[entry.name] = lineno
        entries.append(entry)
    if not entries:
        raise ValueError(f"{path}: no pairs listed")
    return entries


def _parse_line(path: Path, root: Path, lineno: int, fields: list[str], check_files: bool) -> IndexEntry:
    where = f"{path}:{lineno}"
    if len(fields) != len(COLUMNS):
        raise ValueError(f"{where}: expected {len(COLUMNS)} tab-separated columns ({' '.join(COLUMNS)}), "
                         f"got {len(fields)}")
    rec = dict(zip(COLUMNS, fields))
    empty = [c for c in COLUMNS if not rec[c]]
    if empty:
        raise ValueError(f"{where}: empty column(s) {', '.join(empty)}")
    try:
        decoding = parse_decoding(rec["gt_decoding"])
    except ValueError as exc:
        raise ValueError(f"{where}: {exc}") from None
    size = {}
    for c in ("width", "height"):
        try:
            size[c] = int(rec[c])
        except ValueError:
            raise ValueError(f"{where}: {c} {rec[c]!r} is not an integer") from None
        if size[c] < 1:
            raise ValueError(f"{where}: {c} must be >= 1 px, got {size[c]}")
    base = root / rec["source_dir"]
    files = {}
    for c, what in (("left", "left image"), ("right", "right image"), ("gt_left_disparity", "ground truth")):
        p = base / rec[c]
        if check_files and not p.is_file():
            raise ValueError(f"{where}: {what} {rec[c]!r} not found (looked for {p})")
        files[c] = p
    return IndexEntry(f"{rec['source_dir']}/{rec['scene']}", lineno, rec["dataset"], files["left"],
                      files["right"], files["gt_left_disparity"], decoding, size["width"], size["height"])


def read_index_disparity(path: str | os.PathLike, decoding: str) -> tuple[np.ndarray, np.ndarray]:
    """A ground-truth file decoded per :data:`DECODINGS`.

    Returns:
        ``(disp (H, W) float32 px with invalid = 0, valid (H, W) bool)``.
    Raises:
        ValueError: the file is not what the decoding expects (message names the file).
    """
    from PIL import Image

    dec = DECODINGS[decoding]
    if dec.file == "pfm":
        from frsnet.io.pfm import read_pfm

        v = read_pfm(path)
        if v.ndim != 2:
            raise ValueError(f"{path}: a {v.shape[-1]}-channel PFM is not a disparity map (decoding {decoding})")
        valid = np.isfinite(v)
    else:
        with Image.open(path) as im:
            mode = im.mode
            v = np.array(im)
        want16 = dec.file == "png16"
        ok = v.ndim == 2 and (v.dtype in (np.uint16, np.int32) if want16 else v.dtype == np.uint8)
        if not ok or mode == "P":
            raise ValueError(f"{path}: decoding {decoding} expects a single-channel "
                             f"{'16' if want16 else '8'}-bit image, got mode {mode} {v.dtype} {v.shape}")
        valid = v > 0 if dec.zero_invalid else np.ones(v.shape, bool)
    disp = np.where(valid, v.astype(np.float32) / np.float32(dec.divisor), 0).astype(np.float32)
    return disp, valid


class IndexDataset(Dataset):
    """The pairs of an index manifest (module doc); items carry ``group`` = the ``dataset`` column.

    Args:
        root: the data root; paths in the manifest are relative to ``root/source_dir``.
        manifest: the manifest's file name in ``root`` (or a path of its own).
    """

    def __init__(self, root, manifest: str | os.PathLike = MANIFEST):
        if root is None:
            raise ValueError("index: a data root is required")
        self.root = Path(root)
        if not self.root.is_dir():
            raise FileNotFoundError(f"index: data root {str(self.root)!r} does not exist or is not a directory")
        self.manifest = self.root / manifest
        self.samples: list[IndexEntry] = read_manifest(self.manifest, self.root)

    @property
    def groups(self) -> list[str]:
        """The ``dataset`` label of every pair, in manifest order (no file is read)."""
        return [e.dataset for e in self.samples]

    def __len__(self) -> int:
        return len(self.samples)

    def __getitem__(self, index: int) -> dict:
        e = self.samples[index]
        where = f"{self.manifest}:{e.line}"
        try:
            left, right = read_image(e.left), read_image(e.right)
            disp, valid = read_index_disparity(e.gt, e.decoding)
        except (OSError, ValueError) as exc:
            raise ValueError(f"{where}: {exc}") from None
        for what, p, a in (("left image", e.left, left), ("right image", e.right, right),
                           ("ground truth", e.gt, disp)):
            if a.shape[:2] != (e.height, e.width):
                raise ValueError(f"{where}: {what} {p} is {a.shape[1]}x{a.shape[0]} px but the manifest "
                                 f"says {e.width}x{e.height}")
        return make_item(left, right, disp, valid, e.name, group=e.dataset)
