"""Local search: move the network's map by up to ±3 px where full-resolution patches match better.

The network finds the right surface but places it imprecisely: on the Middlebury validation pairs its
bad-1 is 31 % against SGBM's 22 % at a lower EPE (docs/model-card.md, session 18). A classical matcher
is precise where there is texture, because it scores every candidate on the image itself. This step
does that around the network's answer only, so it keeps the network's global view:

    a, b      = grey left and right images (channel mean), (B, 1, H, W) in [0, 1]
    k         = −R, −R + S, …, R                                   offsets, px (R = 3, S = 0.5: 13 of them)
    z_k(x)    = ZNCC over W × W windows (W = 7) of a and of b warped by d + k      in [−1, 1]
    k*(x)     = argmax_k z_k(x);  δ = the vertex of the parabola through z at k* − S, k*, k* + S
    d'(x)     = d(x) + k* + δ·S     where k* = 0 (sub-pixel only) or z_{k*} − z_0 > M (M = 0.05),
                d(x)                elsewhere

It is a winner-take-all on a small window, so it adds outliers on flat patches and near occlusions;
it runs before the occlusion fill and the guided median
(:class:`~frsnet.models.frsnet.FRSNet`'s order), which remove them: run after the median instead, the
same search is worse on every family. The settings were fixed before measuring (the bad-3 threshold
as the radius, half-pixel steps, the 7 × 7 window of :func:`~frsnet.models.confidence.zncc`) and a
small grid around them on devval moved Middlebury bad-3 by less than ±0.15 points (the model card).
Memory: a handful of full-resolution maps whatever the number of offsets (the best score, its
neighbours and offset are kept as the offsets are scanned). No parameters; gradients flow through the
chosen offset's parabola and the warp's bilinear weights, not through the choice.
"""
from __future__ import annotations

import torch
from torch import Tensor, nn

from frsnet.ops.warp import warp

from .confidence import patch_stats, zncc_patches

SEARCH_RADIUS_PX = 3.0
"""Largest offset tried on either side of the network's disparity, px at full resolution."""
SEARCH_STEP_PX = 0.5
"""Spacing of the offsets tried, px."""
SEARCH_WINDOW = 7
"""Side of the square ZNCC window, px (odd)."""
SEARCH_MARGIN = 0.05
"""Correlation by which another offset must beat the network's own (offset 0) to replace it."""


def check_settings(radius: float, step: float, window: int, margin: float) -> None:
    """ValueError unless ``radius >= 0``, ``step > 0``, ``window`` odd and ``>= 1`` and ``margin >= 0``."""
    if not (radius >= 0 and step > 0 and window >= 1 and window % 2 == 1 and margin >= 0):
        raise ValueError(f"local search needs radius >= 0, step > 0, an odd window >= 1 and margin >= 0, got "
                         f"radius={radius}, step={step}, window={window}, margin={margin}")


def local_search(disp: Tensor, left: Tensor, right: Tensor, radius: float = SEARCH_RADIUS_PX,
                 step: float = SEARCH_STEP_PX, window: int = SEARCH_WINDOW, margin: float = SEARCH_MARGIN,
                 eps: float = 1e-4) -> Tensor:
    """The map after the search of the module doc.

    Args:
        disp: ``(B, 1, H, W)`` px, the left view's disparity at the images' resolution.
        left, right: ``(B, C, H, W)`` in [0, 1] (grey is their channel mean).
        radius, step: offsets ``k = −radius … radius`` in steps of ``step`` px (``radius / step`` rounded).
        window: odd ZNCC window side, px. margin: correlation an offset must gain over offset 0.
        eps: variance floor of the ZNCC (flat patches score about 0).

    Returns:
        ``(B, 1, H, W)`` px, in ``disp``'s dtype (computed in float32, or float64 for float64 input).
    """
    if disp.dim() != 4 or disp.shape[1] != 1 or left.shape != right.shape or left.shape[-2:] != disp.shape[-2:] \
            or left.shape[0] != disp.shape[0]:
        raise ValueError(f"local_search expects disp (B, 1, H, W) and left, right (B, C, H, W) of its size, got "
                         f"{tuple(disp.shape)}, {tuple(left.shape)} and {tuple(right.shape)}")
    check_settings(radius, step, window, margin)
    dtype = torch.promote_types(disp.dtype, torch.float32)  # float32, or float64 kept (the tests' loops)
    d = disp.to(dtype)
    a = left.to(dtype).mean(dim=1, keepdim=True)
    b = right.to(dtype).mean(dim=1, keepdim=True)
    stats = patch_stats(a, window)  # the left patches' mean and variance, once for every offset
    n = int(round(radius / step))
    neg = torch.full_like(d, -2.0)  # below any correlation
    best, lo, hi, prev = neg, neg, neg, neg
    idx = torch.zeros_like(d)
    centre = neg
    for i in range(2 * n + 1):
        bw, _ = warp(b, d + (i - n) * step)
        z = zncc_patches(a, stats, bw, window, eps)
        hi = torch.where(idx == i - 1, z, hi)  # the best so far was the previous offset: z is its right neighbour
        better = z > best
        best, lo = torch.where(better, z, best), torch.where(better, prev, lo)
        hi, idx = torch.where(better, neg, hi), torch.where(better, torch.full_like(d, float(i)), idx)
        if i == n:
            centre = z
        prev = z
    denom = lo - 2 * best + hi
    inner = (idx > 0) & (idx < 2 * n) & (denom < -1e-6)
    delta = torch.where(inner, 0.5 * (lo - hi) / denom.clamp(max=-1e-6), torch.zeros_like(d)).clamp(-0.5, 0.5)
    moved = d + (idx - n) * step + delta * step
    keep = (idx == n) | (best - centre > margin)
    return torch.where(keep, moved, d).to(disp.dtype)


class LocalSearch(nn.Module):
    """:func:`local_search` as a module (no parameters): ``(disp (B, 1, H, W) px, left, right (B, C, H, W)
    in [0, 1]) → (B, 1, H, W) px``. :class:`~frsnet.models.frsnet.FRSNet` applies it to its final map in
    eval mode, after the edge propagation and before the occlusion fill."""

    def __init__(self, radius: float = SEARCH_RADIUS_PX, step: float = SEARCH_STEP_PX, window: int = SEARCH_WINDOW,
                 margin: float = SEARCH_MARGIN) -> None:
        super().__init__()
        check_settings(radius, step, window, margin)
        self.radius, self.step, self.window, self.margin = float(radius), float(step), int(window), float(margin)

    def forward(self, disp: Tensor, left: Tensor, right: Tensor) -> Tensor:
        return local_search(disp, left, right, self.radius, self.step, self.window, self.margin)

    def extra_repr(self) -> str:
        return f"radius={self.radius}, step={self.step}, window={self.window}, margin={self.margin}"
