"""Video: the image motion between two frames, and a temporal filter on the disparity.

A network predicts every frame afresh, so its errors flicker from frame to frame even where the
scene stands still. Depth cameras answer this with a recursive temporal filter (an exponential
moving average per pixel, reset where the value jumps); a moving camera needs the previous result
moved onto the new frame first. Here:

* :func:`estimate_shift` — the global image translation between two frames, by phase correlation
  of the grey images (Hann-windowed), refined to sub-pixel by a global Lucas–Kanade step. It models
  a pan (and the small shifts of a slowly moving camera); under a zoom or a rotation the filter's
  checks below reject most pixels, so the filter then does little, rather than harm.
* :func:`shift_map` — a map moved by that translation (bilinear), with the mask of the pixels the
  previous frame saw.
* :class:`TemporalFilter` — where a pixel shows the same surface as the moved previous frame (the
  grey images agree over a small box), a new disparity that jumps by more than ``delta`` px from the
  previous *filtered* one is replaced by it unless it matches the stereo pair better (ZNCC, by the
  local search's margin), and one within ``delta`` is blended, ``α d_t + (1 − α) d̂_{t−1}``.
  Elsewhere (moving objects, disocclusions, new content at the border) the new disparity stays.

Why both rules: on synthetic sequences most of the frame-to-frame difference of independent
predictions is in a few large jumps (2.4 % of the pixels changing by more than 10 px carry 63 % of
it; docs/predict.md), which an average only halves; the small noise is what the average is for. For
independent errors of standard deviation σ inside ``delta``, the blended frames' difference has
standard deviation ``α σ √(2 / (2 − α))`` against ``√2 σ`` unfiltered: 0.41× at α = 0.5. A surface
whose disparity really changes by less than ``delta`` per frame lags by ``(1 − α) / α`` frames' worth
of change (one at α = 0.5); one that jumps is followed when the new value matches better.

Shapes: images ``(1, 3, H, W)`` in [0, 1], disparities ``(1, 1, H, W)`` px of the full frame.
"""
from __future__ import annotations

import math

import torch
import torch.nn.functional as F
from torch import Tensor

from .confidence import box_replicate, zncc
from .local_search import SEARCH_MARGIN, SEARCH_WINDOW


def grey(img: Tensor) -> Tensor:
    """``(B, 3, H, W)`` → ``(B, 1, H, W)``, the channel mean (float32)."""
    return img.float().mean(dim=1, keepdim=True)


