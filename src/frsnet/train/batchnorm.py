"""BatchNorm statistics in training: re-estimating them over many batches, or freezing them.

In training mode every BatchNorm keeps ``running = 0.9 · running + 0.1 · batch statistic``, so the
statistics an exported file uses at inference are those of roughly the last ten batches (at batch 4,
40 synthetic pairs). Measured on the campaign's snapshots (docs/model-card.md, session 6): swapping the
running statistics of round-5 steps 500 and 600 moved most of their devval difference with them (step
600's weights with step 500's statistics: Middlebury bad-3 56.7 → 40.3 %; step 500's weights with step
600's: 33.0 → 51.6 %). :func:`recalibrate_batchnorm` replaces them by the plain average over ``n``
batches of the training distribution (momentum ``None``: a cumulative mean), which removes that noise.
"""
from __future__ import annotations

import copy
import itertools
from collections.abc import Callable, Iterable

import torch
from torch import nn
from torch.utils.data import DataLoader, Subset

BN_TYPES = (nn.BatchNorm1d, nn.BatchNorm2d, nn.BatchNorm3d, nn.SyncBatchNorm)


@torch.no_grad()
def recalibrate_batchnorm(model: nn.Module, batches: Iterable[dict], n_batches: int,
                          forward: Callable[[nn.Module, dict, int], object] | None = None) -> int:
    """Reset every BatchNorm's running mean / variance and re-estimate them as the mean over batches.

    Args:
        model: the network (its other weights are not touched; it is left in the mode it was in).
        batches: collated training batches (``{"left", "right": [B, 3, H, W], ...}``), at least
            ``n_batches`` of them.
        n_batches: how many batches to average over (>= 1).
        forward: ``forward(model, batch, index)`` runs one batch (default: ``model(left, right)``);
            the trainer's seeded batches pass their prior here.

    Returns:
        The number of batches used. Each BatchNorm's running mean is then the mean of the per-batch
        channel means, its running variance the mean of the per-batch unbiased variances.
    """
    if n_batches < 1:
        raise ValueError(f"recalibrating BatchNorm needs at least one batch, got {n_batches}")
    bns = [m for m in model.modules() if isinstance(m, BN_TYPES) and m.track_running_stats]
    if not bns:
        return 0
    was_training = model.training
    momenta = [m.momentum for m in bns]
    for m in bns:
        m.reset_running_stats()
        m.momentum = None  # cumulative average over the batches seen since the reset
    device = next(model.parameters()).device
    run = forward or (lambda net, b, i: net(b["left"].to(device), b["right"].to(device)))
    model.train()
    used = 0
    try:
        for used, batch in enumerate(itertools.islice(batches, n_batches), 1):
            run(model, batch, used - 1)
    finally:
        for m, mom in zip(bns, momenta):
            m.momentum = mom
        model.train(was_training)
    if used < n_batches:
        raise ValueError(f"recalibrating BatchNorm: the data gave {used} batches, {n_batches} were asked for")
    return used


def recalibrated_copy(model: nn.Module, batches: Iterable[dict], n_batches: int) -> nn.Module:
    """A copy of ``model`` in eval mode whose BatchNorm statistics are re-estimated over ``n_batches``.

    ``model`` itself (weights, running statistics, mode) and the global random state are untouched, so
    a training run that validates and exports the copy (``train.recalibrate_bn``) resumes bit-exactly.
    """
    net = copy.deepcopy(model)
    state = torch.get_rng_state()
    try:
        recalibrate_batchnorm(net, batches, n_batches)
    finally:
        torch.set_rng_state(state)
    return net.eval()


def recalibration_loader(dataset, n_batches: int, batch_size: int, collate_fn=None) -> DataLoader:
    """``n_batches`` fixed batches of ``dataset`` (its pairs evenly spaced over it, in order; fewer if it
    is smaller): what ``train.recalibrate_bn`` re-estimates the statistics on. The pairs are the same at
    every call; a training augmentation (crop, jitter) of an ``Augmented`` set follows its epoch."""
    n_pairs = max(1, min(len(dataset), n_batches * batch_size))
    idx = [i * len(dataset) // n_pairs for i in range(n_pairs)]
    return DataLoader(Subset(dataset, idx), batch_size=batch_size, shuffle=False, num_workers=0,
                      collate_fn=collate_fn)


class _FrozenMixin:
    """A BatchNorm that stays in eval mode: it normalises with its running statistics and never
    updates them, in training too; its affine weight and bias still learn."""

    def train(self, mode: bool = True):
        return super().train(False)


_FROZEN: dict[type, type] = {}


def freeze_batchnorm(model: nn.Module) -> int:
    """Freeze every BatchNorm of ``model`` in place (``train.freeze_bn``); returns how many.

    Each module keeps its class's behaviour and ``state_dict`` keys (exported files load into the
    ordinary networks) but its ``train()`` always means ``eval()``. Why: a warm-started network
    fine-tuned with batch statistics of 4 synthetic pairs exports whatever the last ~10 batches left in
    its running statistics, and those alone moved the campaign's Middlebury bad-3 by 11–19 points
    (module doc); frozen statistics make training and inference normalise alike.
    """
    n = 0
    for m in model.modules():
        if isinstance(m, BN_TYPES) and not isinstance(m, _FrozenMixin):
            cls = type(m)
            if cls not in _FROZEN:
                _FROZEN[cls] = type(f"Frozen{cls.__name__}", (_FrozenMixin, cls), {})
            m.__class__ = _FROZEN[cls]
            m.train(False)
            n += 1
    return n
