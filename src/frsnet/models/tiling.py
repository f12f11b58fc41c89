"""Bounded-memory inference: the full-resolution pass in overlapping tiles (docs/scaling.md).

::

    seed = inner.seed(left, right)       # whole image: the down-scaled first pass (two passes), an SGBM
                                         # map, or None (one pass)
    for each tile core C (a grid of th x tw px):
        window W = C grown by `halo` px on every side and, on the left, by the largest disparity a
                   core pixel can reach (max seed in C + the heads' reach; model.max_disparity unseeded),
                   its corners rounded outwards to multiples of the model's pad multiple m, clipped
        disp[C] = model(left[W], right[W], init_disp=seed[W], init_scale=s)[C - W]

What makes a tile equal to the whole-image result:

* window corners on multiples of ``m`` (``FRSNet.pad_multiple``) put every scale's pixel grid where
  the whole image has it, and a window that reaches the image's bottom/right edge is padded exactly as
  the whole image is (FRSNet pads bottom/right only);
* the seed is cropped at full resolution, so it is pooled to the seeded scale over the same blocks;
* full rows of the right image left of the core, up to the core's largest reachable disparity, are in
  the window: the warp and the cost volume find the same right pixels;
* what remains is the receptive field: every output pixel depends on every input pixel within it. With
  convolutions only, a halo that covers it makes tiles exact (tests/test_tiling.py checks this with a
  small-field network). The stacked hourglass's field spans the whole image in theory, but its weight
  falls off fast (:func:`gradient_extent`: 99.99 % of the gradient of one ``frsnet_aa_fast``
  output pixel within ±212 rows and ±278 columns), so the default halo bounds the difference, measured
  in docs/scaling.md. Deformable convolutions sample at learnt offsets, which the halo must also cover.

Memory: the whole-image seed pass, then one window at a time; the full-resolution images, the seed and
the output stay whole (about 32 bytes per pixel in float32).
"""
from __future__ import annotations

import math
import warnings
from dataclasses import dataclass

import torch
from torch import Tensor, nn

from frsnet import memory

from .passes import Seeded, TwoPass

DEFAULT_HALO = 256
"""Rows/columns (px of the prediction resolution) each tile's window adds around its core: the
99.9 % field of the bundled `frsnet_aa_fast` (±228 rows, ±247 columns since round 5; docs/scaling.md)."""


class TiledPredictionNotice(UserWarning):
    """The pair is predicted in tiles to stay within the memory budget (the message says how)."""


@dataclass(frozen=True)
class Tile:
    """One tile: the ``core`` rows/columns it writes and the ``window`` the network sees, both
    ``(y0, y1, x0, x1)`` half-open in px of the prediction resolution."""

    core: tuple[int, int, int, int]
    window: tuple[int, int, int, int]

    @property
    def window_pixels(self) -> int:
        y0, y1, x0, x1 = self.window
        return (y1 - y0) * (x1 - x0)


def _floor(v: float, m: int) -> int:
    return int(math.floor(v / m)) * m


def _ceil(v: float, m: int) -> int:
    return int(math.ceil(v / m)) * m


def plan_tiles(height: int, width: int, tile: tuple[int, int], halo: int, align: int,
               left_reach=None) -> list[Tile]:
    """Tiles covering a ``height x width`` image, row by row.

    Args:
        tile: core size ``(th, tw)`` px, each a positive multiple of ``align``.
        halo: px added on every side of a core (before rounding outwards to ``align``).
        align: the window corners' multiple (the model's pad multiple).
        left_reach: ``None``, a number, or ``f(core) -> px``: how far left of a core pixel its match in
            the right image can lie (the window grows by it on the left).

    The cores are disjoint and cover the image exactly; every window contains its core.
    """
    th, tw = tile
    if th < 1 or tw < 1 or th % align or tw % align:
        raise ValueError(f"tile {tile} must be positive multiples of {align}")
    if halo < 0:
        raise ValueError(f"halo must be >= 0, got {halo}")
    tiles = []
    for cy0 in range(0, height, th):
        cy1 = min(height, cy0 + th)
        for cx0 in range(0, width, tw):
            cx1 = min(width, cx0 + tw)
            core = (cy0, cy1, cx0, cx1)
            extra = left_reach(core) if callable(left_reach) else (left_reach or 0)
            extra = max(0.0, float(extra))
            window = (max(0, _floor(cy0 - halo, align)), min(height, _ceil(cy1 + halo, align)),
                      max(0, _floor(cx0 - halo - extra, align)), min(width, _ceil(cx1 + halo, align)))
            tiles.append(Tile(core, window))
    return tiles


