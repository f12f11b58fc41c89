"""Two-pass prediction: a low-resolution pass seeds the full-resolution iCFR loop (seeded iCFR).

::

    d_low  = model(downscale(left, f), downscale(right, f))       # disparities f times smaller
    seed   = upsample(d_low) * f                                  # px at full resolution
    d_full = model(left, right, init_disp=seed, init_scale=s)     # heads coarser than s skipped

The first pass sees the whole scene at a size where its disparities are ``f`` times smaller, so
disparities up to about ``f`` times what the network matches in one pass come within reach; the second
pass keeps the full-resolution detail. The heads at ``init_scale`` and finer can move the seed by at
most ``model.reach(init_scale)`` px.
"""
from __future__ import annotations

import math
from contextlib import contextmanager

import torch
import torch.nn.functional as F
from torch import Tensor, nn

from frsnet.ops.resample import half_antialiased
from frsnet.ops.tracing import is_tracing


# px at the prediction resolution: the per-pair disparity range one pass is trained on (the campaign's
# recipe since round 9, docs/model-card.md); beyond it a half-size pass must seed the full-size one
ONE_PASS_MAX_DISP = 64.0


POSTPROCESSING = ("edge_propagation", "local_search", "occlusion_fill", "guided_median")  # FRSNet's eval-only steps on the final map


@contextmanager
def without_postprocessing(model: nn.Module | None, names: tuple[str, ...] = POSTPROCESSING):
    """``model`` with its final edge propagation, local search, occlusion fill and guided median (:data:`POSTPROCESSING`,
    or the steps ``names``, if any) switched off inside the block and restored after it, error or not: a
    seed pass does not need sharp full-resolution edges. ``None`` or a model without them: nothing to do."""
    saved = {name: getattr(model, name, None) for name in names}
    for name, module in saved.items():
        if module is not None:
            setattr(model, name, None)
    try:
        yield model
    finally:
        for name, module in saved.items():
            if module is not None:
                setattr(model, name, module)


def resolve_init_scale(model: nn.Module, init_scale: int | None, default_index: int) -> int:
    """``init_scale``, or ``model.scales[default_index]`` when None (the only scale of a one-scale
    model); ``ValueError`` unless it is one of the model's iCFR scales."""
    scales = tuple(model.scales)
    if init_scale is None:
        init_scale = scales[default_index] if len(scales) > 1 else scales[0]
    if init_scale not in scales:
        raise ValueError(f"init_scale must be one of the iCFR scales {scales}, got {init_scale}")
    return int(init_scale)


def passes_that_fit(model: nn.Module, height: int, width: int, passes: int, factor: float = 2.0) -> int:
    """How many of ``passes`` (each pass before the last at ``1/factor`` the size of the next) a
    ``height x width`` pair can run: a reduced pass runs only where its shorter side is at least the
    network's coarsest iCFR scale (``model.scales[0]``, 24 px for FRSNet-AA), so that its coarsest
    features cover at least one pixel of the image rather than only the padding around it.

    Why: the network pads to multiples of ``pad_multiple`` (96 px); a 40 x 60 pair's quarter-size pass is
    10 x 15 px of image in a 96 x 96 canvas of replicated border, and seeded from it the full-size pass
    of random-texture pairs with a uniform 3 px disparity came back at 45.9 px (median) for one texture
    in eight (one pass: 3.0 px for all; docs/predict.md, "Small images"). From 200 x 300 px on, three
    passes and one agreed on such pairs.
    """
    coarsest = float(max(getattr(model, "scales", (1,))))
    side = min(height, width)
    while passes > 1 and side / factor ** (passes - 1) < coarsest:
        passes -= 1
    return passes


def half_view(x: Tensor, pad_multiple: int = 1) -> Tensor:
    """The first pass's input at factor 2: ``x (B, C, H, W)`` in [0, 1], padded (bottom/right,
    replicated) to multiples of ``2 * pad_multiple`` and halved with an antialiased bilinear filter
    → ``(B, C, ceil(H / 2m) * m, ceil(W / 2m) * m)``. Training's two-pass batches
    (``seeding.source: two_pass``) use the same function, so they see what inference sees."""
    h, w = x.shape[-2:]
    m = 2 * int(pad_multiple)
    ph, pw = (-h) % m, (-w) % m
    return half_antialiased(F.pad(x, (0, pw, 0, ph), mode="replicate") if ph or pw else x).clamp_(0, 1)


def upsample_half_seed(d_small: Tensor, h: int, w: int) -> Tensor:
    """The seed for the full-resolution pass: ``d_small (B, 1, h', w')`` px of the half-size pass
    (``half_view``'s grid) → ``(B, 1, h, w)`` px at full resolution (bilinear 2x, cropped, times 2)."""
    return F.interpolate(d_small, scale_factor=2.0, mode="bilinear", align_corners=False)[..., :h, :w].mul_(2.0)


