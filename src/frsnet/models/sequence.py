"""Video: each frame's iCFR loop seeded by the previous frame's disparity (seeded iCFR).

::

    d_0 = model(frame 0)                                    # the default inference (three passes)
    d_t = model(frame t, init_disp=d_{t-1}, init_scale=s)   # the first pass replaced by the last frame

A scene change (a cut, a jump) makes the previous disparity a bad seed, so a frame is seeded only
when its left image still looks like the previous one: the zero-mean normalised correlation of the two
grey left images, area-shrunk by 8 (so a pan of a few pixels moves them by less than one), must reach
``min_similarity``; otherwise the frame is predicted unseeded (``fallback``, by default the default passes: three).
Checking the seed itself (how well the previous disparity matches the new pair) does not work: on
another scene with disparities of the same range it matches about as well (measured on synthetic
cuts: 0.50 against 0.52 mean ZNCC).
"""
from __future__ import annotations

import torch
from torch import Tensor, nn

import torch.nn.functional as F

from .passes import resolve_init_scale


def frame_similarity(a: Tensor, b: Tensor, shrink: int = 8) -> float:
    """ZNCC in [−1, 1] of two ``(1, 3, H, W)`` images, grey and area-shrunk by ``shrink``."""
    h, w = a.shape[-2:]
    size = (max(1, h // shrink), max(1, w // shrink))
    x, y = (F.adaptive_avg_pool2d(t.float().mean(dim=1, keepdim=True), size).flatten() for t in (a, b))
    x, y = x - x.mean(), y - y.mean()
    den = float(x.norm() * y.norm())
    return float((x * y).sum()) / den if den > 1e-12 else 0.0


class SequencePredictor:
    """Predict the frames of a stereo video in order.

    Args:
        model: an FRSNet (eval mode).
        fallback: the model for unseeded frames (the first, and after a scene change), e.g.
            :class:`~frsnet.models.passes.TwoPass` around ``model``; default ``model`` itself.
        init_scale: iCFR scale where a seeded frame starts (default: the second-coarsest, as two passes).
        min_similarity: in (−1, 1]; a frame whose :func:`frame_similarity` with the previous one is
            below it is a scene change.

    Call with ``left, right (1, 3, H, W)`` in [0, 1] → ``(1, 1, H, W)`` px; ``last_seeded`` says
    whether that frame was seeded. :meth:`reset` forgets the previous frame.
    """

    def __init__(self, model: nn.Module, fallback: nn.Module | None = None, init_scale: int | None = None,
                 min_similarity: float = 0.5) -> None:
        if not hasattr(model, "reach"):
            raise ValueError(f"a sequence needs an FRSNet (seeded iCFR); {type(model).__name__} is not one")
        if not -1 < min_similarity <= 1:
            raise ValueError(f"min_similarity must be in (-1, 1], got {min_similarity}")
        self.model, self.fallback = model, fallback if fallback is not None else model
        self.init_scale = resolve_init_scale(model, init_scale, 1)
        self.min_similarity = float(min_similarity)
        self.reset()

    def reset(self) -> None:
        self.prev: Tensor | None = None
        self.prev_left: Tensor | None = None
        self.last_seeded = False

    @torch.no_grad()
    def __call__(self, left: Tensor, right: Tensor) -> Tensor:
        if left.dtype == torch.uint8:
            left, right = left.float() / 255.0, right.float() / 255.0
        seeded = False
        if self.prev is not None and self.prev.shape[-2:] == left.shape[-2:]:
            seeded = frame_similarity(self.prev_left, left) >= self.min_similarity
        if seeded:
            disp = self.model(left, right, init_disp=self.prev.clamp(min=0), init_scale=self.init_scale)
        else:
            disp = self.fallback(left, right)
        disp = disp.float()
        self.prev, self.prev_left, self.last_seeded = disp, left, seeded
        return disp
