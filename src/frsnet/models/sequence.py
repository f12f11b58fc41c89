"""Video: a stereo sequence predicted frame by frame, each frame linked to the previous one.

::

    d_0 = fallback(frame 0)                                           # the default inference (three passes)
    m_t = the image motion from frame t−1 to t                        # temporal.estimate_shift (a pan)
    d_t = fallback(frame t)                                           # by default: every frame predicted afresh,
        or model(frame t, init_disp=move(d_{t−1}, m_t), init_scale=s) # seed=True: seeded iCFR, one pass
    d_t = TemporalFilter(d_t, move(d_{t−1}, m_t), ...)                # kept or blended where the pixel is static

The previous result is moved by the frames' global translation (``temporal.py``) before it filters
or seeds, so a panning camera's frames line up; the filter (on by default, ``temporal=False`` turns
it off) acts only where the moved previous image agrees with the new one. Seeding (``seed=True``)
replaces the first passes by the previous frame (about 1.3× faster) but the frames can drift: the
error of one feeds the next (docs/predict.md has both measured).

A scene change (a cut, a jump) makes the previous disparity a bad seed and a bad prior, so a frame
uses it only when its left image still looks like the previous one: the zero-mean normalised
correlation of the two grey left images, the previous one moved by the estimated pan and both
area-shrunk by 8, must reach ``min_similarity``; otherwise the frame is predicted afresh
(``fallback``) and not filtered. Checking the seed itself (how well the previous disparity matches
the new pair) does not work: on another scene with disparities of the same range it matches about
as well (measured on synthetic cuts: 0.50 against 0.52 mean ZNCC).
"""
from __future__ import annotations

import torch
from torch import Tensor, nn

import torch.nn.functional as F

from .passes import resolve_init_scale
from .temporal import TemporalFilter, estimate_shift, shift_map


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
        temporal: the :class:`~frsnet.models.temporal.TemporalFilter` applied to seeded frames
            (``True``, the default: one with its defaults); ``False``/``None``: none, each frame is
            the seeded prediction.
        motion: move the previous frame by the estimated image translation before it seeds and
            filters (default True); False: use it where it is.
        seed: also seed each frame's iCFR loop from the moved previous disparity (one seeded pass a
            frame, about 1.3× faster; its frames can drift, docs/predict.md); default False: every
            frame gets ``fallback`` (the default passes) and the filter links the frames.

    Call with ``left, right (1, 3, H, W)`` in [0, 1] → ``(1, 1, H, W)`` px; ``last_linked`` says
    whether that frame used the previous one (no scene change), ``last_seeded`` whether it was seeded, ``last_shift`` the ``(dy, dx)`` px it was moved by (``None``
    unseeded), ``last_filtered`` the fraction of its pixels the filter changed. :meth:`reset` forgets
    the previous frame.
    """

    def __init__(self, model: nn.Module, fallback: nn.Module | None = None, init_scale: int | None = None,
                 min_similarity: float = 0.5, temporal: TemporalFilter | bool = True,
                 motion: bool = True, seed: bool = False) -> None:
        if not hasattr(model, "reach"):
            raise ValueError(f"a sequence needs an FRSNet (seeded iCFR); {type(model).__name__} is not one")
        if not -1 < min_similarity <= 1:
            raise ValueError(f"min_similarity must be in (-1, 1], got {min_similarity}")
        self.model, self.fallback = model, fallback if fallback is not None else model
        self.init_scale = resolve_init_scale(model, init_scale, 1)
        self.min_similarity = float(min_similarity)
        self.temporal = TemporalFilter() if temporal is True else (temporal or None)
        self.motion, self.seed = bool(motion), bool(seed)
        self.reset()

    def reset(self) -> None:
        self.prev: Tensor | None = None
        self.prev_left: Tensor | None = None
        self.last_seeded = self.last_linked = False
        self.last_shift: tuple[float, float] | None = None
        self.last_filtered = 0.0

    @torch.no_grad()
    def __call__(self, left: Tensor, right: Tensor) -> Tensor:
        if left.dtype == torch.uint8:
            left, right = left.float() / 255.0, right.float() / 255.0
        linked, shift, filtered = False, None, 0.0
        if self.prev is not None and self.prev.shape[-2:] == left.shape[-2:]:
            shift = estimate_shift(self.prev_left, left) if self.motion else (0.0, 0.0)
            prev_left, _ = shift_map(self.prev_left, shift)
            linked = frame_similarity(prev_left, left) >= self.min_similarity
        if linked:
            prev, seen = shift_map(self.prev, shift)
            if self.seed:
                disp = self.model(left, right, init_disp=prev.clamp(min=0), init_scale=self.init_scale).float()
            else:
                disp = self.fallback(left, right).float()
            if self.temporal is not None:
                disp, changed = self.temporal(disp, left, right, prev, prev_left, seen)
                filtered = float(changed.float().mean())
        else:
            disp, shift = self.fallback(left, right).float(), None
        self.prev, self.prev_left = disp, left
        self.last_linked, self.last_seeded = linked, linked and self.seed
        self.last_shift, self.last_filtered = shift, filtered
        return disp