class Seeded(nn.Module):
    """Seed the iCFR loop of ``model`` with any disparity source of the network's convention.

    Args:
        model: an FRSNet.
        seeder: callable ``(left, right) (B, 3, H, W) -> (B, 1, H, W)`` px, e.g. an
            :class:`~frsnet.eval.sgbm.SGBMMatcher` (holes filled): the network then corrects a
            classical map, within ``model.reach(init_scale)``; negative values are clamped to 0.
        init_scale: iCFR scale at which the loop starts (default: the second-finest, so the heads
            correct the seed's small errors at the two finest scales).

    Forward: ``left, right (B, 3, H, W)`` in [0, 1] → ``(B, 1, H, W)`` px (eval mode only).
    """

    def __init__(self, model: nn.Module, seeder, init_scale: int | None = None) -> None:
        super().__init__()
        self.model, self.seeder, self.init_scale = model, seeder, resolve_init_scale(model, init_scale, -2)
        self.train(model.training)

    def seed(self, left: Tensor, right: Tensor) -> Tensor:
        """``(B, 1, H, W)`` px at full resolution: where the loop starts."""
        seed = torch.as_tensor(self.seeder(left, right), dtype=torch.float32, device=left.device)
        return seed.clamp(min=0.0)

    def seeds(self, height: int, width: int) -> bool:
        """Whether a ``height x width`` pair is seeded (always, here; :class:`TwoPass`: not on a pair
        too small for its reduced pass)."""
        return True

    def forward_with_seed(self, left: Tensor, right: Tensor) -> tuple[Tensor, Tensor | None]:
        """``(disp, seed)``, both ``(B, 1, H, W)`` px: the result and the seed it started from (the
        confidence uses their disagreement); ``seed`` is None where :meth:`seeds` says no and the
        network ran once from zero."""
        if self.training:
            raise RuntimeError(f"{type(self).__name__} is an inference wrapper; train the wrapped model itself")
        if left.dtype == torch.uint8:
            left, right = left.float() / 255.0, right.float() / 255.0
        if not self.seeds(*left.shape[-2:]):
            return self.model(left, right), None
        seed = self.seed(left, right)
        return self.from_seed(left, right, seed), seed

    def from_seed(self, left: Tensor, right: Tensor, seed: Tensor) -> Tensor:
        """The network's pass started from ``seed`` ``(B, 1, H, W)`` px at ``init_scale``."""
        return self.model(left, right, init_disp=seed, init_scale=self.init_scale)

    def forward(self, left: Tensor, right: Tensor) -> Tensor:
        return self.forward_with_seed(left, right)[0]


class TwoPass(Seeded):
    """Wrap an :class:`~frsnet.models.frsnet.FRSNet` so that one call runs both passes.

    Args:
        model: the network (any FRSNet; inference convention ``(B,3,H,W) x2 -> (B,1,H,W)`` px).
        factor: down-scaling of the first pass (> 1).
        init_scale: iCFR scale at which the second pass starts (one of ``model.scales``); the default
            is the second-coarsest scale, so the coarsest head, whose reach from zero is what limits
            one pass, is the one that is skipped.

    Forward: ``left, right (B, 3, H, W)`` in [0, 1] → ``(B, 1, H, W)`` px (eval mode only).
    """

    def __init__(self, model: nn.Module, factor: float = 2.0, init_scale: int | None = None) -> None:
        if not factor > 1:
            raise ValueError(f"two-pass factor must be > 1, got {factor}")
        super().__init__(model, None, resolve_init_scale(model, init_scale, 1))
        self.factor = float(factor)

    @property
    def max_disparity(self) -> float:
        return float(self.model.max_disparity) * self.factor

    passes = 2  # what a call runs on a pair large enough (:func:`passes_that_fit`)

    def passes_for(self, height: int, width: int) -> int:
        """The passes a ``height x width`` pair runs: :attr:`passes`, fewer on a pair too small for
        the reduced ones (:func:`passes_that_fit`; an exported graph always runs them all)."""
        if is_tracing():
            return self.passes
        return passes_that_fit(self.model, height, width, self.passes, self.factor)

    def seeds(self, height: int, width: int) -> bool:
        """Seeded unless :meth:`passes_for` leaves one pass (then the network runs once from zero)."""
        return self.passes_for(height, width) > 1

    def seed(self, left: Tensor, right: Tensor) -> Tensor:
        """``(B, 1, H, W)`` px at full resolution from the pass at ``1/factor`` resolution.

        At the default factor 2 the views are first padded (bottom/right, replicated) to multiples of
        twice the model's pad multiple, so the first pass sees exactly half of them and its result is
        up-sampled exactly 2x: no sub-pixel stretch of the seed for odd sizes, and the same
        computation in convolutions that an exported graph runs (docs/deploy.md).
        """
        if self.factor != 2.0:
            return reduced_pass(self.model, self.model, left, right, self.factor)
        h, w = left.shape[-2:]
        # one view at a time: a uint8 view's float copy (tiled prediction of huge images) is transient
        views = (x.float() / 255.0 if x.dtype == torch.uint8 else x.float() for x in (left, right))
        with without_postprocessing(self.model):  # the seed is resized to a coarse grid anyway
            m = int(getattr(self.model, "pad_multiple", 1))
            d = self.model(*(half_view(x, m) for x in views)).float()
        return upsample_half_seed(d, h, w)

    def reduced_seed(self, left: Tensor, right: Tensor, factor: float) -> Tensor:
        """``(B, 1, H, W)`` px at full resolution from one pass on the pair reduced by ``factor`` (tiled
        prediction of a pair whose own first pass would not fit in memory, :class:`~frsnet.models.tiling.Tiled`)."""
        return TwoPass(self.model, factor, self.init_scale).seed(left, right)


