"""Backward warping of the right view by a disparity map."""
from __future__ import annotations

import torch
import torch.nn.functional as F
from torch import Tensor

from frsnet.ops.layout import channels_last_grad, like


def warp(right: Tensor, disp: Tensor) -> tuple[Tensor, Tensor]:
    """Sample ``right`` at ``x − disp(x)`` (bilinear), i.e. warp it into the left view.

    Args:
        right: ``(B, C, H, W)`` right image or features.
        disp: ``(B, 1, H, W)`` disparity in pixels of this resolution.

    Returns:
        ``(warped, valid)``: ``warped`` is ``(B, C, H, W)`` with zeros where the sample
        falls outside the image; ``valid`` is ``(B, 1, H, W)`` float, 1 where the sample
        position lies inside ``[0, W−1]``.

    Uses ``align_corners=True`` with the grid normalised as ``2x/(W−1) − 1`` so that
    integer disparities sample exact pixels (DESIGN.md: no half-pixel shift).
    """
    if right.dim() != 4 or disp.dim() != 4 or disp.shape[1] != 1:
        raise ValueError(f"warp expects right (B, C, H, W) and disp (B, 1, H, W), got "
                         f"{tuple(right.shape)} and {tuple(disp.shape)}")
    if right.shape[0] != disp.shape[0] or right.shape[-2:] != disp.shape[-2:]:
        raise ValueError(f"right {tuple(right.shape)} and disp {tuple(disp.shape)} differ in batch or size")
    b, _, h, w = right.shape
    # Positions and sampling in float32 (float64 for float64): in bf16 the column index itself is not
    # exact past 256 (steps of 2, of 4 past 512), which moved every sample of a wide bf16 feature map
    # by up to 2 px under autocast. The result comes back in ``right``'s dtype.
    pos = torch.float64 if right.dtype == torch.float64 else torch.float32
    # channels_last features (training, bf16 inference) keep their layout through the warp, both ways:
    # grid_sample itself reads NHWC but returns, and hands back gradients, in NCHW (frsnet/ops/layout.py).
    src, disp = channels_last_grad(right).to(pos), disp.to(pos)
    xs = torch.arange(w, device=right.device, dtype=pos).view(1, 1, w).expand(b, h, w)
    ys = torch.arange(h, device=right.device, dtype=pos).view(1, h, 1).expand(b, h, w)
    x_src = xs - disp[:, 0]
    # max(W−1, 1): a one-pixel-wide image has a single valid column at 0.
    gx = 2.0 * x_src / max(w - 1, 1) - 1.0
    gy = 2.0 * ys / max(h - 1, 1) - 1.0
    grid = torch.stack([gx, gy], dim=-1)
    warped = F.grid_sample(src, grid, mode="bilinear", padding_mode="zeros", align_corners=True)
    valid = ((x_src >= 0) & (x_src <= w - 1)).to(pos).unsqueeze(1)
    return like((warped * valid).to(right.dtype), right), valid.to(right.dtype)
