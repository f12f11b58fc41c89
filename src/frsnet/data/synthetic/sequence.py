"""Synthetic stereo video: a panning camera over one rendered scene, with exact ground truth per frame.

:func:`pan_sequence` crops the same window out of both views of one large rendered pair, moving the
window by ``step = (dy, dx)`` px per frame. Cropping a rectified pair at one window in both views keeps
it rectified with the same disparities, so every frame is an exact stereo pair; the scene is static
and the motion between frames is known: frame ``t`` at ``(v, u)`` shows what frame ``t − 1`` showed at
``(v + dy, u + dx)`` (an image-plane pan, no parallax change). :func:`aligned_previous` warps the
previous frame's disparity onto the current frame by that motion, and :func:`temporal_inconsistency`
is the mean ``|d_t − d_{t−1}|`` over the pixels both frames see.
"""
from __future__ import annotations

import numpy as np

from .sample import StereoSample


def pan_sequence(sample: StereoSample, frames: int, size: tuple[int, int], step: tuple[int, int],
                 start: tuple[int, int] = (0, 0)) -> list[StereoSample]:
    """``frames`` pairs of ``size = (h, w)`` cropped from ``sample`` at ``start + t · step`` (px, integers).

    Raises ``ValueError`` when a window leaves the rendered pair.
    """
    h, w = size
    (dy, dx), (y0, x0) = step, start
    big_h, big_w = sample.disp.shape
    if frames < 1:
        raise ValueError(f"a sequence needs at least one frame, got {frames}")
    out = []
    for t in range(frames):
        y, x = y0 + t * dy, x0 + t * dx
        if y < 0 or x < 0 or y + h > big_h or x + w > big_w:
            raise ValueError(f"frame {t}: window {w}x{h} at ({x}, {y}) leaves the {big_w}x{big_h} rendered pair")
        win = (slice(y, y + h), slice(x, x + w))
        out.append(StereoSample(sample.left[win].copy(), sample.right[win].copy(), sample.disp[win].copy(),
                                sample.noc[win].copy()))
    return out


def aligned_previous(prev: np.ndarray, step: tuple[int, int]) -> tuple[np.ndarray, np.ndarray]:
    """``prev`` ``(h, w)`` moved onto the next frame: ``out[v, u] = prev[v + dy, u + dx]``; and the bool
    mask of the pixels the previous frame saw."""
    dy, dx = step
    h, w = prev.shape
    out = np.zeros_like(prev)
    seen = np.zeros((h, w), bool)
    vs, us = slice(max(0, -dy), min(h, h - dy)), slice(max(0, -dx), min(w, w - dx))
    ps, pu = slice(vs.start + dy, vs.stop + dy), slice(us.start + dx, us.stop + dx)
    out[vs, us] = prev[ps, pu]
    seen[vs, us] = True
    return out, seen


def temporal_inconsistency(prev: np.ndarray, cur: np.ndarray, step: tuple[int, int],
                           mask: np.ndarray | None = None) -> float:
    """Mean ``|cur − prev moved by step|`` (px) over the pixels both frames see (and ``mask``)."""
    moved, seen = aligned_previous(prev, step)
    m = seen if mask is None else seen & mask
    if not m.any():
        raise ValueError("the two frames share no pixel")
    return float(np.abs(cur - moved)[m].mean())
