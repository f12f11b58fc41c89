"""Guided ×2 up-sampling of a disparity map between two iCFR scales: a learnt convex combination.

The iCFR loop up-samples each scale's disparity bilinearly before the next head adds its residual.
Across a depth edge that blends the two surfaces into values that belong to neither, and the next head
can only move a pixel by its reach (±D_cv/2 cells): on devval Middlebury most of the gap to SGBM sits
3–8 px from depth edges, where the 1/6 → 1/3 blend lands (docs/model-card.md, "Where the gap to SGBM
is"). Here each fine pixel takes a convex combination of the 3×3 coarse cells around its parent
(RAFT's convex up-sampling, at factor 2), with weights predicted from the fine left features::

    cand_k   = 2 · d[parent + o_k]                 k = 0..8, o_k in {-1, 0, 1}²   (B, 9, H, W) px
    logits_k = prior_k(parity) + delta_k            prior = log of the bilinear weight (floor 1e-4)
    d_up     = Σ_k softmax(logits)_k · cand_k       (B, 1, H, W) px of the fine scale

``delta`` comes from a two-layer conv net over ``[fine features, cand - bilinear, cosine similarity of
the fine feature with each candidate cell's pooled feature]``; its last layer starts at zero, so a new
module reproduces bilinear up-sampling (to ``1e-4`` of the local disparity spread) and can be added to
trained weights and learnt from there (``FRSNet.warm_start_missing``).
"""
from __future__ import annotations

import math

import torch
import torch.nn.functional as F
from torch import Tensor, nn

OFFSETS = tuple((dy, dx) for dy in (-1, 0, 1) for dx in (-1, 0, 1))
"""The 3×3 coarse neighbours of a fine pixel's parent cell, row-major: index ``k = 3·(dy+1) + (dx+1)``."""

PRIOR_FLOOR = 1e-4
"""Weight given at initialisation to the five neighbours bilinear interpolation does not use."""


def bilinear_prior() -> Tensor:
    """``(9, 2, 2)`` log-weights: entry ``[k, py, px]`` is the log of bilinear ×2 interpolation's weight
    (``align_corners=False``) on neighbour ``OFFSETS[k]`` for a fine pixel of row/column parity
    ``(py, px)``, floored at :data:`PRIOR_FLOOR`.

    A fine pixel ``2i + p`` sits at coarse coordinate ``i - 0.25 + 0.5 p``: weight 0.75 on its parent,
    0.25 on the neighbour towards it (``-1`` for even, ``+1`` for odd), 0 on the other.
    """
    w1d = {0: {-1: 0.25, 0: 0.75, 1: 0.0}, 1: {-1: 0.0, 0: 0.75, 1: 0.25}}
    prior = torch.empty(9, 2, 2)
    for k, (dy, dx) in enumerate(OFFSETS):
        for py in (0, 1):
            for px in (0, 1):
                prior[k, py, px] = math.log(max(w1d[py][dy] * w1d[px][dx], PRIOR_FLOOR))
    return prior


def neighbours(x: Tensor) -> list[Tensor]:
    """``x (B, C, h, w)`` → nine ``(B, C, h, w)`` maps, ``x`` shifted by each of :data:`OFFSETS`
    (entry ``k`` at ``(i, j)`` holds ``x[i + dy, j + dx]``), edges replicated."""
    h, w = x.shape[-2:]
    p = F.pad(x, (1, 1, 1, 1), mode="replicate")
    return [p[..., 1 + dy: 1 + dy + h, 1 + dx: 1 + dx + w] for dy, dx in OFFSETS]


def nearest2(x: Tensor) -> Tensor:
    """``(B, C, h, w)`` → ``(B, C, 2h, 2w)``: every cell repeated 2×2 (each fine pixel gets its parent's value)."""
    return x.repeat_interleave(2, dim=-2).repeat_interleave(2, dim=-1)


def parent_similarity(guide: Tensor) -> Tensor:
    """``guide (B, C, H, W)`` (H, W even) → ``(B, 9, H, W)``: cosine similarity of each fine pixel's
    feature with the 2×2-pooled feature of each of the 3×3 coarse cells around its parent (``OFFSETS``)."""
    b, c, hh, ww = guide.shape
    h, w = hh // 2, ww // 2
    g = F.normalize(guide, dim=1).view(b, c, h, 2, w, 2)
    coarse = neighbours(F.normalize(F.avg_pool2d(guide, 2), dim=1))  # nine (B, C, h, w)
    # broadcast each coarse cell over its 2x2 children: no up-sampled copies of the C-channel maps
    return torch.stack([(g * n[:, :, :, None, :, None]).sum(1) for n in coarse], dim=1).reshape(b, 9, hh, ww)


class GuidedUpsample(nn.Module):
    """``(disp (B, 1, h, w) px of the coarse scale, guide (B, C, 2h, 2w) fine left features)`` →
    ``(B, 1, 2h, 2w)`` px of the fine scale.

    Args:
        channels: ``C``, the guide's channels (the extractor's at the fine scale).
        hidden: width of the weight net.
        disp_scale: px of the fine scale per unit of the relative-candidate input (inputs clamped to ±8).
    """

    def __init__(self, channels: int, hidden: int = 32, disp_scale: float = 4.0) -> None:
        super().__init__()
        self.disp_scale = float(disp_scale)
        self.conv1 = nn.Conv2d(channels + 18, hidden, 3, 1, 1)
        self.conv2 = nn.Conv2d(hidden, 9, 3, 1, 1)
        nn.init.zeros_(self.conv2.weight)  # starts as bilinear up-sampling
        nn.init.zeros_(self.conv2.bias)
        self.register_buffer("prior", bilinear_prior(), persistent=False)

    def weights(self, disp: Tensor, guide: Tensor) -> tuple[Tensor, Tensor]:
        """``(softmax weights (B, 9, H, W), candidates (B, 9, H, W) px of the fine scale)``."""
        b, _, h, w = disp.shape
        if guide.shape[-2:] != (2 * h, 2 * w):
            raise ValueError(f"guide must be twice the disparity's size: disparity {tuple(disp.shape)}, "
                             f"guide {tuple(guide.shape)}")
        cand = nearest2(torch.cat(neighbours(disp), dim=1)) * 2.0  # (B, 9, H, W) px of the fine scale
        prior = self.prior.to(cand.dtype).repeat(1, h, w).unsqueeze(0)  # (1, 9, H, W)
        bil = (torch.softmax(prior, dim=1) * cand).sum(1, keepdim=True)  # = delta 0
        rel = ((cand - bil) / self.disp_scale).clamp(-8.0, 8.0)
        sims = parent_similarity(guide.to(cand.dtype))
        x = torch.cat([guide.to(self.conv1.weight.dtype), rel.to(self.conv1.weight.dtype),
                       sims.to(self.conv1.weight.dtype)], dim=1)
        delta = self.conv2(F.relu(self.conv1(x))).to(cand.dtype)
        return torch.softmax(prior + delta, dim=1), cand

    def forward(self, disp: Tensor, guide: Tensor) -> Tensor:
        wts, cand = self.weights(disp.to(torch.promote_types(disp.dtype, torch.float32)), guide)
        return (wts * cand).sum(1, keepdim=True)
