"""What every pair is made of: :class:`StereoSample`, the non-occlusion mask and per-view
photometric differences, shared by the layered scenes (``scenes.py``) and the single-photo pairs
(``single_photo.py``).

Arrays are numpy: images ``(H, W, 3)`` float32 in [0, 1], disparity ``(H, W)`` float32 in pixels of
the left view (``x_r = x_l - d``).
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .textures import _box_blur


def default_max_disp(width: int) -> int:
    """192 px at a 960-px-wide image (SceneFlow), proportional to the width otherwise."""
    return max(8, int(round(0.2 * width)))


@dataclass
class StereoSample:
    """One synthetic pair (numpy): ``left``/``right`` ``(H, W, 3)`` float32 in [0, 1]; ``disp``
    ``(H, W)`` float32 left-view disparity in px (dense, all defined); ``noc`` ``(H, W)`` bool,
    True where the left pixel is visible in the right view."""

    left: np.ndarray
    right: np.ndarray
    disp: np.ndarray
    noc: np.ndarray


def visible_mask(disp_left: np.ndarray, ids_left: np.ndarray, ids_right: np.ndarray) -> np.ndarray:
    """Non-occluded left pixels ``(H, W)`` bool: ``x - d`` lies in the right image and both right
    pixels around it show the same layer as the left pixel (so bilinear warping is exact up to
    texture interpolation)."""
    h, w = disp_left.shape
    xr = np.arange(w, dtype=np.float32)[None, :] - disp_left
    inside = (xr >= 0) & (xr <= w - 1)
    x0 = np.clip(np.floor(xr).astype(np.int64), 0, w - 1)
    x1 = np.clip(x0 + 1, 0, w - 1)
    rows = np.arange(h)[:, None]
    same = (ids_right[rows, x0] == ids_left) & ((ids_right[rows, x1] == ids_left) | (xr == x0))
    return inside & same


def photometric(rng: np.random.Generator, left: np.ndarray, right: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Independent per-view gain/bias/gamma, Gaussian noise and (sometimes) slight blur."""
    out = []
    for img in (left, right):
        gain = rng.uniform(0.8, 1.2) * rng.uniform(0.95, 1.05, 3)
        bias = rng.uniform(-0.05, 0.05)
        img = np.clip(img * gain.astype(np.float32) + bias, 0, 1) ** np.float32(rng.uniform(0.85, 1.15))
        if rng.random() < 0.3:
            img = _box_blur(img, 1) * 0.5 + img * 0.5
        # uniform noise with the variance of N(0, sigma^2): cheaper to draw than Gaussian noise
        sigma = rng.uniform(0.0, 0.02)
        img = img + (rng.random(img.shape, dtype=np.float32) - np.float32(0.5)) * np.float32(sigma * 12 ** 0.5)
        out.append(np.clip(img, 0, 1).astype(np.float32))
    return out[0], out[1]


@dataclass
class RenderedPair:
    """A pair before photometric differences, as the renderers leave it: ``left``/``right``
    ``(H, W, 3)`` float32, ``disp`` ``(H, W)`` float32 px, ``noc`` ``(H, W)`` bool, and the surface
    each pixel shows, ``ids_left``/``ids_right`` ``(H, W)`` int (layer index or photo segment, ``-1``
    none), which the camera effects (``camera.py``) use to pick surfaces."""

    left: np.ndarray
    right: np.ndarray
    disp: np.ndarray
    noc: np.ndarray
    ids_left: np.ndarray
    ids_right: np.ndarray


def finish(rng: np.random.Generator, pair: RenderedPair, photometric_noise: bool, camera=None,
           size: tuple[int, int] | None = None, clip: bool = True) -> StereoSample:
    """Camera effects (``camera``: a :class:`~.camera.Camera` or ``None``) and photometric differences.

    Without a camera this is exactly what the generators always did: photometric differences
    (drawn from ``rng``), then, with ``clip``, both views clipped to [0, 1]. With one, the order is
    the camera's: scene effects, geometry (back to ``size`` = ``(H, W)``), optics, then the
    photometric differences, then encoding (JPEG); views clipped to [0, 1].
    """
    if camera is not None:
        pair = camera.geometry(camera.scene(pair), *size)
        left, right = camera.optics(pair.left, pair.right)
    else:
        left, right = pair.left, pair.right
    if photometric_noise:
        left, right = photometric(rng, left, right)
    if camera is not None:
        left, right = camera.encode(np.clip(left, 0, 1), np.clip(right, 0, 1))
        clip = True
    if clip:
        left, right = np.clip(left, 0, 1), np.clip(right, 0, 1)
    return StereoSample(left, right, pair.disp.astype(np.float32), pair.noc)