def tile_size_for(pixels: float, height: int, width: int, halo: int, align: int, extra: float) -> tuple[int, int]:
    """Largest core ``(th, tw)`` (multiples of ``align``) whose window fits in ``pixels`` px.

    A window is at most ``(th + 2 (halo + align)) x (tw + 2 (halo + align) + extra)`` px. Square-ish
    cores, unless the image is shorter than one: then full-height strips, as wide as fit.
    ``ValueError`` when not even an ``align x align`` core fits.
    """
    a = 2 * (halo + align)
    b = a + extra
    if (align + a) * (align + b) > pixels:
        raise ValueError(f"not even a {align}x{align} tile (window {align + a}x{int(align + b)} px) fits")
    c = (-(a + b) + math.sqrt((a - b) ** 2 + 4 * pixels)) / 2  # (c + a)(c + b) = pixels
    th = max(align, min(_floor(c, align), _ceil(height, align)))
    tw = max(align, min(_floor(pixels / (th + a) - b, align), _ceil(width, align)))
    return th, tw


class Tiled(nn.Module):
    """Predict with ``inner`` tile by tile (eval only); the result equals ``inner``'s up to the
    receptive field beyond the halo (module docstring).

    Args:
        inner: an :class:`~frsnet.models.frsnet.FRSNet` (one pass: tiles run the whole loop), or a
            :class:`~frsnet.models.passes.Seeded` / :class:`~frsnet.models.passes.TwoPass` around one
            (the seed on the whole image, tiles seeded at its ``init_scale``).
        tile: core size ``(th, tw)`` px (multiples of the model's pad multiple), or None to size it
            from ``window_pixels``.
        halo: px around each core (default :data:`DEFAULT_HALO`).
        window_pixels: the largest window (px) when ``tile`` is None.
        seed_factor: for a TwoPass, the down-scaling of the whole-image first pass (default its own);
            larger when the first pass alone would not fit (the wrapper's ``reduced_seed``: three passes
            or more then run their own passes on the reduced pair).

    Forward: ``left, right (B, 3, H, W)`` (uint8, or float in [0, 1]) → ``(B, 1, H, W)`` px.
    ``last_tiles`` holds the plan of the last call.
    """

    def __init__(self, inner: nn.Module, tile: tuple[int, int] | None = None, halo: int = DEFAULT_HALO,
                 window_pixels: float | None = None, seed_factor: float | None = None) -> None:
        super().__init__()
        if isinstance(inner, Seeded):
            self.model, self.init_scale = inner.model, inner.init_scale
        elif hasattr(inner, "reach") and hasattr(inner, "pad_multiple"):
            self.model, self.init_scale = inner, None
        else:
            raise ValueError(f"tiling needs an FRSNet or a seeded wrapper around one, got {type(inner).__name__}")
        if tile is None and window_pixels is None:
            raise ValueError("give a tile size or window_pixels")
        self.inner = inner
        self.align = int(self.model.pad_multiple)
        self.tile, self.halo, self.window_pixels = tile, int(halo), window_pixels
        self.seed_factor = seed_factor
        self.last_tiles: list[Tile] = []
        self.train(False)

    # ------------------------------------------------------------------ pieces
    def seed(self, left: Tensor, right: Tensor) -> Tensor | None:
        """Whole-image seed ``(B, 1, H, W)`` px (None for one pass)."""
        if not isinstance(self.inner, Seeded):
            return None
        if isinstance(self.inner, TwoPass) and self.seed_factor and self.seed_factor != self.inner.factor:
            return self.inner.reduced_seed(left, right, self.seed_factor)
        return self.inner.seed(left, right)

    def reach(self) -> float:
        """px by which a tile's result can exceed its seed (the whole range unseeded)."""
        if self.init_scale is None:
            return float(self.model.max_disparity)
        return max(0.0, self.model.reach(self.init_scale)[1])

    def plan(self, height: int, width: int, seed: Tensor | None) -> list[Tile]:
        reach = self.reach()
        if seed is None:
            left_reach = reach
            widest = reach
        else:
            s = seed[0, 0] if seed.shape[0] == 1 else seed.amax(dim=(0, 1))  # (H, W): largest over the batch

            def left_reach(core):
                y0, y1, x0, x1 = core
                return float(s[y0:y1, x0:x1].max()) + reach

            widest = float(s.max()) + reach
        try:
            tile = self.tile or tile_size_for(self.window_pixels, height, width, self.halo, self.align, widest)
        except ValueError as exc:  # the disparity search alone is wider than the budget allows
            raise memory.InsufficientMemoryError(
                f"a {width}x{height} prediction reaching {widest:.0f} px of disparity cannot be tiled in "
                f"{self.window_pixels / 1e6:.2f} Mpx windows: {exc}") from None
        return plan_tiles(height, width, tile, self.halo, self.align, left_reach)

    # ------------------------------------------------------------------ forward
    def forward_with_seed(self, left: Tensor, right: Tensor) -> tuple[Tensor, Tensor | None]:
        if self.training:
            raise RuntimeError("Tiled is an inference wrapper; train the wrapped model itself")
        b, _, h, w = left.shape
        seed = None
        if self.init_scale is not None:
            if left.dtype == torch.uint8 and not isinstance(self.inner, TwoPass):  # e.g. SGBM wants floats
                seed = self.seed(left.float() / 255.0, right.float() / 255.0).float()
            else:  # the first pass converts one view at a time
                seed = self.seed(left, right).float()
        self.last_tiles = self.plan(h, w, seed)
        out = torch.zeros(b, 1, h, w, dtype=torch.float32, device=left.device)
        for t in self.last_tiles:
            y0, y1, x0, x1 = t.window
            cy0, cy1, cx0, cx1 = t.core
            lw, rw = left[..., y0:y1, x0:x1], right[..., y0:y1, x0:x1]
            if seed is None:
                d = self.model(lw, rw)
            else:
                d = self.model(lw, rw, init_disp=seed[..., y0:y1, x0:x1], init_scale=self.init_scale)
            out[..., cy0:cy1, cx0:cx1] = d[..., cy0 - y0:cy1 - y0, cx0 - x0:cx1 - x0].float()
        return out, seed

    def forward(self, left: Tensor, right: Tensor) -> Tensor:
        return self.forward_with_seed(left, right)[0]