def reduced_pass(net: nn.Module, model: nn.Module, left: Tensor, right: Tensor, factor: float) -> Tensor:
    """``net`` (the FRSNet ``model`` or a passes wrapper around it) on ``left, right (B, 3, H, W)`` reduced
    by ``factor`` (antialiased bilinear), ``model``'s final steps off → ``(B, 1, H, W)`` px at full
    resolution (bilinear, values × ``W / w``)."""
    h, w = left.shape[-2:]
    hs, ws = max(1, round(h / factor)), max(1, round(w / factor))
    small = [F.interpolate(x.float() / 255.0 if x.dtype == torch.uint8 else x.float(), size=(hs, ws),
                           mode="bilinear", align_corners=False, antialias=True).clamp_(0, 1) for x in (left, right)]
    with without_postprocessing(model):  # the seed is resized to a coarse grid anyway
        d = net(*small).float()
    return F.interpolate(d, size=(h, w), mode="bilinear", align_corners=False).mul_(w / ws)


def passes_wrapper(model: nn.Module, passes: int, init_scale: int | None = None) -> nn.Module:
    """Exactly ``passes`` (≥ 2) passes of ``model`` at factor 2: a :class:`MultiPass` without growth, or
    a :class:`TwoPass` for two (eval mode)."""
    net = MultiPass(model, passes, None, init_scale) if passes >= 3 else TwoPass(model, 2.0, init_scale)
    return net.eval()


GROW_ABOVE_PX = 1536
"""Longer side (px at the prediction resolution) beyond which :class:`MultiPass` adds a pass per doubling."""


def passes_for_size(height: int, width: int, passes: int = 3, grow_above: float | None = GROW_ABOVE_PX) -> int:
    """``passes``, plus one for every doubling of the longer side beyond ``grow_above`` px (none if
    ``None``): ``3 + ceil(log2(long / 1536))`` for the default, i.e. 3 up to 1536 px, 4 up to 3072, 5 up
    to 6144 — so the first pass always sees the scene at most ~384 px across, near the scale the network
    was trained at, whatever the camera's resolution."""
    long = max(height, width)
    if grow_above is None or long <= grow_above:
        return int(passes)
    return max(int(passes), 3 + math.ceil(math.log2(long / grow_above)))


