"""KITTI-style colour error maps (the KITTI 2015 devkit's log-colour scale, written from its description).

Each valid pixel gets the normalised error ``n = min(e / 3 px, (e / |gt|) / 0.05)`` — so ``n >= 1``
exactly where the pixel is a D1 outlier — and the colour of the bin of ``n`` in :data:`LOG_COLORS`
(blue = small, red = large, bins doubling in width). Pixels outside the non-occluded mask (when one is
given) are drawn at half brightness, pixels without ground truth black, and, as in the devkit, each
coloured pixel is dilated to its 3x3 neighbourhood so that sparse (KITTI LiDAR) ground truth is visible.
"""
from __future__ import annotations

import numpy as np

# (n_low, n_high, R, G, B): normalised-error bin and its colour.
LOG_COLORS = (
    (0.0 / 3, 0.1875 / 3, 49, 54, 149),
    (0.1875 / 3, 0.375 / 3, 69, 117, 180),
    (0.375 / 3, 0.75 / 3, 116, 173, 209),
    (0.75 / 3, 1.5 / 3, 171, 217, 233),
    (1.5 / 3, 3.0 / 3, 224, 243, 248),
    (3.0 / 3, 6.0 / 3, 254, 224, 144),
    (6.0 / 3, 12.0 / 3, 253, 174, 97),
    (12.0 / 3, 24.0 / 3, 244, 109, 67),
    (24.0 / 3, 48.0 / 3, 215, 48, 39),
    (48.0 / 3, np.inf, 165, 0, 38),
)


def normalised_error(pred: np.ndarray, gt: np.ndarray, abs_px: float = 3.0, rel: float = 0.05) -> np.ndarray:
    """``(H, W)`` ``min(|pred-gt| / abs_px, |pred-gt| / |gt| / rel)``; ``>= 1`` marks a D1 outlier."""
    e = np.abs(pred.astype(np.float64) - gt.astype(np.float64))
    with np.errstate(divide="ignore", invalid="ignore"):
        relative = np.where(gt != 0, e / np.abs(gt) / rel, np.inf)
    n = np.minimum(e / abs_px, relative)
    return np.where(np.isnan(n), np.inf, n)


def error_image(pred, gt, valid, valid_noc=None, dilate: bool = True) -> np.ndarray:
    """Colour error map.

    Args:
        pred, gt: ``(H, W)`` disparities in px at the same resolution.
        valid: ``(H, W)`` bool, pixels with ground truth.
        valid_noc: optional ``(H, W)`` bool non-occluded mask; valid pixels outside it are darkened.
        dilate: spread each valid pixel's colour to its 3x3 neighbourhood (devkit behaviour).
    Returns:
        ``(H, W, 3)`` uint8 RGB.
    """
    pred = np.asarray(pred)
    gt = np.asarray(gt)
    valid = np.asarray(valid, dtype=bool) & np.isfinite(gt)
    if not (pred.shape == gt.shape == valid.shape) or gt.ndim != 2:
        raise ValueError(f"pred {pred.shape}, gt {gt.shape} and valid {valid.shape} must be the same (H, W)")
    n = normalised_error(pred, np.where(valid, gt, 0.0))
    lows = np.array([c[0] for c in LOG_COLORS])
    colours = np.array([c[2:] for c in LOG_COLORS], dtype=np.float64)
    idx = np.clip(np.searchsorted(lows, n, side="right") - 1, 0, len(LOG_COLORS) - 1)
    rgb = colours[idx]
    if valid_noc is not None:
        occluded = valid & ~np.asarray(valid_noc, dtype=bool)
        rgb[occluded] *= 0.5
    rgb = np.where(valid[..., None], rgb, 0.0).astype(np.uint8)
    if not dilate:
        return rgb
    h, w = valid.shape
    out = np.zeros_like(rgb)
    covered = np.zeros((h, w), dtype=bool)
    # Paint the 3x3 neighbourhoods; a pixel with its own ground truth keeps its own colour.
    for dy in (-1, 0, 1):
        for dx in (-1, 0, 1):
            if dy == 0 and dx == 0:
                continue
            src = np.zeros((h, w), dtype=bool)
            shifted = np.zeros_like(rgb)
            ys, yd = slice(max(0, -dy), h - max(0, dy)), slice(max(0, dy), h - max(0, -dy))
            xs, xd = slice(max(0, -dx), w - max(0, dx)), slice(max(0, dx), w - max(0, -dx))
            src[yd, xd] = valid[ys, xs]
            shifted[yd, xd] = rgb[ys, xs]
            take = src & ~covered & ~valid
            out[take] = shifted[take]
            covered |= take
    out[valid] = rgb[valid]
    return out


def save_error_image(path, pred, gt, valid, valid_noc=None) -> None:
    """Write :func:`error_image` as an RGB PNG."""
    from PIL import Image

    Image.fromarray(error_image(pred, gt, valid, valid_noc)).save(path)
