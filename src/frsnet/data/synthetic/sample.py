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


def photometric(rng: np.random.Generator, left: np.ndarray, right: np.ndarray,
                noise_rng: np.random.Generator | None = None) -> tuple[np.ndarray, np.ndarray]:
    """Independent per-view gain/bias/gamma, Gaussian noise and (sometimes) slight blur.

    ``noise_rng``: where the noise itself is drawn (default ``rng``). A video passes the same
    ``rng`` state for every frame (one camera: fixed gains) and a fresh ``noise_rng`` per frame.
    """
    noise_rng = rng if noise_rng is None else noise_rng
    out = []
    for img in (left, right):
        gain = rng.uniform(0.8, 1.2) * rng.uniform(0.95, 1.05, 3)
        bias = rng.uniform(-0.05, 0.05)
        img = np.clip(img * gain.astype(np.float32) + bias, 0, 1) ** np.float32(rng.uniform(0.85, 1.15))
        if rng.random() < 0.3:
            img = _box_blur(img, 1) * 0.5 + img * 0.5
        # uniform noise with the variance of N(0, sigma^2): cheaper to draw than Gaussian noise
        sigma = rng.uniform(0.0, 0.02)
        img = img + (noise_rng.random(img.shape, dtype=np.float32) - np.float32(0.5)) * np.float32(sigma * 12 ** 0.5)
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


def segment_stats(labels: np.ndarray, xs: np.ndarray, ys: np.ndarray
                  ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Per-segment ``(big, mean_x, mean_y)``, each ``(n,)``, of ``labels`` ``(H, W)`` int ``0 … n-1``
    over the pixel coordinates ``xs``/``ys`` ``(H, W)``: ``big`` marks the segments above 0.5 % of the
    image, the ones a photo layout moves off its base surface (smaller fragments stay on it: no speckle)."""
    n = int(labels.max()) + 1
    flat = labels.ravel()
    cnt = np.bincount(flat, minlength=n).astype(np.float32)
    mx = np.bincount(flat, xs.ravel(), n) / np.maximum(cnt, 1)
    my = np.bincount(flat, ys.ravel(), n) / np.maximum(cnt, 1)
    return cnt > 0.005 * labels.size, mx, my


def check_supersample(factor) -> int:
    """``factor`` as an int, or ``ValueError`` unless it is an integer ``>= 1`` (bools refused)."""
    if isinstance(factor, bool) or int(factor) != factor or factor < 1:
        raise ValueError(f"supersample must be an integer >= 1, got {factor!r}")
    return int(factor)


def warp_residual(sample: StereoSample, offset: float = 0.0) -> float:
    """Mean ``|left - right sampled at x - d - offset|`` (bilinear) over the non-occluded pixels whose
    match lies inside the image: how well the ground truth (``offset`` px off) explains the pair."""
    h, w = sample.disp.shape
    xr = np.arange(w)[None] - sample.disp + offset
    x0 = np.clip(np.floor(xr).astype(int), 0, w - 2)
    t = (xr - x0)[..., None]
    rows = np.arange(h)[:, None]
    warped = sample.right[rows, x0] * (1 - t) + sample.right[rows, x0 + 1] * t
    ok = sample.noc & (xr >= 0) & (xr <= w - 1)
    return float(np.abs(warped - sample.left).mean(-1)[ok].mean())


def downsample_pair(pair: RenderedPair, factor: int) -> RenderedPair:
    """A pair rendered at ``factor`` times the size, reduced to its own size as a sensor would.

    The views are the mean of each ``factor x factor`` block (both views integrate the same area, so
    neither keeps detail the other lost: the right view of a forward warp is interpolated, the left
    one is not, and at the rendered size that difference is a fraction of a pixel's blur). The
    disparity of a block that shows one surface is the mean of its samples (exact for a plane: the
    value at the block's centre); a block across a depth edge takes the disparity of the sample whose
    surface covers most of the block (the first of them on a tie), so edges stay sharp and no
    disparity between two surfaces is invented. All disparities are divided by ``factor``; ``noc``
    holds where every sample is visible; ``ids_*`` are those of the chosen sample (left) and of the
    block's first sample (right).

    Args:
        pair: views ``(f*H, f*W, 3)``, ``disp``/``noc``/``ids_*`` ``(f*H, f*W)``, disparity in px of
            that size; ``factor`` ``f >= 1`` (1 returns ``pair`` itself).

    Returns:
        the pair at ``(H, W)``, disparity in px of ``(H, W)``.
    """
    f = check_supersample(factor)
    if f == 1:
        return pair
    hh, ww = pair.disp.shape
    if hh % f or ww % f:
        raise ValueError(f"a {hh}x{ww} render does not split into {f}x{f} blocks")
    h, w = hh // f, ww // f

    def blocks(a: np.ndarray) -> np.ndarray:  # (f*H, f*W, ...) -> (H, W, f*f, ...)
        b = a.reshape(h, f, w, f, *a.shape[2:]).swapaxes(1, 2)
        return b.reshape(h, w, f * f, *a.shape[2:])

    left = blocks(pair.left).mean(axis=2, dtype=np.float32)
    right = blocks(pair.right).mean(axis=2, dtype=np.float32)
    ids, d = blocks(pair.ids_left), blocks(pair.disp)
    votes = (ids[:, :, :, None] == ids[:, :, None, :]).sum(axis=3)  # (H, W, f*f): samples sharing each one's surface
    pick = np.argmax(votes, axis=2)[..., None]
    one_surface = (votes == f * f).all(axis=2)
    disp = np.where(one_surface, d.mean(axis=2), np.take_along_axis(d, pick, 2)[..., 0]) / np.float32(f)
    noc = blocks(pair.noc).all(axis=2)
    ids_left = np.take_along_axis(ids, pick, 2)[..., 0]
    ids_right = pair.ids_right[::f, ::f]
    return RenderedPair(left, right, disp.astype(np.float32), noc, ids_left, ids_right)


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