def _shrunk(img: Tensor, max_side: int) -> tuple[Tensor, float, float]:
    """Grey ``(1, 1, h, w)`` area-shrunk by an integer factor so the longer side is at most
    ``max_side``, and the factors (full px per shrunk px) along y and x."""
    h, w = img.shape[-2:]
    f = max(1, math.ceil(max(h, w) / max_side))
    g = grey(img)
    if f == 1:
        return g, 1.0, 1.0
    size = (max(1, h // f), max(1, w // f))
    return F.adaptive_avg_pool2d(g, size), h / size[0], w / size[1]


def _phase_correlation(a: Tensor, b: Tensor) -> tuple[float, float]:
    """Integer ``(dy, dx)`` with ``b[v, u] ≈ a[v + dy, u + dx]`` for grey ``(1, 1, h, w)`` images."""
    a, b = a[0, 0].double(), b[0, 0].double()
    hh, ww = a.shape
    win = torch.outer(torch.hann_window(hh, periodic=False, dtype=a.dtype),
                      torch.hann_window(ww, periodic=False, dtype=a.dtype))
    fa, fb = torch.fft.fft2((a - a.mean()) * win), torch.fft.fft2((b - b.mean()) * win)
    cross = fa * fb.conj()
    r = torch.fft.ifft2(cross / cross.abs().clamp(min=1e-12)).real  # peak at (dy, dx) mod size
    py, px = divmod(int(r.argmax()), ww)
    return float(py if py <= hh // 2 else py - hh), float(px if px <= ww // 2 else px - ww)


def estimate_shift(prev: Tensor, cur: Tensor, max_side: int = 1024, iterations: int = 5) -> tuple[float, float]:
    """``(dy, dx)`` px such that ``cur[v, u] ≈ prev[v + dy, u + dx]`` (the convention of
    :func:`~frsnet.data.synthetic.sequence.pan_sequence`), for images ``(1, C, H, W)``.

    On the grey images area-shrunk to a longer side of at most ``max_side``: phase correlation finds
    the shift to a pixel (it is exact for a translation and ignores brightness), then
    ``iterations`` Gauss–Newton steps of a global translation (Lucas–Kanade over the whole frame,
    least squares over the pixels both frames see; from the second step on, leaving out those whose
    residual exceeds three median absolute residuals: moving objects) make it sub-pixel.
    """
    a, gy_f, gx_f = _shrunk(prev, max_side)
    b, _, _ = _shrunk(cur, max_side)
    dy, dx = _phase_correlation(a, b)  # in shrunk pixels
    for it in range(iterations):
        p, seen = shift_map(a, (dy, dx))
        gy = torch.zeros_like(p)
        gx = torch.zeros_like(p)
        gy[..., 1:-1, :] = 0.5 * (p[..., 2:, :] - p[..., :-2, :])
        gx[..., :, 1:-1] = 0.5 * (p[..., :, 2:] - p[..., :, :-2])
        m = seen.clone()
        m[..., :1, :] = m[..., -1:, :] = False
        m[..., :, :1] = m[..., :, -1:] = False
        e = (b - p)[m].double()
        gx_m, gy_m = gx[m].double(), gy[m].double()
        if it > 0:  # robust once roughly aligned: pixels that do not follow the frame's motion (moving
            # objects, new content) keep large residuals; leave out those beyond 3 median absolute residuals
            inlier = e.abs() <= 3 * e.abs().median().clamp(min=1e-4)
            e, gx_m, gy_m = e[inlier], gx_m[inlier], gy_m[inlier]
        A = torch.tensor([[float((gx_m * gx_m).sum()), float((gx_m * gy_m).sum())],
                          [float((gx_m * gy_m).sum()), float((gy_m * gy_m).sum())]], dtype=torch.float64)
        rhs = torch.tensor([float((gx_m * e).sum()), float((gy_m * e).sum())], dtype=torch.float64)
        if float(torch.linalg.det(A)) <= 1e-9 * float(A.trace()) ** 2 + 1e-12:
            break  # no texture to align on
        step_x, step_y = (float(v) for v in torch.linalg.solve(A, rhs))
        dy, dx = dy + max(-1.0, min(1.0, step_y)), dx + max(-1.0, min(1.0, step_x))
    return dy * gy_f, dx * gx_f


def shift_map(x: Tensor, shift: tuple[float, float]) -> tuple[Tensor, Tensor]:
    """``x (B, C, H, W)`` moved by ``shift = (dy, dx)``: ``out[v, u] = x[v + dy, u + dx]`` (bilinear,
    edges replicated), and ``seen (B, 1, H, W)`` bool, where ``(v + dy, u + dx)`` lies inside."""
    dy, dx = (float(s) for s in shift)
    b, _, h, w = x.shape
    ys = torch.arange(h, dtype=torch.float32, device=x.device) + dy
    xs = torch.arange(w, dtype=torch.float32, device=x.device) + dx
    gy, gx = torch.meshgrid(ys, xs, indexing="ij")
    seen = ((gy >= 0) & (gy <= h - 1) & (gx >= 0) & (gx <= w - 1))[None, None].expand(b, 1, h, w)
    if dy == 0.0 and dx == 0.0:
        return x, seen
    grid = torch.stack([2 * gx / max(w - 1, 1) - 1, 2 * gy / max(h - 1, 1) - 1], dim=-1)[None].expand(b, h, w, 2)
    out = F.grid_sample(x.float(), grid, mode="bilinear", padding_mode="border", align_corners=True)
    return out.to(x.dtype), seen


class TemporalFilter:
    """Keep the previous frame's disparity where the new one jumps without matching better, and blend
    the two where they agree; only where the pixel shows the same surface as the moved previous frame.

    With ``p`` the previous filtered disparity and ``l_p`` the previous left image, both moved by
    :func:`shift_map`, and ``z(d)`` the ZNCC of ``window_zncc``-square grey patches of the left image
    and of the right image warped by ``d`` (:mod:`~frsnet.models.local_search`'s score)::

        same(x)  = seen(x) and mean over a window × window box of |grey(l) − grey(l_p)| ≤ tau
        d(x)    ← p(x)                     where same, |d − p| > delta and z(d) − z(p) ≤ margin
        d(x)    ← α d(x) + (1 − α) p(x)    where same and |d − p| ≤ delta

    The first rule stops the large flickers (a textureless patch or an occlusion edge whose answer
    jumps from frame to frame), which carry most of the frame-to-frame difference; the second
    averages the small noise. A new disparity that matches the pair better by more than ``margin``
    wins, so a changed surface is followed.

    Args:
        alpha: weight of the new frame, in (0, 1] (1: no blending).
        delta: px; the largest difference that is blended.
        tau: largest mean absolute grey difference (images in [0, 1]) for a pixel to show the same surface.
        window: the photometric box side (odd).
        margin: correlation by which a jumping new disparity must beat the previous one (the local
            search's 0.05); ``None``: no first rule (blend only).
        window_zncc: the ZNCC window side (odd; the local search's 7).
    """

    def __init__(self, alpha: float = 0.5, delta: float = 1.0, tau: float = 0.04, window: int = 5,
                 margin: float | None = SEARCH_MARGIN, window_zncc: int = SEARCH_WINDOW) -> None:
        if not 0 < alpha <= 1:
            raise ValueError(f"alpha must be in (0, 1], got {alpha}")
        if delta <= 0 or tau <= 0:
            raise ValueError(f"delta and tau must be > 0, got {delta}, {tau}")
        if window < 1 or window % 2 == 0 or window_zncc < 1 or window_zncc % 2 == 0:
            raise ValueError(f"the windows must be odd and >= 1, got {window}, {window_zncc}")
        if margin is not None and margin < 0:
            raise ValueError(f"margin must be >= 0 (or None), got {margin}")
        self.alpha, self.delta, self.tau, self.window = float(alpha), float(delta), float(tau), int(window)
        self.margin = None if margin is None else float(margin)
        self.window_zncc = int(window_zncc)

    def same_surface(self, left: Tensor, prev_left: Tensor, seen: Tensor) -> Tensor:
        """``(1, 1, H, W)`` bool: the moved previous left image (``prev_left``) agrees with ``left``."""
        return seen & (box_replicate((grey(left) - grey(prev_left)).abs(), self.window) <= self.tau)

    def score(self, disp: Tensor, left: Tensor, right: Tensor) -> Tensor:
        """ZNCC in [−1, 1] of the left patches and the right image warped by ``disp``, ``(1, 1, H, W)``
        (:func:`~frsnet.models.confidence.zncc`)."""
        return zncc(left, right, disp.float(), self.window_zncc)

    def __call__(self, disp: Tensor, left: Tensor, right: Tensor, prev_disp: Tensor, prev_left: Tensor,
                 seen: Tensor) -> tuple[Tensor, Tensor]:
        """The filtered ``disp (1, 1, H, W)`` px (same dtype) and the mask of the pixels it changed
        (kept from or blended with ``prev_disp``)."""
        d, p = disp.float(), prev_disp.float()
        same = self.same_surface(left, prev_left, seen)
        close = (d - p).abs() <= self.delta
        out = torch.where(same & close, self.alpha * d + (1 - self.alpha) * p, d)
        changed = same & close
        if self.margin is not None:
            jump = same & ~close
            keep = jump & (self.score(d, left, right) - self.score(p, left, right) <= self.margin)
            out = torch.where(keep, p, out)
            changed = changed | keep
        return out.to(disp.dtype), changed
