"""GANet-deep (Zhang et al., CVPR 2019) rebuilt from our parts, as the paper's baseline (Table 3).

It is an FRSNet with a single scale (1/3) whose head is GANet-deep's cost aggregation: a plain
``0 … D−1`` concatenation volume covering the full range (D = 64 at 1/3 = 192 px), two 3D hourglass
passes with seven SGA blocks (three at 1/3 on 32 channels, four at 1/6 on 48 channels), a 3D conv to
one channel, then GANet's regression: LGA on the cost, softmin, LGA on the probabilities,
L1-renormalisation, expectation. Differences to the original, on purpose: the regression and LGA run
at 1/3 on the 64 hypotheses (GANet up-samples the volume trilinearly to full resolution and 193
hypotheses first), the guidance subnet works at 1/3 from the left image and features, and the
disparity is up-sampled (bilinear ×3) or refined by FRSNet's refinement after the head.
"""
from __future__ import annotations

import torch
import torch.nn.functional as F
from torch import Tensor, nn

from frsnet.ops.conv3d import Conv3dAs2d, ConvTranspose3dAs2d
from frsnet.ops.cost_volume import concat_volume, hypotheses
from frsnet.ops.lga import lga

from .guidance import Guidance
from .heads.ga import SGABlock, conv3d_bn


class Conv2x3d(nn.Module):
    """GANet's 3D hourglass step: resample ×2 (4×4×4 deconv up, or 3×3×3 stride-2 down), concat
    the skip, 3×3×3 fusion conv. ``x (B, cin, …)``, ``skip (B, cout, D', h', w')`` → like ``skip``."""

    def __init__(self, cin: int, cout: int, deconv: bool = False, act: bool = True) -> None:
        super().__init__()
        if deconv:
            self.resample = nn.Sequential(ConvTranspose3dAs2d(cin, cout, 4, 2, 1, bias=False), nn.BatchNorm3d(cout),
                                          nn.ReLU(inplace=True))
        else:
            self.resample = conv3d_bn(cin, cout, 3, 2)
        self.fuse = conv3d_bn(2 * cout, cout, 3, 1, act=act)

    def forward(self, x: Tensor, skip: Tensor) -> Tensor:  # noqa: D102
        x = self.resample(x)
        if x.shape[-3:] != skip.shape[-3:]:  # odd D or sizes: crop/pad to the skip
            x = F.interpolate(x, size=skip.shape[-3:], mode="trilinear", align_corners=False)
        return self.fuse(torch.cat([x, skip], dim=1))


def guided_regression(cost: Tensor, lg1: Tensor, lg2: Tensor, symmetric: bool) -> Tensor:
    """GANet-deep's ``DispAgg``: LGA(cost) → softmin over D → LGA(prob) → L1-renormalise → expectation.

    ``cost (B, D, h, w)``, ``lg1, lg2 (B, 75, h, w)`` → disparity ``(B, 1, h, w)`` float32, pixels.
    """
    prob = torch.softmax(-lga(cost, lg1).float(), dim=1)
    prob = lga(prob, lg2.float())
    prob = prob / prob.abs().sum(dim=1, keepdim=True).clamp_min(1e-8)
    d = hypotheses(cost.shape[1], symmetric, device=cost.device).view(1, -1, 1, 1)
    return (prob * d).sum(dim=1, keepdim=True)


class GANetDeepHead(nn.Module):
    """GANet-deep's cost aggregation and regression as a single-level head.

    Args:
        in_channels: feature channels ``C`` (32 at 1/3 in GANet); the volume has ``2C``.
        num_disp: hypotheses at the head's scale (64 at 1/3 = 192 px). Must be divisible by 8
            (three stride-2 levels).
        channels: widths of the 3D hourglass levels (GANet: 32, 48, 64, 96).

    ``forward(left, right, image)`` → ``[(B, 1, h, w)]`` disparity (absolute: the only scale).
    """

    level_factors = (1,)

    def __init__(self, in_channels: int = 32, num_disp: int = 64, symmetric: bool = False,
                 channels: tuple[int, int, int, int] = (32, 48, 64, 96), guidance_hidden: tuple[int, int] = (32, 48)) -> None:
        super().__init__()
        if num_disp % 8:
            raise ValueError(f"GANetDeepHead needs num_disp divisible by 8, got {num_disp}")
        self.num_disp = num_disp
        self.symmetric = symmetric
        c0, c1, c2, c3 = channels
        self.conv_start = conv3d_bn(2 * in_channels, c0, act=False)
        self.conv1a, self.conv2a, self.conv3a = conv3d_bn(c0, c1, 3, 2), conv3d_bn(c1, c2, 3, 2), conv3d_bn(c2, c3, 3, 2)
        self.deconv3a, self.deconv2a = Conv2x3d(c3, c2, deconv=True), Conv2x3d(c2, c1, deconv=True)
        self.deconv1a = Conv2x3d(c1, c0, deconv=True, act=False)
        self.conv1b, self.conv2b, self.conv3b = Conv2x3d(c0, c1), Conv2x3d(c1, c2), Conv2x3d(c2, c3)
        self.deconv3b, self.deconv2b = Conv2x3d(c3, c2, deconv=True), Conv2x3d(c2, c1, deconv=True)
        self.deconv1b = Conv2x3d(c1, c0, deconv=True, act=False)
        # Order of use: sga1 (c0), sga11 (c1 @1/2), sga12 (c1 @1/2), sga2 (c0), sga13 (c1), sga14 (c1), sga3 (c0)
        self._sga_spec = [(c0, 0), (c1, 1), (c1, 1), (c0, 0), (c1, 1), (c1, 1), (c0, 0)]
        self.sga = nn.ModuleList(SGABlock(c) for c, _ in self._sga_spec)
        self.to_cost = Conv3dAs2d(c0, 1, 3, 1, 1, bias=False)
        self.guidance = Guidance(in_channels, self._sga_spec, num_lga=2, hidden=guidance_hidden)

    def forward(self, left: Tensor, right: Tensor, image: Tensor | None = None) -> list[Tensor]:  # noqa: D102
        if image is None:
            raise ValueError("GANetDeepHead needs the left image for its guidance subnet (image=None given)")
        g = self.guidance(image, left)
        sg = g["sga"]
        s = self.sga
        x = self.conv_start(concat_volume(left, right, self.num_disp, self.symmetric))
        x = s[0](x, sg[0])
        rem0 = x
        x = s[1](self.conv1a(x), sg[1])
        rem1 = x
        x = self.conv2a(x)
        rem2 = x
        x = self.conv3a(x)
        rem3 = x
        x = self.deconv3a(x, rem2)
        rem2 = x
        x = s[2](self.deconv2a(x, rem1), sg[2])
        rem1 = x
        x = s[3](self.deconv1a(x, rem0), sg[3])
        rem0 = x
        x = s[4](self.conv1b(x, rem1), sg[4])
        rem1 = x
        x = self.conv2b(x, rem2)
        rem2 = x
        x = self.conv3b(x, rem3)
        x = self.deconv3b(x, rem2)
        x = s[5](self.deconv2b(x, rem1), sg[5])
        x = s[6](self.deconv1b(x, rem0), sg[6])
        cost = self.to_cost(x).squeeze(1)
        return [guided_regression(cost, g["lga"][0], g["lga"][1], self.symmetric)]
