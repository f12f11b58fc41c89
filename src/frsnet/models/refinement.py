"""Hourglass refinement fed with the photometric error (AANet+ style; paper §3.4).

One stage takes a low-resolution disparity and the two images at the target resolution, up-samples the
disparity (values scaled by the resolution ratio), warps the right image with it, and predicts a
residual from [photometric error, left image] and the disparity: ``relu(disp + residual)``.
FRSNet runs two stages: 1/3 → 1/2, then 1/2 → full resolution.
"""
from __future__ import annotations

import torch
import torch.nn.functional as F
from torch import Tensor, nn

from frsnet.ops.layout import cat_channels
from frsnet.ops.resample import half_antialiased
from frsnet.ops.strips import map_row_strips, use_strips
from frsnet.ops.warp import warp

from .blocks import Hourglass, conv_bn_act


def upsample_disparity(disp: Tensor, size: tuple[int, int]) -> Tensor:
    """Bilinear resize of ``disp (B, 1, h, w)`` to ``size``; values scaled by ``size[1] / w``."""
    if tuple(disp.shape[-2:]) == tuple(size):
        return disp
    factor = size[1] / disp.shape[-1]
    return F.interpolate(disp, size=size, mode="bilinear", align_corners=False) * factor


class RefinementStage(nn.Module):
    """``(disp_low (B,1,h,w), left (B,3,H,W), right (B,3,H,W)) -> (B,1,H,W)`` px at ``H×W``.

    H and W must be divisible by 16 (the hourglass has four stride-2 levels).
    """

    def __init__(self, channels=(32, 48, 64, 96, 128), deformable: bool = True, deformable_start: bool = False) -> None:
        super().__init__()
        c0 = channels[0]
        self.conv_img = conv_bn_act(6, 16, 3)
        self.conv_disp = conv_bn_act(1, 16, 3)
        # A deformable first conv (AANet+) runs at full resolution, where sampling costs more than the
        # whole hourglass on a CPU; it is optional and off by default (see docs/foundation.md).
        self.conv_start = conv_bn_act(32, c0, 3, deformable=deformable_start, groups=2 if deformable_start else 1)
        self.hourglass = Hourglass(channels, deformable=deformable)
        self.final = nn.Conv2d(c0, 1, 3, 1, 1)

    def forward(self, disp_low: Tensor, left: Tensor, right: Tensor) -> Tensor:
        disp = upsample_disparity(disp_low.float(), tuple(left.shape[-2:]))
        if use_strips(self):  # eval: the same result in row strips, a fraction of the memory
            return self.hourglass.forward_finest(
                map_row_strips(self._start, [(disp, 1), (left, 1), (right, 1)], 1, halo=2),
                tail=self._finish, extra=[(disp, 1)], tail_halo=1)
        return self._finish(self.hourglass(self._start(disp, left, right))[0], disp)

    def _start(self, disp: Tensor, left: Tensor, right: Tensor) -> Tensor:
        """Photometric error and disparity features → ``(B, c0, H, W)``; local in rows (±2 px: the warp
        moves along rows only)."""
        warped, valid = warp(right.float(), disp)
        error = (warped - left.float()) * valid
        x = cat_channels([self.conv_img(torch.cat([error, left.float()], dim=1)), self.conv_disp(disp)])
        return self.conv_start(x)

    def _finish(self, features: Tensor, disp: Tensor) -> Tensor:
        """Hourglass output ``(B, c0, H, W)`` → refined disparity ``relu(disp + residual)`` (B, 1, H, W) px."""
        return F.relu(disp + self.final(features).float())


class HourglassRefinement(nn.Module):
    """Two refinement stages, 1/3 → 1/2 → full resolution.

    Forward: ``disp (B, 1, H/3, W/3)`` px at 1/3, ``left, right (B, 3, H, W)`` normalised images
    (H, W divisible by 32) → ``[(B, 1, H/2, W/2), (B, 1, H, W)]`` px at each resolution.
    """

    factors = (2, 1)

    def __init__(self, channels=(32, 48, 64, 96, 128), deformable: bool = True, deformable_start: bool = False) -> None:
        super().__init__()
        self.stages = nn.ModuleList(
            [RefinementStage(channels, deformable, deformable_start) for _ in self.factors]
        )

    def forward(self, disp: Tensor, left: Tensor, right: Tensor) -> list[Tensor]:
        outs = []
        for factor, stage in zip(self.factors, self.stages):
            if factor == 1:
                l, r = left, right
            elif factor == 2:  # anti-aliased: keeps the photometric error meaningful at 1/2
                l, r = half_antialiased(left), half_antialiased(right)  # = F.interpolate(antialias=True), exportable
            else:
                size = (left.shape[-2] // factor, left.shape[-1] // factor)
                l = F.interpolate(left, size=size, mode="bilinear", align_corners=False, antialias=True)
                r = F.interpolate(right, size=size, mode="bilinear", align_corners=False, antialias=True)
            disp = stage(disp, l, r)
            outs.append(disp)
        return outs
