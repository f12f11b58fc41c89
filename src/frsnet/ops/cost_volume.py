"""Cost volumes over a set of integer disparity hypotheses.

The iCFR heads (paper §3.2.1) use a *symmetric* volume whose hypotheses are
``d ∈ {−D/2, …, D/2 − 1}`` (index ``D/2`` is zero displacement; one candidate is
dropped on the negative side so that ``D`` stays even). The classic volume
``d ∈ {0, …, D − 1}`` is kept for the ablation.

Convention: the right view is sampled at ``x − d`` (a left pixel at ``x`` matches
the right pixel at ``x − d``). Positions that fall outside the right image
contribute zero.
"""
from __future__ import annotations

import torch
from torch import Tensor

from frsnet.ops.layout import is_channels_last, records_grad


def hypotheses(num: int, symmetric: bool = True, device=None, dtype=torch.float32) -> Tensor:
    """Disparity hypotheses of a volume with ``num`` candidates, shape ``(num,)``, in pixels."""
    if num < 1:
        raise ValueError(f"a cost volume needs at least one hypothesis, got {num}")
    start = -(num // 2) if symmetric else 0
    return torch.arange(start, start + num, device=device, dtype=dtype)


def _offsets(num: int, symmetric: bool) -> range:
    """The hypotheses of :func:`hypotheses` as Python ints (no tensor: traceable by torch.export)."""
    if num < 1:
        raise ValueError(f"a cost volume needs at least one hypothesis, got {num}")
    start = -(num // 2) if symmetric else 0
    return range(start, start + num)


def _check_pair(left: Tensor, right: Tensor) -> None:
    if left.dim() != 4 or left.shape != right.shape:
        raise ValueError(
            f"left and right features must both be (B, C, H, W) of one shape, got "
            f"{tuple(left.shape)} and {tuple(right.shape)}"
        )


def _shift_right(right: Tensor, d: int) -> Tensor:
    """``out[..., x] = right[..., x − d]`` with zeros where ``x − d`` is outside."""
    w = right.shape[-1]
    if d == 0:
        return right
    out = right.new_zeros(right.shape)
    if abs(d) >= w:
        return out
    if d > 0:
        out[..., d:] = right[..., : w - d]
    else:
        out[..., : w + d] = right[..., -d:]
    return out


def correlation_volume(left: Tensor, right: Tensor, num: int, symmetric: bool = True) -> Tensor:
    """Correlation (similarity) volume.

    Args:
        left: ``(B, C, H, W)`` left features.
        right: ``(B, C, H, W)`` right features (already warped by the prior disparity in iCFR).
        num: number of hypotheses ``D``.
        symmetric: hypotheses ``−D/2 … D/2−1`` if True, else ``0 … D−1``.

    Returns:
        ``(B, D, H, W)``: ``vol[:, i, y, x] = mean_c left[:, c, y, x] · right[:, c, y, x − d_i]``
        (0 where ``x − d_i`` is outside the image), in the memory layout of ``left``.

    With gradients, the backward is written out (:class:`_Correlation`): autograd's own, through the
    per-hypothesis products, slices and means, took 3-7x as long (docs/training.md, "Layouts that match").
    """
    _check_pair(left, right)
    if records_grad(left, right):
        return _Correlation.apply(left, right, num, symmetric)
    return _correlation(left, right, num, symmetric)


def _correlation(left: Tensor, right: Tensor, num: int, symmetric: bool) -> Tensor:
    b, c, h, w = left.shape
    if is_channels_last(left):
        # In the layout of the features (channels_last training and bf16 inference): a volume in
        # the other layout made every later elementwise op mix layouts (frsnet/ops/layout.py).
        vol = left.new_zeros(b, h, w, num).permute(0, 3, 1, 2)
    else:
        vol = left.new_zeros(b, num, h, w)
    for i, d in enumerate(_offsets(num, symmetric)):
        if abs(d) >= w:
            continue
        # Slice instead of shifting a copy: only the overlapping columns are computed.
        if d >= 0:
            vol[:, i, :, d:] = (left[..., d:] * right[..., : w - d]).mean(dim=1)
        else:
            vol[:, i, :, : w + d] = (left[..., : w + d] * right[..., -d:]).mean(dim=1)
    return vol


class _Correlation(torch.autograd.Function):
    """:func:`correlation_volume` with its backward written out: for hypothesis ``d``,
    ``∂L/∂left[c, x] += g_d[x] · right[c, x − d] / C`` and ``∂L/∂right[c, x − d] += g_d[x] · left[c, x] / C``
    over the columns where ``x − d`` is inside; the gradients come back in the inputs' layouts."""

    @staticmethod
    def forward(ctx, left: Tensor, right: Tensor, num: int, symmetric: bool) -> Tensor:
        ctx.save_for_backward(left, right)
        ctx.offsets = _offsets(num, symmetric)
        return _correlation(left, right, num, symmetric)

    @staticmethod
    def backward(ctx, grad: Tensor):
        left, right = ctx.saved_tensors
        c, w = left.shape[1], left.shape[-1]
        g = grad / c
        gl = torch.zeros_like(left) if ctx.needs_input_grad[0] else None
        gr = torch.zeros_like(right) if ctx.needs_input_grad[1] else None
        for i, d in enumerate(ctx.offsets):
            if abs(d) >= w:
                continue
            gi = g[:, i:i + 1]
            # columns of left (x) and of right (x - d) that meet
            lc, rc = (slice(d, None), slice(None, w - d)) if d >= 0 else (slice(None, w + d), slice(-d, None))
            if gl is not None:
                gl[..., lc].addcmul_(gi[..., lc], right[..., rc])
            if gr is not None:
                gr[..., rc].addcmul_(gi[..., lc], left[..., lc])
        return gl, gr, None, None


def concat_volume(left: Tensor, right: Tensor, num: int, symmetric: bool = True) -> Tensor:
    """Concatenation volume (GC-Net / GANet style).

    Args:
        left, right: ``(B, C, H, W)`` features.

    Returns:
        ``(B, 2C, D, H, W)``: channels ``[:C]`` hold ``left`` and ``[C:]`` hold
        ``right[..., x − d_i]``; both halves are zero where ``x − d_i`` is outside.
    """
    _check_pair(left, right)
    b, c, h, w = left.shape
    cols = torch.arange(w, device=left.device)
    vols = []
    for d in _offsets(num, symmetric):
        valid = ((cols - d >= 0) & (cols - d < w)).to(left.dtype).view(1, 1, 1, w)
        vols.append(torch.cat([left * valid, _shift_right(right, d)], dim=1))
    return torch.stack(vols, dim=2)
