"""An exponential moving average of a model's weights, kept beside the trained ones.

After every optimiser step ``shadow = decay * shadow + (1 - decay) * weights`` for every floating
tensor of the model's ``state_dict`` (parameters and BatchNorm running statistics alike); integer
buffers (``num_batches_tracked``) are copied. The average spans about ``1 / (1 - decay)`` steps, so
with ``decay = 0.99`` a snapshot is the mean of the last ~100 steps' weights rather than wherever the
last step happened to leave them — the campaign's two-pass devval figures swung by up to 25 points
between snapshots 100 steps apart, and this is the standard remedy (Polyak averaging).

The shadow starts as a copy of the model's weights when the average is created (a warm start begins
at the warm-start weights), lives on the model's device in fp32, and is saved in checkpoints so a
resumed run continues the same average bit for bit.
"""
from __future__ import annotations

from contextlib import contextmanager

import torch
from torch import nn


class WeightEMA:
    """``shadow ← decay · shadow + (1 − decay) · w`` per floating ``state_dict`` tensor, after each step.

    Args:
        model: the module whose ``state_dict()`` is averaged (the bare model, not a DDP wrapper).
        decay: in [0, 1); 0 makes the shadow a copy of the last weights.
    """

    def __init__(self, model: nn.Module, decay: float):
        decay = float(decay)
        if not 0.0 <= decay < 1.0:
            raise ValueError(f"train.ema must be in [0, 1) (0 disables it), got {decay!r}")
        self.decay = decay
        self.updates = 0
        self.shadow = {k: v.detach().clone().float() if v.is_floating_point() else v.detach().clone()
                       for k, v in model.state_dict().items()}

    @torch.no_grad()
    def update(self, model: nn.Module) -> None:
        """Fold the model's current weights into the average (call once after each optimiser step)."""
        for k, v in model.state_dict().items():
            s = self.shadow[k]
            if s.is_floating_point():
                s.lerp_(v.detach().float(), 1.0 - self.decay)  # s + (1 - decay) * (v - s)
            else:
                s.copy_(v)
        self.updates += 1

    def state_dict(self) -> dict:
        return {"decay": self.decay, "updates": self.updates, "shadow": self.shadow}

    def load_state_dict(self, state: dict) -> None:
        missing = set(self.shadow) ^ set(state["shadow"])
        if missing:
            raise ValueError(f"EMA state does not match the model (keys {sorted(missing)[:4]} ...)")
        for k, v in state["shadow"].items():
            self.shadow[k].copy_(v)
        self.updates = int(state["updates"])
        # the decay of the current config wins: a resumed run may change it on purpose

    @contextmanager
    def applied(self, model: nn.Module):
        """Within the block the model holds the averaged weights; the trained ones come back after."""
        saved = {k: v.detach().clone() for k, v in model.state_dict().items()}
        try:
            model.load_state_dict({k: v.to(saved[k].dtype) for k, v in self.shadow.items()})
            yield model
        finally:
            model.load_state_dict(saved)
