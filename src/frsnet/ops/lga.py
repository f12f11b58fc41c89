"""Local guided aggregation (LGA, GANet; paper §3.5).

``out(p, d) = Σ_{δd ∈ {−1,0,1}, r, c ∈ [−2, 2]} w_p(δd, r, c) · in(p + (r, c), d + δd)``

75 weights per pixel, shared over disparities (and channels), L1-normalised (``w / Σ|w|``);
samples outside the volume (spatially or in ``d``) are zero. The paper's improvement applies
the same weights several times (:func:`lga` ``iterations``, 3 in FRSNet-GA).

Layouts:
    volume: ``(B, C, D, H, W)``, or ``(B, D, H, W)`` for a single-channel cost volume.
    weights: ``(B, 75, H, W)``, index ``(δd + 1)·25 + (r + 2)·5 + (c + 2)`` (row-major over
        ``(δd, r, c)``; ``r`` is the row offset, ``c`` the column offset).

Implementation: an unfold over the 25 spatial offsets done as 25 strided views of the padded
volume (no 25× copy); each view is multiplied by the three ``δd`` weights at once into three
accumulators that are finally summed with their ``d`` shifts. Autograd-friendly and memory-lean
(the saved tensors are views of one padded copy).
"""
from __future__ import annotations

import torch.nn.functional as F
from torch import Tensor, nn

from .sga import _step_threads

_EPS = 1e-8


def normalize_lga_weights(weights: Tensor) -> Tensor:
    """L1-normalise ``(B, 75, H, W)`` weights over dim 1: ``w / Σ|w|``."""
    return weights / weights.abs().sum(dim=1, keepdim=True).clamp_min(_EPS)


def _lga_once(vol: Tensor, w: Tensor) -> Tensor:
    """vol (B, C, D, H, W), w (3, B, 1, 1, 25, H, W) normalised → (B, C, D, H, W)."""
    b, c, d, h, wd = vol.shape
    xp = F.pad(vol, (2, 2, 2, 2, 1, 1))  # zeros: W ±2, H ±2, D ±1
    acc = None
    for k in range(25):
        r, cc = divmod(k, 5)
        view = xp[:, :, :, r : r + h, cc : cc + wd].unsqueeze(0)  # (1, B, C, D+2, H, W)
        term = w[:, :, :, :, k] * view                            # (3, B, C, D+2, H, W)
        acc = term if acc is None else acc.add_(term)
    # acc[j] holds Σ_{r,c} w(δd = j − 1) · in(·, e) at padded index e = d + δd + 1.
    return acc[0, :, :, 0:d] + acc[1, :, :, 1 : d + 1] + acc[2, :, :, 2 : d + 2]


def lga(volume: Tensor, weights: Tensor, iterations: int = 1, normalize: bool = True) -> Tensor:
    """Local guided aggregation, applied ``iterations`` times with the same weights.

    Args:
        volume: ``(B, C, D, H, W)`` or ``(B, D, H, W)``.
        weights: ``(B, 75, H, W)`` raw guidance weights (layout in the module docstring).
        iterations: how many times to apply the filter (≥ 1).
        normalize: L1-normalise the weights first.

    Returns:
        A tensor of ``volume``'s shape and dtype.
    """
    squeeze = volume.dim() == 4
    vol = volume.unsqueeze(1) if squeeze else volume
    if vol.dim() != 5:
        raise ValueError(f"LGA volume must be (B, C, D, H, W) or (B, D, H, W), got {tuple(volume.shape)}")
    b, _, _, h, w = vol.shape
    if tuple(weights.shape) != (b, 75, h, w):
        raise ValueError(
            f"LGA weights must be (B, 75, H, W) = {(b, 75, h, w)} for a volume {tuple(volume.shape)}, "
            f"got {tuple(weights.shape)}"
        )
    if iterations < 1:
        raise ValueError(f"LGA iterations must be >= 1, got {iterations}")
    weights = weights.to(vol.dtype)
    if normalize:
        weights = normalize_lga_weights(weights)
    # (B, 75, H, W) → (3 δd, B, 1, 1, 25, H, W): broadcast over channels and disparities.
    wk = weights.view(b, 3, 25, h, w).transpose(0, 1).unsqueeze(2).unsqueeze(2)
    # 25 small kernels per application: below ~1M elements threads cost more than they save (see sga.py).
    with _step_threads(vol.numel() // 4):
        for _ in range(iterations):
            vol = _lga_once(vol, wk)
    return vol.squeeze(1) if squeeze else vol


class LGA(nn.Module):
    """Module form of :func:`lga`: ``forward(volume, weights (B, 75, H, W))``."""

    def __init__(self, iterations: int = 1, normalize: bool = True) -> None:
        super().__init__()
        if iterations < 1:
            raise ValueError(f"LGA iterations must be >= 1, got {iterations}")
        self.iterations = iterations
        self.normalize = normalize

    def forward(self, volume: Tensor, weights: Tensor) -> Tensor:  # noqa: D102
        return lga(volume, weights, self.iterations, self.normalize)

    def extra_repr(self) -> str:  # noqa: D102
        return f"iterations={self.iterations}, normalize={self.normalize}"
