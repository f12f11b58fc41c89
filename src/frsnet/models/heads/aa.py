"""AAHead: AANet's adaptive aggregation as an iCFR prediction head (paper §3.6).

Per iCFR scale ``s`` the head builds a nested 3-level feature pyramid (``s, 2s, 4s``) from the left
and warped right features, a symmetric correlation volume at each level (``D = num_disp, num_disp/2,
num_disp/4`` hypotheses, all covering the same ±num_disp/2 px at scale ``s``), aggregates them with
intra-scale (ISA) and cross-scale (CSA) adaptive aggregation, and regresses a residual at each level.
"""
from __future__ import annotations

import math

import torch
import torch.nn.functional as F
from torch import Tensor, nn

from frsnet.ops.cost_volume import correlation_volume, hypotheses
from frsnet.ops.deform_conv import ModulatedDeformConv2d
from frsnet.ops.regression import soft_argmin

from ..blocks import conv_bn_act


class Bottleneck(nn.Module):
    """ISA block: 1×1 → 3×3 (optionally modulated-deformable, dilated) → 1×1, BN, residual, ReLU.

    ``(B, D, h, w) -> (B, D, h, w)``; the channels are the cost volume's hypotheses. ``zero_init``: the
    last BatchNorm's scale starts at 0, so the block starts as ``ReLU(x)`` (the residual branch learns
    from there; timm's ``zero_init_last``).
    """

    def __init__(self, channels: int, deformable: bool = False, dilation: int = 2, groups: int = 2,
                 zero_init: bool = False) -> None:
        super().__init__()
        self.conv1 = nn.Sequential(nn.Conv2d(channels, channels, 1, bias=False), nn.BatchNorm2d(channels), nn.ReLU(inplace=True))
        if deformable:
            g = math.gcd(groups, channels)
            conv2 = ModulatedDeformConv2d(channels, channels, 3, 1, dilation, dilation, groups=g)
        else:
            conv2 = nn.Conv2d(channels, channels, 3, 1, 1, bias=False)
        self.conv2 = nn.Sequential(conv2, nn.BatchNorm2d(channels), nn.ReLU(inplace=True))
        self.conv3 = nn.Sequential(nn.Conv2d(channels, channels, 1, bias=False), nn.BatchNorm2d(channels))
        if zero_init:
            nn.init.zeros_(self.conv3[1].weight)
        self.act = nn.ReLU(inplace=True)

    def forward(self, x: Tensor) -> Tensor:
        return self.act(x + self.conv3(self.conv2(self.conv1(x))))


class AdaptiveAggregation(nn.Module):
    """One ISA + CSA module over ``L`` levels (finest first), channels ``dims[l]`` each.

    CSA: output level ``i`` = LeakyReLU(Σ_j f_ij(x_j)) with ``f_ii`` identity, ``f_ij`` for a coarser
    ``j`` a 1×1 conv + BN then bilinear up-sampling, and for a finer ``j`` a chain of ``i − j``
    stride-2 3×3 convs. ``zero_init``: every ISA block and every cross-level term starts with its last
    BatchNorm's scale at 0, so the module starts as level-wise ``LeakyReLU(ReLU(x_i))``: the volumes reach
    the regression (and its gradients the features) through the identity paths first.
    """

    def __init__(self, dims: tuple[int, ...], deformable: bool = False, blocks: int = 1,
                 zero_init: bool = False) -> None:
        super().__init__()
        self.isa = nn.ModuleList(
            nn.Sequential(*[Bottleneck(d, deformable=deformable, zero_init=zero_init) for _ in range(blocks)])
            for d in dims
        )
        self.csa = nn.ModuleList()
        for i, di in enumerate(dims):
            row = nn.ModuleList()
            for j, dj in enumerate(dims):
                if i == j:
                    row.append(nn.Identity())
                elif j > i:  # coarser -> finer
                    row.append(nn.Sequential(nn.Conv2d(dj, di, 1, bias=False), nn.BatchNorm2d(di)))
                else:  # finer -> coarser: (i - j) stride-2 convs
                    steps: list[nn.Module] = [conv_bn_act(dj, dj, 3, 2) for _ in range(i - j - 1)]
                    steps += [nn.Conv2d(dj, di, 3, 2, 1, bias=False), nn.BatchNorm2d(di)]
                    row.append(nn.Sequential(*steps))
                if zero_init and i != j:
                    nn.init.zeros_(row[-1][-1].weight)  # the term's last BatchNorm
            self.csa.append(row)
        self.act = nn.LeakyReLU(0.2, inplace=True)

    def forward(self, xs: list[Tensor]) -> list[Tensor]:
        xs = [isa(x) for isa, x in zip(self.isa, xs)]
        out = []
        for i, row in enumerate(self.csa):
            acc = xs[i]
            for j, f in enumerate(row):
                if j == i:
                    continue
                y = f(xs[j])
                if j > i:
                    y = F.interpolate(y, size=xs[i].shape[-2:], mode="bilinear", align_corners=False)
                acc = acc + y
            out.append(self.act(acc))
        return out


