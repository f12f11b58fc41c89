"""Multi-scale smooth-L1 loss over valid ground truth (paper §3.7, Eq. 5-7).

Every training-time :class:`~frsnet.models.frsnet.Prediction` is supervised at its own resolution:
the full-resolution ground truth ``(B, 1, H, W)`` (px) is brought to the prediction's grid of
``ceil(H/f) x ceil(W/f)`` cells, cell ``(i, j)`` covering input pixels ``[i*f, (i+1)*f) x
[j*f, (j+1)*f)`` (the model pads bottom/right, so the last cell may be partly outside the image),
and its values are divided by ``f`` (disparity in pixels of that scale).

Two ways of resizing (``gt_resize``):

* ``"nearest"`` (sparse maps, e.g. KITTI LiDAR): each cell takes the ground truth at the centre of
  its in-image part, valid only where that pixel is valid. Averaging sparse points would mix
  values across depth edges and invent values where there are none.
* ``"area"`` (dense maps): each cell takes the mean of the *valid* pixels inside it; a cell is
  valid if at least one of its pixels is.
* ``"auto"``: ``"nearest"`` when fewer than :data:`DENSE_FRACTION` of the batch's pixels are valid.

Smooth L1: ``l(x) = 0.5 x^2`` for ``|x| < 1``, ``|x| - 0.5`` otherwise (``torch``'s ``smooth_l1``
with ``beta = 1``). The paper prints the quadratic branch as ``x * 0.5``; that is discontinuous at
1 and is read as the usual Huber form, which is what every implementation uses. ``beta`` (px of
each scale, default 1 as in the paper) moves the transition: a smaller one keeps a constant pull on
sub-pixel errors (the quadratic branch's gradient fades as the error does; at 1/3 it covers every
full-size error below 3 px).

Valid ground truth: ``valid & (0 < gt < max_disp)`` at full resolution, ``max_disp`` in px of the
input (the model's ``max_disparity`` by default). Each prediction's loss is the mean over its valid
cells (all images of the batch pooled); the total is ``sum_i w_i * L_i`` (Eq. 7).

Default weights (:func:`default_weight`), by prediction tag (``Prediction.tag``):

=====================================  ======  ==========================================
prediction                              weight  why
=====================================  ======  ==========================================
finest iCFR scale, intermediate levels  0.2,    paper: ``[0.2, 0.4, 0.6, 1.0]`` for the finest
(``head@3/l4``, ``head@3/l2``)          0.4     scale's two intermediate levels, its output
finest iCFR output (``head@3``)         0.6     and the final refinement output
final output (``refine@1``)             1.0
1/2 refinement (``refine@2``)           0.8     between its input (0.6) and output (1.0)
coarser iCFR outputs (``head@24`` ...)  0.1     weak deep supervision keeps the coarse heads
coarser intermediate levels             0.05    from drifting; small so the paper's four
                                                dominate the total
guided up-sampler outputs (``up@6`` …)  0.1     direct supervision of the convex weights
                                                (``upsample="guided"`` only), before the
                                                head at that scale corrects them
=====================================  ======  ==========================================

Depth edges (``edge_weight``, off by default): pixels within ``edge_radius`` px (a square
neighbourhood, px of the ground truth given) of a ground-truth depth edge — a jump of more than
``edge_jump`` px to the right or lower valid neighbour — weigh ``1 + edge_weight``, the rest 1; a
prediction's cell weighs as its most-weighted pixel, and each loss becomes the weighted mean
``sum(w l) / sum(w)`` over its valid cells (so its scale stays that of a mean). On the real pairs the
network's errors concentrate 3-20 px from depth edges (docs/model-card.md, session 12).

Distribution term (``ce_weight``, off by default): the heads' residuals are soft-argmins over a few
hypotheses, and an L1 loss on their mean pulls every score along the hypothesis axis at once (at
initialisation, with uniform scores, its gradient is linear in the hypothesis), so the features are
slow to learn to *match*. For each head output that carries its ``scores`` (logits ``(B, D, h, w)``),
the ground-truth residual ``t = gt_s - prior`` (px of that grid) is spread over its two nearest
hypotheses (``(1 - a)`` on ``floor``, ``a`` on the next; Zhang et al.'s and ACVNet's sub-pixel
"two-hot" target) and the cross-entropy ``-sum_k q_k log softmax(scores)_k`` is averaged over the valid
cells whose ``t`` lies within the hypotheses. It adds ``ce_weight * w_i * CE_i`` to the total, ``w_i``
the output's own weight, and logs as ``ce:<tag>``.

With ``n`` intermediate levels at the finest scale the weights are ``0.6 * k / (n + 1)``,
``k = 1 .. n`` coarse to fine (0.2, 0.4 for the paper's two).
"""
from __future__ import annotations

