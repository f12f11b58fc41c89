"""Edge propagation: candidate propagation on the images at full resolution, after the network.

The network's full-resolution map blurs a depth edge over several pixels: its last matching scale is
1/3 and the refinement blends the two surfaces (docs/model-card.md: the gap to SGBM sits within ~20 px
of depth edges). This step, with no parameters, re-decides the pixels near such edges by matching
the images themselves, as a classical matcher does at full resolution (PatchMatch's propagation step):

    window_n  = d[p + dilation · o_n],  o_n in the k × k grid {-k//2 … k//2}²   (B, k², H, W) px
    active    = max_n |window_n − plane_n| > tau          plane: the window's least-squares plane
    cand      = [d(p), window_1 … window_k²]                                    (B, 1 + k², H, W) px
    score_n   = box_mean( mean_c  L̂[c] · warp(R̂, cand_n)[c] )     L̂, R̂: per-channel local z-scores
    d'(p)     = cand_argmax(score)(p)   where active,  else d(p);   repeated ``iters`` times

``L̂ = (L − μ) / (σ + eps)`` over a ``(2·radius+1)²`` window (so ``score`` is about the zero-mean
normalised cross-correlation, blind to gain and offset between the views; ``eps`` in units of the
images' [0, 1] range keeps flat regions from scoring amplified noise). Activating on the plane
residual, not the window's spread, leaves slanted surfaces (a road: ~1 px of disparity per row) alone
and fires on depth edges. Measured on devval (docs/model-card.md, session 15): every family better.
Only active pixels are scored (``sparse``; ``False``: every pixel, the same result, for ONNX traces).
The choice is not differentiable; the chosen value is.
"""
from __future__ import annotations

import torch
import torch.nn.functional as F
from torch import Tensor, nn

from .propagation import box_mean, box_neighbourhood, match_scores, scores_at_indices


def local_zscore(img: Tensor, radius: int, eps: float) -> Tensor:
    """``img (B, C, H, W)`` → the same shape: each channel minus its mean over the ``(2r+1)²`` window
    around each pixel, divided by the window's standard deviation plus ``eps`` (pixels outside the
    image not counted)."""
    k = 2 * radius + 1
    mu = box_mean(img, k)
    var = (box_mean(img * img, k) - mu * mu).clamp_min(0)
    return (img - mu) / (var.sqrt() + eps)