class AAHead(nn.Module):
    """Adaptive-aggregation prediction head.

    Args:
        in_channels: channels of the extractor features at this scale.
        num_disp: ``D_cv`` at the head's own scale (finest level); level ``l`` uses ``num_disp / 2**l``.
        num_levels: nested pyramid levels (AANet: 3).
        pyramid_channels: feature channels per level (1×1 reduce, then 3×3 stride-2 convs).
        num_modules: adaptive aggregation modules; the last ``num_deformable`` use deformable ISA.
        symmetric: symmetric hypotheses ``−D/2 … D/2−1`` (paper §3.2.1) or ``0 … D−1``.
        zero_init_residual: start every aggregation module as (nearly) the identity
            (:class:`AdaptiveAggregation`); changes only a fresh model's initial weights.

    Forward: ``left, right (B, in_channels, h, w)`` (right already warped) → residuals
    ``[(B, 1, h/4, w/4), (B, 1, h/2, w/2), (B, 1, h, w)]`` in pixels of each level; with
    ``return_scores=True`` also the logits they were regressed from, ``[(B, D/4, h/4, w/4), (B, D/2, h/2,
    w/2), (B, D, h, w)]`` (softmax over the hypotheses ``hypotheses(D_l, symmetric)``).
    """

    returns_scores = True

    def __init__(
        self,
        in_channels: int,
        num_disp: int = 8,
        num_levels: int = 3,
        pyramid_channels: tuple[int, ...] = (32, 64, 128),
        num_modules: int = 6,
        num_deformable: int = 3,
        symmetric: bool = True,
        zero_init_residual: bool = False,
    ) -> None:
        super().__init__()
        if num_disp % (2 ** (num_levels - 1)):
            raise ValueError(f"num_disp={num_disp} must be divisible by 2**(num_levels-1)={2 ** (num_levels - 1)}")
        if len(pyramid_channels) != num_levels:
            raise ValueError(f"pyramid_channels needs {num_levels} entries, got {pyramid_channels}")
        self.num_disp = num_disp
        self.symmetric = symmetric
        self.level_factors = tuple(2 ** l for l in reversed(range(num_levels)))  # coarsest first
        self.dims = tuple(num_disp // 2 ** l for l in range(num_levels))  # finest first
        pc = pyramid_channels
        self.pyramid = nn.ModuleList([conv_bn_act(in_channels, pc[0], 1)])
        for l in range(1, num_levels):
            self.pyramid.append(conv_bn_act(pc[l - 1], pc[l], 3, 2))
        self.aggregation = nn.ModuleList(
            AdaptiveAggregation(self.dims, deformable=m >= num_modules - num_deformable, zero_init=zero_init_residual)
            for m in range(num_modules)
        )
        self.final = nn.ModuleList(nn.Conv2d(d, d, 1) for d in self.dims)
        if symmetric:
            # Zero-residual prior: with uniform scores the symmetric hypotheses −D/2 … D/2−1 average
            # −0.5 px, which the iCFR sum turns into a −0.5·Σs ≈ −22 px start (and the refinement's
            # ReLU then blocks gradients). Biasing the scores by −|d| centres the initial residual on 0.
            for conv, d in zip(self.final, self.dims):
                with torch.no_grad():
                    conv.weight.zero_()
                    conv.bias.copy_(-hypotheses(d, True).abs())

    def forward(self, left: Tensor, right: Tensor, image: Tensor | None = None,
                return_scores: bool = False) -> list[Tensor] | tuple[list[Tensor], list[Tensor]]:
        b = left.shape[0]
        # Left and right share the pyramid: run them as one batch.
        x = torch.cat([left, right], dim=0)
        vols = []
        for l, conv in enumerate(self.pyramid):
            x = conv(x)
            fl, fr = x.split(b, dim=0)  # not [:b] / [b:], whose backward is NCHW (frsnet/ops/layout.py)
            vols.append(correlation_volume(fl, fr, self.dims[l], self.symmetric))
        for module in self.aggregation:
            vols = module(vols)
        scores = [f(v) for f, v in zip(self.final, vols)]
        preds = [soft_argmin(v, self.symmetric, similarity=True) for v in scores]
        if return_scores:
            return preds[::-1], scores[::-1]  # coarsest first
        return preds[::-1]  # coarsest first

