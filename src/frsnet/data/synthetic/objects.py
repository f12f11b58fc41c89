"""Cut-out objects pasted in front of a photo pair's scene (real silhouettes, real depth edges).

A single-photo pair's depth edges follow colour segments of one photograph; a real scene's follow
the outlines of things standing in front of other things. Photographs of objects cut out along
their outline (RGBA, alpha = the silhouette; the cache of scripts/fetch_objects.py, from Tux Paint's
stamps) are pasted into the left view, each on its own slanted plane nearer than everything it
covers, before the right view is rendered by the same z-buffered forward warp
(:func:`~.single_photo.forward_warp`): the object occludes, disoccludes and casts its own holes as
a real foreground object would (FlyingThings3D's idea, with photographs instead of renderings).

    objects_for(object_source("auto"))  # the cache, or None when it is missing
    paste_objects(rng, left, disp, labels, cutouts, max_disp)
"""
from __future__ import annotations

import os
from pathlib import Path

import numpy as np

from .photos import PhotoFolder, cached_folder, folder_source
from .textures import _resize

OBJECTS_PER_PAIR = 4  # a photo pair pastes 0 ... this many objects (uniform), when objects are on


def default_object_dir() -> Path:
    """``$FRSNET_OBJECT_DIR`` if set, else ``~/.cache/frsnet/objects`` (where scripts/fetch_objects.py writes)."""
    return Path(os.environ.get("FRSNET_OBJECT_DIR") or Path.home() / ".cache" / "frsnet" / "objects")


def object_source(spec: str | os.PathLike | None = "none") -> str:
    """Resolve the ``objects`` option to ``"none"`` or an absolute folder path: ``"none"`` (or
    ``None``), ``"auto"`` (the cache when it holds objects, else ``"none"``) or a folder."""
    if spec is None or spec == "none":
        return "none"
    return folder_source(spec, default_object_dir(), "none", "objects", "none|auto")


def objects_for(source: str) -> PhotoFolder | None:
    """The cut-outs of a resolved :func:`object_source`: an RGBA :class:`~.photos.PhotoFolder`
    (one per process and folder; at most 320 px a side) or ``None`` for ``"none"``."""
    if source == "none":
        return None
    return cached_folder(source, max_side=320, max_bytes=64 << 20, channels=4)


def _fit(cutout: np.ndarray, h: int, w: int) -> tuple[np.ndarray, np.ndarray]:
    """``cutout`` ``(H, W, 4)`` resized to ``(h, w)``: colour ``(h, w, 3)`` (un-premultiplied, so no
    colour of the transparent surround bleeds in) and alpha ``(h, w)``."""
    a = cutout[:, :, 3:4]
    pre = _resize(np.concatenate([cutout[:, :, :3] * a, a], axis=2), h, w)
    alpha = np.clip(pre[:, :, 3], 0, 1)
    rgb = np.clip(pre[:, :, :3] / np.maximum(pre[:, :, 3:4], 1e-3), 0, 1)
    return rgb.astype(np.float32), alpha.astype(np.float32)


def paste_objects(rng: np.random.Generator, left: np.ndarray, disp: np.ndarray, labels: np.ndarray,
                  cutouts: list[np.ndarray], max_disp: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Paste ``cutouts`` into the left view, each nearer than what it covers.

    The scene's disparity is first scaled by a random 0.5-0.85 (it moves back) to make room. Each cut-out ``(h, w, 4)`` in [0, 1] (alpha = silhouette) is scaled to 15-60 % of the image
    height, placed anywhere it keeps at least half of itself inside, and its silhouette (alpha > 0.5)
    replaces colour, disparity and segment label there: the disparity is a plane ``c + a x + b y``
    (slopes up to 0.03 px/px, centred on the object) with ``c`` between the largest disparity
    it covers plus 5 % of ``max_disp`` and ``max_disp``. An object with no room in front (what it
    covers already near ``max_disp``) or smaller than 0.2 % of the image is left out. Later objects
    cover earlier ones, always in front of them.

    Args:
        left: ``(H, W, 3)`` float32; disp: ``(H, W)`` px, in ``[0, max_disp]``; labels: ``(H, W)`` int.

    Returns:
        New ``(left, disp, labels)``; each object is one new label (``labels.max() + 1``, ...).
    """
    h, w = disp.shape
    # the scene moves back (disparity x 0.5-0.85) to leave room in front for the objects
    left, disp, labels = left.copy(), disp * np.float32(rng.uniform(0.5, 0.85)), labels.copy()
    for cut in cutouts:
        ch, cw = cut.shape[:2]
        oh = max(2, int(round(rng.uniform(0.15, 0.6) * h)))
        ow = max(2, int(round(oh * cw / ch)))
        if ow > w:
            oh, ow = max(2, int(round(oh * w / ow))), w
        y0 = int(rng.integers(-(oh // 2), max(h - (oh + 1) // 2, -(oh // 2)) + 1))
        x0 = int(rng.integers(-(ow // 2), max(w - (ow + 1) // 2, -(ow // 2)) + 1))
        near, a, b = rng.uniform(0.05, 1.0), rng.uniform(-0.03, 0.03), rng.uniform(-0.03, 0.03)
        rgb, alpha = _fit(cut, oh, ow)
        ys, xs = slice(max(y0, 0), min(y0 + oh, h)), slice(max(x0, 0), min(x0 + ow, w))
        sub = (slice(ys.start - y0, ys.stop - y0), slice(xs.start - x0, xs.stop - x0))
        mask = alpha[sub] > 0.5
        if mask.sum() < 0.002 * h * w:
            continue
        gy, gx = np.mgrid[ys, xs].astype(np.float32)
        cy, cx = gy[mask].mean(), gx[mask].mean()
        slope = a * (gx - cx) + b * (gy - cy)
        lo = float((disp[ys, xs] - slope)[mask].max()) + 0.05 * max_disp
        span = max_disp - float(slope[mask].max())
        if lo >= span:
            continue  # no room in front of what it covers
        plane = lo + near * (span - lo) + slope
        region = (ys, xs)
        left[region][mask] = rgb[sub][mask]
        disp[region][mask] = np.clip(plane[mask], 0.0, max_disp)
        labels[region][mask] = int(labels.max()) + 1
    return left, disp.astype(np.float32), labels