import re
from collections.abc import Mapping, Sequence

import torch
import torch.nn.functional as F
from torch import Tensor

GT_RESIZE_MODES = ("auto", "nearest", "area")
DENSE_FRACTION = 0.5
"""``"auto"`` treats a batch with at least this fraction of valid pixels as dense."""

COARSE_OUTPUT_WEIGHT = 0.1
COARSE_LEVEL_WEIGHT = 0.05
UPSAMPLE_WEIGHT = 0.1
HALF_REFINE_WEIGHT = 0.8
FINAL_WEIGHT = 1.0
FINEST_OUTPUT_WEIGHT = 0.6

_TAG = re.compile(r"^head@(\d+)(?:/l(\d+))?$")


def smooth_l1(x: Tensor, beta: float = 1.0) -> Tensor:
    """Element-wise ``0.5 x^2 / beta`` if ``|x| < beta`` else ``|x| - 0.5 beta`` (Huber; ``beta = 0``: L1)."""
    return F.smooth_l1_loss(x, torch.zeros_like(x), reduction="none", beta=float(beta))


def valid_mask(gt: Tensor, valid: Tensor | None, max_disp: float | None) -> Tensor:
    """``(B, 1, H, W)`` bool: ``valid & finite & 0 < gt < max_disp``."""
    m = torch.isfinite(gt) & (gt > 0)
    if max_disp is not None:
        m = m & (gt < max_disp)
    if valid is not None:
        if valid.shape != gt.shape:
            raise ValueError(f"valid mask shape {tuple(valid.shape)} differs from gt shape {tuple(gt.shape)}")
        m = m & valid.bool()
    return m


