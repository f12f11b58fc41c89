"""SGBM where it is sure, the network everywhere else (``frsnet predict --hybrid sgbm``).

OpenCV's SGBM in 3-way mode rejects pixels that fail its uniqueness test, its left-right check or
its speckle filter (about a quarter of devval's pixels: occlusions, textureless and repetitive
regions); a benchmark fills them row-wise from the background. :class:`SGBMHybrid` keeps SGBM's
value where it did not reject the pixel and takes the network's (three passes by default) where it did::

    out = where(sgbm_rejected, network(left, right), sgbm(left, right))

Measured on ``../shared/devval`` with the round-5 ``frsnet_aa_fast`` (docs/model-card.md, session 6):
KITTI D1 7.0 → 6.1 %, ETH3D bad-3 3.5 → 2.2 % against SGBM with its background fill, Middlebury bad-3
16.0 → 19.4 % (worse: there SGBM's background fill of occlusions beats the network).
"""
from __future__ import annotations

import torch
from torch import Tensor, nn


class SGBMHybrid(nn.Module):
    """Per pixel: SGBM's disparity where SGBM kept it, ``model``'s where SGBM rejected it.

    Args:
        model: any disparity network in inference convention (``(B,3,H,W) x2 -> (B,1,H,W)`` px),
            e.g. a :class:`~frsnet.models.passes.TwoPass`.
        matcher: a :class:`~frsnet.eval.sgbm.SGBMMatcher` (its search range bounds what SGBM can keep).

    Forward: ``left, right (B, 3, H, W)`` in [0, 1] (or uint8) → ``(B, 1, H, W)`` px (eval mode only).
    ``last_kept``: ``(B, 1, H, W)`` bool, where the last call kept SGBM's value.
    """

    def __init__(self, model: nn.Module, matcher) -> None:
        super().__init__()
        self.model, self.matcher = model, matcher
        self.last_kept: Tensor | None = None
        self.train(model.training)

    @property
    def max_disparity(self) -> float:
        return max(float(getattr(self.model, "max_disparity", 0.0)), float(self.matcher.num_disparities))

    def forward(self, left: Tensor, right: Tensor) -> Tensor:
        if self.training:
            raise RuntimeError("SGBMHybrid is an inference wrapper; train the wrapped model itself")
        if left.dtype == torch.uint8:
            left, right = left.float() / 255.0, right.float() / 255.0
        sgbm, kept = [], []
        for lft, rgt in zip(left, right):  # SGBM first: a too-narrow pair fails before the network runs
            d, invalid = self.matcher.compute(lft, rgt)
            sgbm.append(torch.from_numpy(d))
            kept.append(torch.from_numpy(~invalid))
        s = torch.stack(sgbm)[:, None].to(left.device)
        k = torch.stack(kept)[:, None].to(left.device)
        net = self.model(left, right).float()
        self.last_kept = k
        return torch.where(k, s, net)
