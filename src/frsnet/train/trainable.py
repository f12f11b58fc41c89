"""Train part of a model (``train.trainable``): e.g. only the refinement on top of fixed heads.

Why (session 10): fitting 8 fixed pairs from the bundled weights, the refinement alone at lr 1e-3
cut its output's EPE from 1.64 to 1.00 px in 150 steps, where the whole model at the campaign's
lr 1e-4 left the refinement adding nothing over its input (docs/model-card.md).
"""
from __future__ import annotations

import torch


def select_trainable(model: torch.nn.Module, prefixes) -> int:
    """Only parameters whose name starts with one of ``prefixes`` keep ``requires_grad``; returns their
    number. The optimiser still holds every parameter (Adam skips those without a gradient), so a
    checkpoint resumes whatever ``train.trainable`` says next time."""
    keep = 0
    for name, p in model.named_parameters():
        p.requires_grad_(any(name.startswith(x) for x in prefixes))
        keep += int(p.requires_grad)
    if keep == 0:
        names = sorted({n.split(".")[0] for n, _ in model.named_parameters()})
        raise ValueError(f"train.trainable {list(prefixes)} matches no parameter; top-level names: {names}")
    return keep
