"""Learning-rate schedules: the paper's step decay, and linear warm-up into a cosine decay.

``lr_at(step, ...)`` is the learning rate of optimiser step ``step`` (0-based), a pure function of the
step so that a resumed run continues on the same curve.

- ``schedule="step"`` (default, paper §4): ``lr * gamma ** (number of milestones <= step)``.
- ``schedule="cosine"``: ``warmup`` steps rising linearly from ``lr / warmup`` to ``lr`` (step
  ``warmup - 1`` reaches ``lr``), then a half cosine from ``lr`` (step ``warmup``) towards
  ``lr * min_lr``, which it would reach at step ``total_steps`` (one past the last, so no step
  trains at exactly the floor; with ``min_lr = 0`` none at zero). Milestones are ignored.

``warmup`` also applies to the step schedule (a linear ramp in front of it).
"""
from __future__ import annotations

import math

SCHEDULES = ("step", "cosine")


def warmup_factor(step: int, warmup: int) -> float:
    """``(step + 1) / warmup`` for ``step < warmup``, else 1."""
    return (step + 1) / warmup if warmup > 0 and step < warmup else 1.0


def lr_at(step: int, base_lr: float, milestones: list[int] | tuple[int, ...] = (), gamma: float = 0.5, *,
          schedule: str = "step", warmup: int = 0, total_steps: int | None = None, min_lr: float = 0.0) -> float:
    """Learning rate of optimiser step ``step`` (see the module docstring).

    ``min_lr`` is a fraction of ``base_lr`` (cosine only). ``total_steps`` is needed by ``cosine``.
    """
    if schedule == "step":
        return base_lr * warmup_factor(step, warmup) * gamma ** sum(1 for m in milestones if step >= m)
    if schedule == "cosine":
        if total_steps is None or total_steps < 1:
            raise ValueError("the cosine schedule needs total_steps >= 1")
        if step < warmup:
            return base_lr * warmup_factor(step, warmup)
        span = max(1, total_steps - warmup)  # post-warm-up steps
        t = min(1.0, (step - warmup) / span)
        return base_lr * (min_lr + (1.0 - min_lr) * 0.5 * (1.0 + math.cos(math.pi * t)))
    raise ValueError(f"unknown schedule {schedule!r}; choose from {SCHEDULES}")
