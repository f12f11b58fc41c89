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


def box_mean(x: Tensor, box: int) -> Tensor:
    """``x (B, C, H, W)`` → its mean over the ``box × box`` window around each pixel, pixels outside
    the image not counted (``avg_pool2d(x, box, 1, box // 2, count_include_pad=False)``), as two
    running sums: a cost that does not grow with ``box`` (7×7 pooling is ~4× slower on a CPU)."""
    if box <= 1:
        return x
    r = box // 2
    h, w = x.shape[-2:]
    dtype = x.dtype
    x = x.double() if dtype == torch.float64 else x.float()
    s = F.pad(x, (r + 1, r)).cumsum(3)
    s = s[..., box:] - s[..., :-box]  # row sums over x-r … x+r
    s = F.pad(s, (0, 0, r + 1, r)).cumsum(2)
    s = s[..., box:, :] - s[..., :-box, :]
    def inside(n: int) -> Tensor:  # how many of i-r … i+r lie in 0 … n-1
        i = torch.arange(n, device=x.device)
        return (i + r).clamp(max=n - 1) - (i - r).clamp(min=0) + 1

    return (s / (inside(h).view(-1, 1) * inside(w).view(1, -1)).to(s.dtype)).to(dtype)


def box_neighbourhood(active: Tensor, box: int) -> Tensor:
    """``active (B, 1, H, W)`` bool → the pixels within the ``box × box`` window of an active one (bool):
    where a sparse scoring needs correlations."""
    return F.max_pool2d(active.float(), box, 1, box // 2) > 0 if box > 1 else active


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
        c = box_mean((left * rw).mean(1, keepdim=True).float(), box)
        out.append(torch.where(valid > 0, c, torch.full_like(c, INVALID)))
    return torch.cat(out, dim=1)


def _sample_rows(right: Tensor, idx: Tensor, x: Tensor) -> Tensor:
    """Linear samples ``(N, C)`` of ``right (B, C, H, W)`` at ``x (N,)`` px along the rows of the flat
    pixel indices ``idx (N,)`` (over ``B*H*W``), zero where ``x`` is outside ``[0, W-1]`` — what
    :func:`~frsnet.ops.warp.warp` gives on that row, computed the same way: one ``grid_sample`` on the
    ``B`` images stacked into one of ``B*H`` rows, with warp's normalisation (a row's integer ``y``
    makes the vertical blend exact), so for ``B = 1`` the values are warp's own."""
    b, c, h, w = right.shape
    stacked = right.transpose(0, 1).reshape(1, c, b * h, w)
    y = (idx // w).to(x.dtype)
    gx = 2.0 * x / max(w - 1, 1) - 1.0
    gy = 2.0 * y / max(b * h - 1, 1) - 1.0
    grid = torch.stack([gx, gy], dim=-1).view(1, 1, -1, 2).to(right.dtype)
    out = F.grid_sample(stacked, grid, mode="bilinear", padding_mode="zeros", align_corners=True)[0, :, 0].t()
    inside = ((x >= 0) & (x <= w - 1)).unsqueeze(1).to(out.dtype)
    return out * inside


def match_scores_at(left: Tensor, right: Tensor, cand: Tensor, box: int, active: Tensor) -> Tensor:
    """:func:`match_scores` at the ``active`` pixels only (``(B, 1, H, W)`` bool), as ``(N, n_cand)`` for
    ``active.nonzero()``'s order: the correlations are computed on the active pixels and their
    ``box`` neighbourhood alone (a sparse warp), so the cost follows the number of edge pixels."""
    n = cand.shape[1]
    idx = box_neighbourhood(active, box).flatten().nonzero().squeeze(1)  # over B*H*W, row-major
    act = active.flatten().nonzero().squeeze(1)
    call = cand.permute(0, 2, 3, 1).reshape(-1, n)
    return scores_at_indices(left, right, idx, call[idx], act, call[act], box)


def scores_at_indices(left: Tensor, right: Tensor, idx: Tensor, cand_idx: Tensor, act: Tensor, cand_act: Tensor,
                      box: int) -> Tensor:
    """:func:`match_scores_at`'s work on flat pixel indices (over ``B*H*W``, row-major): ``idx (M,)`` the
    pixels whose correlations are needed (the active ones and their ``box`` neighbourhood) with their
    candidates ``cand_idx (M, n)`` px, ``act (A,)`` the active pixels with ``cand_act (A, n)`` →
    ``(A, n)`` scores (for callers that gather candidates at those pixels without a dense map)."""
    b, c, h, w = left.shape
    n = cand_idx.shape[1]
    xs = (idx % w).to(cand_idx.dtype)
    lsel = left.permute(0, 2, 3, 1).reshape(-1, c)[idx]
    xa = (act % w).to(cand_act.dtype).unsqueeze(1) - cand_act  # (A, n): where the matches land
    valid = (xa >= 0) & (xa <= w - 1)
    out = torch.empty(act.numel(), n, dtype=torch.float32, device=left.device)
    for k in range(n):
        corr = (lsel * _sample_rows(right, idx, xs - cand_idx[:, k])).mean(1).float()
        dense = torch.zeros(b * h * w, dtype=torch.float32, device=left.device)
        dense[idx] = corr
        if box > 1:
            dense = box_mean(dense.view(b, 1, h, w), box).flatten()
        out[:, k] = dense[act]
    return torch.where(valid, out, torch.full_like(out, INVALID))


CANDIDATES = ("window", "extremes")


def propagate(disp: Tensor, left: Tensor, right: Tensor, k: int = 5, tau: float = 4.0, box: int = 7,
              candidates: str = "window", sparse: bool = True) -> Tensor:
    """``disp (B, 1, h, w)`` px of the coarse scale, ``left/right (B, C, H, W)`` fine features →
    ``(B, 1, H, W)`` px of the fine scale (see the module doc). ``candidates="extremes"`` scores only
    the bilinear value and the window's smallest and largest (the two sides of an edge): 3 warps
    instead of ``1 + k²``. ``sparse`` (the default) scores only the pixels that propagate, and their box
    neighbourhood (:func:`match_scores_at`); ``False`` scores every pixel (:func:`match_scores`), the
    same result at a cost that does not depend on how many pixels sit at edges."""
    if candidates not in CANDIDATES:
        raise ValueError(f"candidates must be one of {CANDIDATES}, got {candidates!r}")
    size = tuple(left.shape[-2:])
    cand = window_candidates(disp.to(torch.promote_types(disp.dtype, torch.float32)), size, k)
    lo, hi = cand[:, 1:].amin(1, keepdim=True), cand[:, 1:].amax(1, keepdim=True)
    spread = hi - lo
    if candidates == "extremes":
        cand = torch.cat([cand[:, :1], lo, hi], dim=1)
    active = spread > tau
    if not sparse:
        with torch.no_grad():  # the choice is not differentiable; the chosen value is
            best = match_scores(left, right, cand.to(left.dtype), box).argmax(1, keepdim=True)
        return torch.where(active, cand.gather(1, best), cand[:, :1])
    n = cand.shape[1]
    flat = cand.permute(0, 2, 3, 1).reshape(-1, n)
    act = active.flatten().nonzero().squeeze(1)
    with torch.no_grad():
        best = match_scores_at(left, right, cand.detach().to(left.dtype), box, active).argmax(1)
    out = cand[:, :1].permute(0, 2, 3, 1).reshape(-1).clone()
    out[act] = flat[act, best]
    b, _, h, w = cand.shape
    return out.view(b, h, w, 1).permute(0, 3, 1, 2)


class Propagation(nn.Module):
    """:func:`propagate` as a module (no parameters): ``(disp (B,1,h,w), left, right (B,C,H,W)) → (B,1,H,W)``."""

    def __init__(self, k: int = 5, tau: float = 4.0, box: int = 7, candidates: str = "window",
                 sparse: bool = True) -> None:
        super().__init__()
        self.sparse = bool(sparse)
        if candidates not in CANDIDATES:
            raise ValueError(f"candidates must be one of {CANDIDATES}, got {candidates!r}")
        self.candidates = candidates
        if k < 1 or k % 2 == 0:
            raise ValueError(f"propagation window k must be odd and >= 1, got {k}")
        if not tau >= 0 or box < 1:
            raise ValueError(f"propagation needs tau >= 0 and box >= 1, got tau={tau}, box={box}")
        self.k, self.tau, self.box = int(k), float(tau), int(box)

    def forward(self, disp: Tensor, left: Tensor, right: Tensor) -> Tensor:
        return propagate(disp, left, right, self.k, self.tau, self.box, self.candidates, self.sparse)

    def extra_repr(self) -> str:
        return f"k={self.k}, tau={self.tau}, box={self.box}, candidates={self.candidates!r}"