class Budgeted(nn.Module):
    """``inner`` on the whole image when its estimated memory fits ``budget`` bytes, else
    :class:`Tiled` with windows sized to the budget (a :class:`TiledPredictionNotice` says so).

    ``budget``: bytes for the network's working memory (the images and outputs already held are not
    counted). ``last_tiles``: the plan of the last call (empty when the image ran whole).
    Forward as ``inner``: ``left, right (B, 3, H, W)`` → ``(B, 1, H, W)`` px.
    """

    def __init__(self, inner: nn.Module, budget: int, halo: int = DEFAULT_HALO) -> None:
        super().__init__()
        self.inner, self.budget, self.halo = inner, int(budget), int(halo)
        self.last_tiles: list[Tile] = []
        self.last_message = ""
        self.train(False)

    def tiler(self, height: int, width: int) -> Tiled | None:
        """The :class:`Tiled` for a ``height x width`` prediction, or None when it fits whole."""
        if memory.model_bytes(height * width) <= self.budget:
            return None
        pixels = memory.pixels_for(self.budget)
        if pixels < memory.MIN_TILE_PIXELS:
            raise memory.InsufficientMemoryError(
                f"a {width}x{height} prediction cannot be tiled within {memory.gib(self.budget)}: the smallest "
                f"tile needs {memory.gib(memory.model_bytes(memory.MIN_TILE_PIXELS))}")
        factor = None
        if isinstance(self.inner, TwoPass):  # the first pass runs whole: shrink it further if need be
            factor = max(self.inner.factor, math.sqrt(height * width / max(pixels, 1.0)) * 1.05)
        return Tiled(self.inner, halo=self.halo, window_pixels=pixels, seed_factor=factor)

    def _run(self, left: Tensor, right: Tensor, with_seed: bool):
        h, w = left.shape[-2:]
        tiler = self.tiler(h, w)
        self.last_tiles, self.last_message = [], ""
        if tiler is None:
            if not with_seed:
                return self.inner(left, right)
            fn = getattr(self.inner, "forward_with_seed", None)
            return fn(left, right) if fn is not None else (self.inner(left, right), None)
        out = tiler.forward_with_seed(left, right)
        self.last_tiles = tiler.last_tiles
        th = max(t.core[1] - t.core[0] for t in self.last_tiles)
        tw = max(t.core[3] - t.core[2] for t in self.last_tiles)
        extra = f", first pass at 1/{tiler.seed_factor:.2g}" if tiler.seed_factor else ""
        self.last_message = (f"a {w}x{h} prediction needs about {memory.gib(memory.model_bytes(h * w))} whole, "
                             f"over the {memory.gib(self.budget)} budget: predicting in {len(self.last_tiles)} "
                             f"tiles of up to {tw}x{th} px (halo {self.halo} px){extra}")
        warnings.warn(self.last_message, TiledPredictionNotice, stacklevel=3)
        return out if with_seed else out[0]

    def forward_with_seed(self, left: Tensor, right: Tensor):
        return self._run(left, right, with_seed=True)

    def forward(self, left: Tensor, right: Tensor) -> Tensor:
        return self._run(left, right, with_seed=False)