def resize_ground_truth(gt: Tensor, mask: Tensor, factor: int, mode: str = "area") -> tuple[Tensor, Tensor]:
    """Ground truth on the grid of a prediction at down-sampling ``factor``.

    Args:
        gt: ``(B, 1, H, W)`` disparity in px of the input resolution.
        mask: ``(B, 1, H, W)`` bool, True where ``gt`` is usable.
        factor: integer down-sampling factor ``f >= 1``.
        mode: ``"nearest"`` (sparse) or ``"area"`` (dense), see the module doc.

    Returns:
        ``(gt_s, mask_s)``: ``(B, 1, ceil(H/f), ceil(W/f))`` float32 disparity in px **of that scale**
        (divided by ``f``, 0 where invalid) and its bool mask.
    """
    if gt.dim() != 4 or gt.shape[1] != 1:
        raise ValueError(f"gt must be (B, 1, H, W), got {tuple(gt.shape)}")
    if mask.shape != gt.shape:
        raise ValueError(f"mask shape {tuple(mask.shape)} differs from gt shape {tuple(gt.shape)}")
    f = int(factor)
    if f != factor or f < 1:
        raise ValueError(f"factor must be a positive integer, got {factor}")
    if mode not in ("nearest", "area"):
        raise ValueError(f"gt resize mode must be 'nearest' or 'area', got {mode!r}")
    gt = gt.float()
    mask = mask.bool()
    if f == 1:
        return torch.where(mask, gt, torch.zeros_like(gt)), mask
    h, w = gt.shape[-2:]
    hs, ws = -(-h // f), -(-w // f)
    if mode == "nearest":
        # centre of each cell's in-image part
        ys = torch.arange(hs, device=gt.device) * f
        xs = torch.arange(ws, device=gt.device) * f
        ys = (ys + torch.clamp(ys + f, max=h) - 1) // 2
        xs = (xs + torch.clamp(xs + f, max=w) - 1) // 2
        g = gt[:, :, ys][:, :, :, xs]
        m = mask[:, :, ys][:, :, :, xs]
        return torch.where(m, g / f, torch.zeros_like(g)), m
    pad = (0, ws * f - w, 0, hs * f - h)
    mf = F.pad(mask.float(), pad)
    gv = F.pad(torch.where(mask, gt, torch.zeros_like(gt)), pad)
    total = F.avg_pool2d(gv, f, f) * (f * f)
    count = F.avg_pool2d(mf, f, f) * (f * f)
    m = count > 0.5
    g = torch.where(m, total / count.clamp(min=1.0), torch.zeros_like(total)) / f
    return g, m


def edge_weights(gt: Tensor, mask: Tensor, edge_weight: float, radius: int, jump: float = 2.0) -> Tensor:
    """``(B, 1, H, W)`` float pixel weights: ``1 + edge_weight`` within ``radius`` px (square) of a depth
    edge of ``gt`` (``|gt(x) - gt(x')| > jump`` for the right or lower neighbour ``x'``, both in ``mask``),
    1 elsewhere."""
    g, m = gt.float(), mask.bool()
    edge = torch.zeros_like(m)
    dx = ((g[..., :, 1:] - g[..., :, :-1]).abs() > jump) & m[..., :, 1:] & m[..., :, :-1]
    dy = ((g[..., 1:, :] - g[..., :-1, :]).abs() > jump) & m[..., 1:, :] & m[..., :-1, :]
    edge[..., :, :-1] |= dx
    edge[..., :, 1:] |= dx
    edge[..., :-1, :] |= dy
    edge[..., 1:, :] |= dy
    r = int(radius)
    near = F.max_pool2d(edge.float(), 2 * r + 1, 1, r) if r > 0 else edge.float()
    return 1.0 + float(edge_weight) * near


def default_weight(tag: str, kind: str, factor: int, finest_scale: int, finest_levels: Sequence[int] = ()) -> float:
    """Default weight of one prediction (table in the module doc).

    ``finest_levels``: the intermediate level factors of the finest iCFR scale, coarse first, e.g.
    ``(4, 2)``, used to place the paper's 0.2 / 0.4.
    """
    if kind == "refine":
        return FINAL_WEIGHT if factor == 1 else HALF_REFINE_WEIGHT
    if kind == "head_final":
        return FINEST_OUTPUT_WEIGHT
    if kind == "up":
        return UPSAMPLE_WEIGHT
    m = _TAG.match(tag)
    scale = int(m.group(1)) if m else None
    level = int(m.group(2)) if m and m.group(2) else None
    if scale == finest_scale and level is not None:
        levels = sorted(finest_levels, reverse=True) or [level]
        k = levels.index(level) + 1 if level in levels else len(levels)
        return FINEST_OUTPUT_WEIGHT * k / (len(levels) + 1)
    return COARSE_LEVEL_WEIGHT if level is not None else COARSE_OUTPUT_WEIGHT


def prediction_weights(preds, overrides: Mapping[str, float] | None = None,
                       allow_missing: bool = False) -> dict[str, float]:
    """``{tag: weight}`` for a list of predictions: defaults, then ``overrides`` (by tag) win.

    Raises ``ValueError`` for an override naming a tag the model does not produce, unless
    ``allow_missing`` (a seeded forward skips the coarser heads; their overrides then do not apply).
    """
    tags = [p.tag for p in preds]
    heads = [_TAG.match(p.tag) for p in preds if p.kind in ("head", "head_final")]
    scales = [int(m.group(1)) for m in heads if m]
    finest = min(scales) if scales else None
    levels = [int(m.group(2)) for m in heads if m and m.group(2) and int(m.group(1)) == finest]
    out = {p.tag: default_weight(p.tag, p.kind, p.factor, finest, levels) for p in preds}
    for tag, wgt in (overrides or {}).items():
        if tag not in out:
            if allow_missing:
                continue
            raise ValueError(f"loss weight for unknown prediction {tag!r}; the model predicts {tags}")
        out[tag] = float(wgt)
    return out


def two_hot(target: Tensor, offsets: Tensor) -> tuple[Tensor, Tensor]:
    """Sub-pixel target over evenly spaced hypotheses.

    Args:
        target: ``(B, 1, h, w)`` values, px of the hypotheses' grid.
        offsets: ``(D,)`` hypotheses, ascending, spaced 1 px apart.

    Returns:
        ``(q, inside)``: ``(B, D, h, w)`` weights (``1 - a`` on the hypothesis at or below ``target``,
        ``a`` on the next, zero elsewhere; zero everywhere outside) and the ``(B, 1, h, w)`` bool mask of
        targets within ``[offsets[0], offsets[-1]]``.
    """
    lo, hi = float(offsets[0]), float(offsets[-1])
    inside = (target >= lo) & (target <= hi)
    pos = target.clamp(lo, hi) - lo  # fractional index
    k = pos.floor().clamp(max=max(offsets.numel() - 2, 0))
    a = pos - k
    q = target.new_zeros(target.shape[0], offsets.numel(), *target.shape[-2:])
    q.scatter_(1, k.long(), 1.0 - a)
    if offsets.numel() > 1:
        q.scatter_add_(1, k.long() + 1, a)
    return q * inside, inside


def distribution_loss(scores: Tensor, offsets: Tensor, target: Tensor, mask: Tensor) -> Tensor:
    """Mean cross-entropy between ``softmax(scores)`` and :func:`two_hot` ``(target)`` over the cells of
    ``mask`` whose target is within the hypotheses (a zero that keeps the graph if there are none).

    ``scores`` ``(B, D, h, w)`` logits; ``offsets`` ``(D,)`` px; ``target``, ``mask`` ``(B, 1, h, w)``.
    """
    q, inside = two_hot(target.float(), offsets.float())
    m = mask & inside
    n = m.sum()
    if n.item() == 0:
        return scores.sum() * 0.0
    ce = -(q * torch.log_softmax(scores.float(), dim=1)).sum(dim=1, keepdim=True)
    return (ce * m).sum() / n


class MultiScaleLoss(torch.nn.Module):
    """Weighted sum of per-prediction smooth-L1 losses (paper Eq. 7).

    Args:
        weights: ``{tag: weight}`` overrides of :func:`default_weight`.
        max_disp: px at full resolution; ground truth at or above it is ignored (None: no bound).
        gt_resize: ``"auto"`` | ``"nearest"`` | ``"area"``.
        beta: the Huber transition, px of each prediction's scale (1 = the paper; 0 = L1).
        edge_weight: extra weight of pixels near ground-truth depth edges (0 = off, the paper);
        edge_radius: how near, px of the ground truth (see the module doc).
        ce_weight: the distribution term's multiplier (0 = off, the paper; see the module doc).
    """

    def __init__(self, weights: Mapping[str, float] | None = None, max_disp: float | None = None,
                 gt_resize: str = "auto", beta: float = 1.0, edge_weight: float = 0.0,
                 edge_radius: int = 8, ce_weight: float = 0.0) -> None:
        super().__init__()
        if not ce_weight >= 0:
            raise ValueError(f"loss ce_weight must be >= 0, got {ce_weight}")
        self.ce_weight = float(ce_weight)
        if not edge_weight >= 0:
            raise ValueError(f"loss edge_weight must be >= 0, got {edge_weight}")
        if int(edge_radius) != edge_radius or edge_radius < 0:
            raise ValueError(f"loss edge_radius must be an integer >= 0, got {edge_radius}")
        self.edge_weight, self.edge_radius = float(edge_weight), int(edge_radius)
        if gt_resize not in GT_RESIZE_MODES:
            raise ValueError(f"gt_resize must be one of {GT_RESIZE_MODES}, got {gt_resize!r}")
        if not beta >= 0:  # NaN fails too
            raise ValueError(f"loss beta must be >= 0, got {beta}")
        self.beta = float(beta)
        self.weights = dict(weights or {})
        self.max_disp = max_disp
        self.gt_resize = gt_resize

    def resize_mode(self, mask: Tensor) -> str:
        """``gt_resize`` for a batch whose usable ground truth is ``mask``: ``"auto"`` resolved by
        :data:`DENSE_FRACTION`."""
        if self.gt_resize != "auto":
            return self.gt_resize
        return "area" if mask.float().mean().item() >= DENSE_FRACTION else "nearest"

    def forward(self, preds, gt: Tensor, valid: Tensor | None = None,
                allow_missing: bool = False) -> tuple[Tensor, dict[str, float]]:
        """``preds``: list of Prediction; ``gt``: ``(B, 1, H, W)`` px; ``valid``: bool like ``gt``;
        ``allow_missing``: weight overrides for predictions that are absent are ignored (seeded batches).

        Returns ``(total, {tag: unweighted loss})`` (the dict holds Python floats, for logging).
        """
        if not preds:
            raise ValueError("no predictions to supervise")
        mask = valid_mask(gt, valid, self.max_disp)
        mode = self.resize_mode(mask)
        weights = prediction_weights(preds, self.weights, allow_missing)
        total = gt.new_zeros((), dtype=torch.float32)
        parts: dict[str, float] = {}
        wmap = edge_weights(gt, mask, self.edge_weight, self.edge_radius) if self.edge_weight > 0 else None
        for p in preds:
            g, m = resize_ground_truth(gt, mask, p.factor, mode)
            d = p.disp.float()
            if d.shape != g.shape:
                raise ValueError(f"prediction {p.tag} has shape {tuple(d.shape)}, expected {tuple(g.shape)} "
                                 f"for ground truth {tuple(gt.shape)} at factor {p.factor}")
            n = m.sum()
            if n.item() == 0:
                term = d.sum() * 0.0  # keeps every parameter in the graph (DDP needs a gradient for each)
            elif wmap is not None:
                w = wmap if p.factor == 1 else F.max_pool2d(wmap, p.factor, p.factor, ceil_mode=True)
                w = w * m
                term = (smooth_l1(d - g, self.beta) * w).sum() / w.sum()
            else:
                term = (smooth_l1(d - g, self.beta) * m).sum() / n
            parts[p.tag] = float(term.detach())
            total = total + weights[p.tag] * term
            if self.ce_weight > 0 and p.scores is not None:
                ce = distribution_loss(p.scores, p.offsets, g - p.prior.detach(), m)
                parts[f"ce:{p.tag}"] = float(ce.detach())
                total = total + self.ce_weight * weights[p.tag] * ce
        return total, parts
