"""Anti-aliased 2x down-sampling in plain convolutions (exportable: ONNX has no anti-aliased resize).

``half_antialiased(x)`` equals ``F.interpolate(x, size=(H/2, W/2), mode="bilinear",
align_corners=False, antialias=True)`` for even H and W: at a factor of 2 the anti-aliased bilinear
filter is the separable triangle ``[1, 3, 3, 1] / 8`` centred between input pixels, and at the image
border PyTorch renormalises it over the taps that fall inside, which dividing by the same filter
applied to ones reproduces.
"""
from __future__ import annotations

import torch
import torch.nn.functional as F
from torch import Tensor

_TAPS = (1.0, 3.0, 3.0, 1.0)


def half_antialiased(x: Tensor) -> Tensor:
    """``x (B, C, H, W)``, H and W even → ``(B, C, H/2, W/2)``: the anti-aliased bilinear half."""
    b, c, h, w = x.shape
    if h % 2 or w % 2:
        raise ValueError(f"half_antialiased needs even H and W, got {h}x{w}")
    k1 = torch.tensor(_TAPS, dtype=x.dtype, device=x.device)
    k = (k1[:, None] * k1[None, :]).view(1, 1, 4, 4)
    y = F.conv2d(x.reshape(b * c, 1, h, w), k, stride=2, padding=1)
    norm = F.conv2d(torch.ones(1, 1, h, w, dtype=x.dtype, device=x.device), k, stride=2, padding=1)
    return (y / norm).view(b, c, h // 2, w // 2)
