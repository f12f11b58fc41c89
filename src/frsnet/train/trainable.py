"""Train part of a model (``train.trainable``): e.g. only the refinement on top of fixed heads; and
per-part learning rates (``train.lr_mult``): e.g. 10x for modules new to a warm-started file.

A key is a parameter-name prefix (``heads.``), or, when it holds a wildcard (``*``, ``?``, ``[``), a
shell-style pattern on the whole name (``*offset_mask*``: every deformable layer's offset convolution,
wherever it sits; session 28).

Why (session 10): fitting 8 fixed pairs from the bundled weights, the refinement alone at lr 1e-3
cut its output's EPE from 1.64 to 1.00 px in 150 steps, where the whole model at the campaign's
lr 1e-4 left the refinement adding nothing over its input (docs/model-card.md).
"""
from __future__ import annotations

from fnmatch import fnmatchcase

import torch


def matches(name: str, key: str) -> bool:
    """``name`` (a parameter's dotted name) selected by ``key``: a prefix, or a pattern with a wildcard."""
    if any(c in key for c in "*?["):
        return fnmatchcase(name, key)
    return name.startswith(key)


def select_trainable(model: torch.nn.Module, prefixes) -> int:
    """Only parameters that one of ``prefixes`` selects (:func:`matches`) keep ``requires_grad``; returns their
    number. The optimiser still holds every parameter (Adam skips those without a gradient), so a
    checkpoint resumes whatever ``train.trainable`` says next time."""
    keep = 0
    for name, p in model.named_parameters():
        p.requires_grad_(any(matches(name, x) for x in prefixes))
        keep += int(p.requires_grad)
    if keep == 0:
        names = sorted({n.split(".")[0] for n, _ in model.named_parameters()})
        raise ValueError(f"train.trainable {list(prefixes)} matches no parameter; top-level names: {names}")
    return keep


def param_groups(model: torch.nn.Module, lr: float, lr_mult: dict | None) -> list[dict]:
    """Optimiser parameter groups: one per ``{prefix or pattern: factor}`` of ``lr_mult`` (its parameters
    at ``lr * factor``, the first matching key wins) and one for the rest at ``lr``. Each group keeps
    its factor as ``"lr_mult"`` so a schedule can scale every group's rate.

    Why (session 13): the guided up-samplers added to the bundled file start at zero; at the campaign's
    lr 1e-4 their last layer moved about 1e-5 per step (mean |w| 0.0012 after 100 steps), far too slow
    to learn edge-aware weights in one session's few hundred steps.
    """
    lr_mult = dict(lr_mult or {})
    groups: dict[str, list] = {prefix: [] for prefix in lr_mult}
    rest = []
    for name, p in model.named_parameters():
        prefix = next((x for x in lr_mult if matches(name, x)), None)
        (groups[prefix] if prefix is not None else rest).append(p)
    empty = [x for x, ps in groups.items() if not ps]
    if empty:
        names = sorted({n.split(".")[0] for n, _ in model.named_parameters()})
        raise ValueError(f"train.lr_mult prefixes {empty} match no parameter; top-level names: {names}")
    out = [{"params": rest, "lr": lr, "lr_mult": 1.0}] if rest else []
    out += [{"params": ps, "lr": lr * float(lr_mult[x]), "lr_mult": float(lr_mult[x])} for x, ps in groups.items()]
    return out
