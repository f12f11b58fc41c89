"""Inference-time folding of BatchNorm into the preceding convolution."""
from __future__ import annotations

import torch


def fuse_batchnorm(model: torch.nn.Module) -> int:
    """Fold every eval ``BatchNorm2d`` that directly follows a ``Conv2d``/``ConvTranspose2d`` inside an
    ``nn.Sequential`` into that convolution (in place; same outputs up to rounding). Returns the count.

    Unfused eval BN is a full extra memory pass per convolution (~18 % of FRSNet-AA's CPU time,
    docs/benchmarks.md), so :func:`frsnet.api.load_model` folds it for inference. A folded model
    cannot be trained any more (its BN layers are gone).
    """
    from torch.nn.utils.fusion import fuse_conv_bn_eval

    if model.training:
        raise ValueError("fuse_batchnorm needs an eval() model (BN running statistics are folded)")
    fused = 0
    for seq in [m for m in model.modules() if isinstance(m, torch.nn.Sequential)]:
        for i in range(len(seq) - 1):
            conv, bn = seq[i], seq[i + 1]
            if type(bn) is torch.nn.BatchNorm2d and type(conv) in (torch.nn.Conv2d, torch.nn.ConvTranspose2d):
                seq[i] = fuse_conv_bn_eval(conv, bn, transpose=type(conv) is torch.nn.ConvTranspose2d)
                seq[i + 1] = torch.nn.Identity()
                fused += 1
    return fused
