"""Candidate propagation between iCFR scales: a parameter-free alternative to bilinear up-sampling at edges.

Bilinear up-sampling of a coarse disparity map blends the two surfaces of a depth edge into values that
belong to neither, and the next head reaches only ±D_cv/2 of its cells (docs/model-card.md: the edges
are lost on the way 1/12 → 1/6 → 1/3). Where the coarse map varies by more than ``tau`` px (of the fine
scale) within a ``k × k`` window around a fine pixel's parent cell, the pixel instead takes the
candidate — one of the window's coarse values, or the bilinear value — whose warped right features
correlate best with its left features, the correlation averaged over a ``box × box`` window
(PatchMatch's propagation step, one iteration, no parameters)::

    cand_0      = bilinear(d)                                (B, 1, H, W) px of the fine scale
    cand_1..k²  = f · d[parent + o],  o in the k × k window  f = W / w (×2 between iCFR scales)
    score_n     = box_mean( mean_c  L[c] · warp(R, cand_n)[c] ), -1e9 where x - cand_n leaves the image
    d_up        = cand_argmax(score)   where  max(cand_1..) - min(cand_1..) > tau,  else cand_0

``L``, ``R``: the left and right features at the fine scale (the AA head's first projection when the
loop passes it). Gradients flow to the chosen candidate's value, not through the choice.
"""
from __future__ import annotations

import torch
import torch.nn.functional as F
from torch import Tensor, nn

from ..ops.warp import warp
from .refinement import upsample_disparity

INVALID = -1e9
"""Score of a candidate whose match falls outside the right image."""


def window_candidates(disp: Tensor, size: tuple[int, int], k: int) -> Tensor:
    """``disp (B, 1, h, w)`` px → ``(B, 1 + k², H, W)`` px of the fine grid ``size``: the bilinear
    up-sampling, then the ``k × k`` coarse cells around each fine pixel's nearest coarse cell (row-major,
    edges replicated), values scaled by ``W / w``."""
    if k < 1 or k % 2 == 0:
        raise ValueError(f"propagation window k must be odd and >= 1, got {k}")
    b, _, h, w = disp.shape
    factor = size[1] / w
    win = F.unfold(F.pad(disp, [k // 2] * 4, mode="replicate"), k).view(b, k * k, h, w)
    win = F.interpolate(win, size=size, mode="nearest") * factor
    return torch.cat([upsample_disparity(disp, size), win], dim=1)


def match_scores(left: Tensor, right: Tensor, cand: Tensor, box: int) -> Tensor:
    """``left, right (B, C, H, W)``, ``cand (B, N, H, W)`` px → ``(B, N, H, W)``: the channel-mean
    correlation of ``left`` with ``right`` warped by each candidate, averaged over a ``box × box``
    window (pixels outside the image not counted), :data:`INVALID` where the match leaves the image."""
    out = []
    for n in range(cand.shape[1]):
        rw, valid = warp(right, cand[:, n:n + 1])
        c = (left * rw).mean(1, keepdim=True).float()
        if box > 1:
            c = F.avg_pool2d(c, box, 1, box // 2, count_include_pad=False)
        out.append(torch.where(valid > 0, c, torch.full_like(c, INVALID)))
    return torch.cat(out, dim=1)


CANDIDATES = ("window", "extremes")


def propagate(disp: Tensor, left: Tensor, right: Tensor, k: int = 5, tau: float = 4.0, box: int = 7,
              candidates: str = "window") -> Tensor:
    """``disp (B, 1, h, w)`` px of the coarse scale, ``left/right (B, C, H, W)`` fine features →
    ``(B, 1, H, W)`` px of the fine scale (see the module doc). ``candidates="extremes"`` scores only
    the bilinear value and the window's smallest and largest (the two sides of an edge): 3 warps
    instead of ``1 + k²``."""
    if candidates not in CANDIDATES:
        raise ValueError(f"candidates must be one of {CANDIDATES}, got {candidates!r}")
    size = tuple(left.shape[-2:])
    cand = window_candidates(disp.to(torch.promote_types(disp.dtype, torch.float32)), size, k)
    lo, hi = cand[:, 1:].amin(1, keepdim=True), cand[:, 1:].amax(1, keepdim=True)
    spread = hi - lo
    if candidates == "extremes":
        cand = torch.cat([cand[:, :1], lo, hi], dim=1)
    with torch.no_grad():  # the choice is not differentiable; the chosen value is
        best = match_scores(left, right, cand.to(left.dtype), box).argmax(1, keepdim=True)
    return torch.where(spread > tau, cand.gather(1, best), cand[:, :1])


class Propagation(nn.Module):
    """:func:`propagate` as a module (no parameters): ``(disp (B,1,h,w), left, right (B,C,H,W)) → (B,1,H,W)``."""

    def __init__(self, k: int = 5, tau: float = 4.0, box: int = 7, candidates: str = "window") -> None:
        super().__init__()
        if candidates not in CANDIDATES:
            raise ValueError(f"candidates must be one of {CANDIDATES}, got {candidates!r}")
        self.candidates = candidates
        if k < 1 or k % 2 == 0:
            raise ValueError(f"propagation window k must be odd and >= 1, got {k}")
        if not tau >= 0 or box < 1:
            raise ValueError(f"propagation needs tau >= 0 and box >= 1, got tau={tau}, box={box}")
        self.k, self.tau, self.box = int(k), float(tau), int(box)

    def forward(self, disp: Tensor, left: Tensor, right: Tensor) -> Tensor:
        return propagate(disp, left, right, self.k, self.tau, self.box, self.candidates)

    def extra_repr(self) -> str:
        return f"k={self.k}, tau={self.tau}, box={self.box}, candidates={self.candidates!r}"
