"""Soft-argmin disparity regression (Kendall et al., paper Eq. 1)."""
from __future__ import annotations

import torch
from torch import Tensor

from .cost_volume import hypotheses


def soft_argmin(volume: Tensor, symmetric: bool = True, similarity: bool = True) -> Tensor:
    """Expected disparity over exactly the volume's hypotheses.

    Args:
        volume: ``(B, D, H, W)`` aggregated volume.
        symmetric: hypotheses ``−D/2 … D/2−1`` if True, else ``0 … D−1`` (must match the volume).
        similarity: the volume holds similarities (correlation; softmax of ``+vol``).
            If False it holds costs (softmax of ``−vol``, paper Eq. 1).

    Returns:
        ``(B, 1, H, W)`` disparity, in pixels at the volume's scale: float32 (float64 for a float64
        volume) whatever the volume's dtype — a bf16 disparity is only 8 bits of mantissa (0.25 px steps
        at 32–64 px).
    """
    if volume.dim() != 4:
        raise ValueError(f"soft_argmin expects a (B, D, H, W) volume, got {tuple(volume.shape)}")
    logits = volume if similarity else -volume
    out = torch.float64 if volume.dtype == torch.float64 else torch.float32
    prob = torch.softmax(logits.to(out), dim=1)
    d = hypotheses(volume.shape[1], symmetric, device=volume.device, dtype=out).view(1, -1, 1, 1)
    return (prob * d).sum(dim=1, keepdim=True)