def gradient_extent(model: nn.Module, size: tuple[int, int], seed: float | None = None,
                    init_scale: int | None = None, generator: torch.Generator | None = None,
                    masses=(0.99, 0.9999)) -> dict:
    """How far one output pixel of ``model`` reaches into its inputs, measured by autograd.

    The centre pixel's disparity on a random ``size`` pair (seeded with the constant ``seed`` px at
    ``init_scale`` if given) is back-propagated to both images. Returns ``{"rows": (up, down),
    "cols": (left, right)}``: the extent (px) of the non-zero gradient, and for each of ``masses``
    ``{"rows@q": r, "cols@q": c}``: the half-widths holding that share of the gradient's magnitude.
    """
    h, w = size
    left = torch.rand(1, 3, h, w, generator=generator).requires_grad_(True)
    right = torch.rand(1, 3, h, w, generator=generator).requires_grad_(True)
    kwargs = {}
    if seed is not None:
        kwargs = {"init_disp": torch.full((1, 1, h, w), float(seed)), "init_scale": init_scale}
    with torch.enable_grad():
        out = model(left, right, **kwargs)
        cy, cx = h // 2, w // 2
        out[0, 0, cy, cx].backward()
    g = (left.grad.abs().sum(1)[0] + right.grad.abs().sum(1)[0]).double()
    rows, cols = g.sum(1), g.sum(0)
    nzr, nzc = rows.nonzero().flatten(), cols.nonzero().flatten()
    res = {"rows": (cy - int(nzr.min()), int(nzr.max()) - cy), "cols": (cx - int(nzc.min()), int(nzc.max()) - cx)}
    for q in masses:
        for name, prof, c in (("rows", rows, cy), ("cols", cols, cx)):
            total = float(prof.sum())
            r = next(r for r in range(max(prof.numel(), 1)) if float(prof[max(0, c - r):c + r + 1].sum()) >= q * total)
            res[f"{name}@{q}"] = r
    return res