class MultiPass(TwoPass):
    """``N ≥ 3`` passes: ``N − 1`` passes on the pair at half size seed the full-size pass (recursively,
    down to a first pass at ``1/2^(N−1)`` of the size).

    For scenes beyond what the half-size pass of two was trained to follow (the campaign trains the
    half-size pass up to 64 px, i.e. 128 px at full resolution), and for large images: each extra pass
    halves the disparities and the texture scale the first pass sees. Each level pads its views
    (bottom/right, replicated) to multiples of four times the pad multiple before halving them (the
    innermost two passes: twice), so every halving is exact and the padding stays within one such
    multiple at every level. Three passes cost about 1.1× two (the extra pass runs on a sixteenth of
    the pixels), each further one a few per cent more.

    Args:
        model: an FRSNet. passes: the passes of a pair up to ``grow_above`` px on its longer side.
        grow_above: beyond it, one more pass per doubling (:func:`passes_for_size`); ``None``: exactly
            ``passes``. A pair too small for its reduced passes runs fewer (:func:`passes_that_fit`).
        init_scale: as :class:`TwoPass`.

    Forward: ``left, right (B, 3, H, W)`` in [0, 1] → ``(B, 1, H, W)`` px (eval mode only).
    """

    def __init__(self, model: nn.Module, passes: int = 3, grow_above: float | None = GROW_ABOVE_PX,
                 init_scale: int | None = None) -> None:
        if int(passes) != passes or passes < 3:
            raise ValueError(f"MultiPass runs 3 passes or more, got {passes!r} (TwoPass runs 2)")
        if grow_above is not None and not grow_above > 0:
            raise ValueError(f"grow_above must be > 0 px or None, got {grow_above!r}")
        super().__init__(model, factor=2.0, init_scale=init_scale)
        self.passes, self.grow_above = int(passes), grow_above

    @property
    def max_disparity(self) -> float:
        return float(self.model.max_disparity) * 2.0 ** (self.passes - 1)

    def passes_for(self, height: int, width: int) -> int:
        if is_tracing():
            return self.passes
        n = passes_for_size(height, width, self.passes, self.grow_above)
        return passes_that_fit(self.model, height, width, n, self.factor)

    def seed(self, left: Tensor, right: Tensor) -> Tensor:
        """``(B, 1, H, W)`` px at full resolution from ``n − 1`` passes at half resolution (``n`` =
        :meth:`passes_for`; from one, as :class:`TwoPass`, where only two fit)."""
        h, w = left.shape[-2:]
        n = self.passes_for(h, w)
        if n < 3:
            return super().seed(left, right)
        m = int(getattr(self.model, "pad_multiple", 1))
        views = (x.float() / 255.0 if x.dtype == torch.uint8 else x.float() for x in (left, right))
        half = passes_wrapper(self.model, n - 1, self.init_scale)  # exactly n - 1: this pair decided them
        with without_postprocessing(self.model):  # the seed is resized to a coarse grid anyway
            d = half(*(half_view(x, 2 * m) for x in views)).float()
        return upsample_half_seed(d, h, w)

    def reduced_seed(self, left: Tensor, right: Tensor, factor: float) -> Tensor:
        """As :meth:`TwoPass.reduced_seed`, but for ``factor`` > 2 the reduced pair runs as many passes as
        keep the first one where :meth:`passes_for` would have it (``ceil(n − log2 factor)``, at least two)."""
        if factor <= self.factor:
            return super().reduced_seed(left, right, factor)
        k = max(2, math.ceil(self.passes_for(*left.shape[-2:]) - math.log2(factor) - 1e-9))
        return reduced_pass(passes_wrapper(self.model, k, self.init_scale), self.model, left, right, factor)


class ThreePass(MultiPass):
    """Three passes (more on large pairs, :func:`passes_for_size`): :class:`MultiPass` with ``passes=3``."""

    def __init__(self, model: nn.Module, init_scale: int | None = None,
                 grow_above: float | None = GROW_ABOVE_PX) -> None:
        super().__init__(model, 3, grow_above, init_scale)


class AutoPasses(TwoPass):
    """Two passes, or one where the first says the scene does not need the second.

    The half-size pass runs as in :class:`TwoPass`; when its largest disparity (up-sampled, px at
    full resolution) is at most ``one_pass_max`` — the per-pair range one full-size pass is trained to
    follow (:data:`ONE_PASS_MAX_DISP`, 64 px) — the full-size pass runs from zero as a single
    pass does, else it is seeded as in :class:`TwoPass`. On small-disparity scenes one pass is the
    more precise (docs/predict.md); the cost is that of two passes either way. ``last_passes`` holds
    the choice of the latest call (a batch decides together, on its largest disparity).

    Forward: ``left, right (B, 3, H, W)`` in [0, 1] (or uint8) → ``(B, 1, H, W)`` px (eval mode only).
    """

    def __init__(self, model: nn.Module, one_pass_max: float = ONE_PASS_MAX_DISP, factor: float = 2.0,
                 init_scale: int | None = None) -> None:
        if not one_pass_max > 0:
            raise ValueError(f"one_pass_max must be > 0 px, got {one_pass_max}")
        super().__init__(model, factor=factor, init_scale=init_scale)
        self.one_pass_max = float(one_pass_max)
        self.last_passes: int | None = None

    def forward_with_seed(self, left: Tensor, right: Tensor) -> tuple[Tensor, Tensor | None]:
        disp, seed = super().forward_with_seed(left, right)
        if seed is None:  # too small for the half-size pass: one pass, and from_seed did not run
            self.last_passes = 1
        return disp, seed

    def from_seed(self, left: Tensor, right: Tensor, seed: Tensor) -> Tensor:
        self.last_passes = 1 if float(seed.amax()) <= self.one_pass_max else 2
        if self.last_passes == 1:
            return self.model(left, right)
        return super().from_seed(left, right, seed)