def dilated_window(disp: Tensor, k: int, dilation: int) -> Tensor:
    """``disp (B, 1, H, W)`` → ``(B, k², H, W)``: the values at ``p + dilation · (dy, dx)`` for the
    ``k × k`` offsets in row-major order, edges replicated."""
    b, _, h, w = disp.shape
    p = (k // 2) * dilation
    return F.unfold(F.pad(disp, [p] * 4, mode="replicate"), k, dilation=dilation).view(b, k * k, h, w)


def window_offsets(k: int, dilation: int, like: Tensor) -> tuple[Tensor, Tensor]:
    """The ``(dy, dx)`` offsets (px) of :func:`dilated_window`'s ``k²`` values, each ``(k²,)``."""
    o = (torch.arange(k, dtype=like.dtype, device=like.device) - k // 2) * dilation
    return o.repeat_interleave(k), o.repeat(k)


def plane_residual(disp: Tensor, k: int, dilation: int) -> Tensor:
    """``disp (B, 1, H, W)`` px → ``(B, 1, H, W)``: the largest absolute deviation of each pixel's
    :func:`dilated_window` from the window's least-squares plane ``c + gx · dx + gy · dy``. Computed on
    shifted views of the padded map (no ``k²``-channel copy): ``c`` is the window mean and, the offsets
    being symmetric, ``gx = Σ v · dx / Σ dx²`` (``gy`` alike)."""
    b, _, h, w = disp.shape
    p = (k // 2) * dilation
    padded = F.pad(disp, [p] * 4, mode="replicate")
    dy, dx = window_offsets(k, dilation, disp)
    views = [padded[..., p + int(oy):p + int(oy) + h, p + int(ox):p + int(ox) + w] for oy, ox in zip(dy, dx)]
    c = sum(views) / len(views)
    sxx, syy = float((dx * dx).sum()), float((dy * dy).sum())
    gx = sum(v * float(ox) for v, ox in zip(views, dx) if ox != 0) / sxx
    gy = sum(v * float(oy) for v, oy in zip(views, dy) if oy != 0) / syy
    res = None
    for v, oy, ox in zip(views, dy, dx):
        r = (v - c - gx * float(ox) - gy * float(oy)).abs()
        res = r if res is None else torch.maximum(res, r)
    return res


def _window_at(flat: Tensor, idx: Tensor, k: int, dilation: int, h: int, w: int) -> Tensor:
    """:func:`dilated_window` at the flat pixel indices ``idx (M,)`` of ``flat (B*H*W,)`` → ``(M, k²)``."""
    base = idx - idx % (h * w)
    y, x = (idx % (h * w)) // w, idx % w
    dy, dx = (o.long() for o in window_offsets(k, dilation, torch.zeros((), device=idx.device)))
    yy = (y.unsqueeze(1) + dy).clamp(0, h - 1)
    xx = (x.unsqueeze(1) + dx).clamp(0, w - 1)
    return flat[base.unsqueeze(1) + yy * w + xx]


def _sparse_step(disp: Tensor, fl: Tensor, fr: Tensor, k: int, dilation: int, tau: float, box: int) -> Tensor | None:
    """One iteration scoring the active pixels only (the same result as the dense one); ``None``: none
    is active."""
    b, _, h, w = disp.shape
    active = plane_residual(disp, k, dilation) > tau
    act = active.flatten().nonzero().squeeze(1)
    if act.numel() == 0:
        return None
    idx = box_neighbourhood(active, box).flatten().nonzero().squeeze(1)  # sorted, holds every active pixel
    flat = disp.flatten()
    cand_idx = torch.cat([flat[idx].unsqueeze(1), _window_at(flat, idx, k, dilation, h, w)], 1)
    cand_act = cand_idx[torch.searchsorted(idx, act)]
    with torch.no_grad():
        best = scores_at_indices(fl, fr, idx, cand_idx.detach(), act, cand_act.detach(), box).argmax(1)
    out = flat.clone()
    out[act] = cand_act.gather(1, best.unsqueeze(1)).squeeze(1)
    return out.view(b, 1, h, w)


def propagate_edges(disp: Tensor, left: Tensor, right: Tensor, k: int = 5, dilation: int = 3, tau: float = 1.5,
                    box: int = 7, radius: int = 3, eps: float = 0.005, iters: int = 2,
                    sparse: bool = True) -> Tensor:
    """``disp (B, 1, H, W)`` px, ``left/right (B, C, H, W)`` images in [0, 1] →
    ``(B, 1, H, W)`` px (see the module doc)."""
    dtype = torch.promote_types(disp.dtype, torch.float32)
    disp = disp.to(dtype)
    fl, fr = local_zscore(left.to(dtype), radius, eps), local_zscore(right.to(dtype), radius, eps)
    for _ in range(iters):
        if sparse:
            nxt = _sparse_step(disp, fl, fr, k, dilation, tau, box)
            if nxt is None:
                break  # nothing moves now, nor in a later iteration
            disp = nxt
            continue
        active = plane_residual(disp, k, dilation) > tau
        cand = torch.cat([disp, dilated_window(disp, k, dilation)], 1)
        with torch.no_grad():
            best = match_scores(fl, fr, cand.detach(), box).argmax(1, keepdim=True)
        disp = torch.where(active, cand.gather(1, best), disp)
    return disp


class EdgePropagation(nn.Module):
    """:func:`propagate_edges` as a module (no parameters): ``(disp (B,1,H,W) px, left, right (B,3,H,W))
    → (B,1,H,W) px``. :class:`~frsnet.models.frsnet.FRSNet` applies it to its final map in eval mode."""

    def __init__(self, k: int = 5, dilation: int = 3, tau: float = 1.5, box: int = 7, radius: int = 3,
                 eps: float = 0.005, iters: int = 2, sparse: bool = True) -> None:
        super().__init__()
        if k < 3 or k % 2 == 0 or dilation < 1:
            raise ValueError(f"edge propagation needs an odd window k >= 3 and dilation >= 1, got k={k}, "
                             f"dilation={dilation}")
        if not tau >= 0 or box < 1 or radius < 1 or not eps > 0 or iters < 1:
            raise ValueError(f"edge propagation needs tau >= 0, box >= 1, radius >= 1, eps > 0 and iters >= 1, "
                             f"got tau={tau}, box={box}, radius={radius}, eps={eps}, iters={iters}")
        self.k, self.dilation, self.tau, self.box = int(k), int(dilation), float(tau), int(box)
        self.radius, self.eps, self.iters, self.sparse = int(radius), float(eps), int(iters), bool(sparse)

    def forward(self, disp: Tensor, left: Tensor, right: Tensor) -> Tensor:
        return propagate_edges(disp, left, right, self.k, self.dilation, self.tau, self.box, self.radius,
                               self.eps, self.iters, self.sparse)

    def extra_repr(self) -> str:
        return (f"k={self.k}, dilation={self.dilation}, tau={self.tau}, box={self.box}, radius={self.radius}, "
                f"eps={self.eps}, iters={self.iters}")

