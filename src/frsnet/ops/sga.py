"""Semi-global guided aggregation (SGA, GANet; paper §3.5).

For each of four scan directions ``r`` (down, up, right, left) and every channel ``c``::

    C_r(p, d) = w0·C(p, d) + w1·C_r(p−r, d) + w2·C_r(p−r, d−1) + w3·C_r(p−r, d+1)
              + w4·max_i C_r(p−r, i)

with ``w0 … w4`` per pixel and channel, shared over ``d``, L1-normalised over the five terms
(``w / Σ|w|``). A neighbour that does not exist (the first row/column of the scan, ``d−1 < 0``,
``d+1 > D−1``) is replaced by ``C(p, d)``. The output is the element-wise max over the four
directions.

Layouts:
    volume: ``(B, C, D, H, W)`` cost/feature volume (any units; SGA is linear + max).
    weights: ``(B, 4, 5, C, H, W)`` — direction (down, up, right, left), term (w0 … w4 above),
        channel, pixel. A guidance conv with ``20·C`` output channels ``(B, 20C, H, W)`` is
        ``.view(B, 4, 5, C, H, W)`` of this layout (:func:`weights_from_guidance`).
    "down" scans top → bottom (``p − r`` is the pixel above), "up" bottom → top, "right"
    left → right (``p − r`` is the pixel on the left), "left" right → left.

Implementation: pure PyTorch. The recursion is sequential along the scan axis only; each step
updates a whole row (or column) of all batch items, channels and disparities at once, and the
two opposite directions of an axis run in one scan (one of them flipped), so a layer costs
``H + W`` Python steps of 5 fused kernels each. The part of each step that does not depend on the
previous row (``w0·C`` and the boundary replacements) is computed for the whole volume before the
scan. The backward is written by hand (:class:`_SGAFunction`): it stores the four direction
states (4 volumes) instead of the per-step graph autograd would keep, and runs the transposed
recursion in reverse; the weight gradients are then computed for the whole volume at once.
"""
from __future__ import annotations

import torch
from torch import Tensor, nn

#: Order of the directions in the weights' dim 1.
DIRECTIONS = ("down", "up", "right", "left")

_EPS = 1e-8


def normalize_sga_weights(weights: Tensor) -> Tensor:
    """L1-normalise ``(B, 4, 5, C, H, W)`` weights over the five terms (dim 2): ``w / Σ|w|``."""
    return weights / weights.abs().sum(dim=2, keepdim=True).clamp_min(_EPS)


def weights_from_guidance(guidance: Tensor, channels: int) -> Tensor:
    """Reshape a guidance map ``(B, 20·C, H, W)`` to SGA weights ``(B, 4, 5, C, H, W)``."""
    if guidance.dim() != 4 or guidance.shape[1] != 20 * channels:
        raise ValueError(
            f"SGA guidance must be (B, 20*C={20 * channels}, H, W), got {tuple(guidance.shape)}"
        )
    b, _, h, w = guidance.shape
    return guidance.view(b, 4, 5, channels, h, w)


def _check(volume: Tensor, weights: Tensor) -> None:
    if volume.dim() != 5:
        raise ValueError(f"SGA volume must be (B, C, D, H, W), got {tuple(volume.shape)}")
    b, c, _, h, w = volume.shape
    if tuple(weights.shape) != (b, 4, 5, c, h, w):
        raise ValueError(
            f"SGA weights must be (B, 4, 5, C, H, W) = {(b, 4, 5, c, h, w)} for a volume "
            f"{tuple(volume.shape)}, got {tuple(weights.shape)}"
        )


# ---------------------------------------------------------------------------------------------
# One scan in "scan layout": x (L, N, C, D, X), weights (5, L, N, C, 1, X); L is the scan axis,
# N stacks batch items of one or two directions, X is the other spatial axis.


def _scan_forward(x: Tensor, w: Tensor) -> Tensor:
    """States ``S (L, N, C, D, X)`` of the recursion, returned as the inner part of a buffer
    padded by one zero on each side of D (so ``d ± 1`` are plain slices)."""
    length, n, c, d, xs = x.shape
    buf = x.new_zeros(length, n, c, d + 2, xs)
    s = buf[:, :, :, 1:-1]
    # Terms that do not depend on the previous row: w0·C, and d−1 / d+1 replaced by C at the ends.
    s.copy_(x)
    s.mul_(w[0])
    s[:, :, :, :1] += w[2] * x[:, :, :, :1]
    s[:, :, :, -1:] += w[3] * x[:, :, :, -1:]
    s[0] = w[:, 0].sum(0) * x[0]  # first row: every neighbour replaced by C(p, d)
    w1, w2, w3, w4 = w[1], w[2], w[3], w[4]
    for t in range(1, length):
        prev = buf[t - 1]
        pc = prev[:, :, 1:-1]
        dst = s[t]
        dst.addcmul_(w1[t], pc)
        dst.addcmul_(w2[t], prev[:, :, :-2])  # C_r(p−r, d−1); zero pad at d = 0 (handled above)
        dst.addcmul_(w3[t], prev[:, :, 2:])   # C_r(p−r, d+1)
        dst.addcmul_(w4[t], pc.amax(dim=2, keepdim=True))
    return s


def _scan_backward(gout: Tensor, x: Tensor, w: Tensor, s: Tensor) -> tuple[Tensor, Tensor]:
    """Gradients ``(dx, dw)`` of one scan given ``dL/dS`` from the output (``gout``)."""
    length, n, c, d, xs = x.shape
    gbuf = x.new_zeros(length, n, c, d + 2, xs)
    g = gbuf[:, :, :, 1:-1]
    g.copy_(gout)
    arg = s.argmax(dim=3, keepdim=True)  # (L, N, C, 1, X): where the max term came from
    w1, w2, w3, w4 = w[1], w[2], w[3], w[4]
    # Transposed recursion: S_t depends on S_{t−1}, so dL/dS_{t−1} += A_tᵀ dL/dS_t.
    for t in range(length - 1, 0, -1):
        gt = gbuf[t]
        gc = gt[:, :, 1:-1]
        dst = g[t - 1]
        dst.addcmul_(w1[t], gc)
        dst.addcmul_(w2[t], gt[:, :, 2:])   # S_t(d+1) used S_{t−1}(d) through w2
        dst.addcmul_(w3[t], gt[:, :, :-2])  # S_t(d−1) used S_{t−1}(d) through w3
        dst.scatter_add_(2, arg[t - 1], gc.sum(dim=2, keepdim=True) * w4[t])
    # Everything else is local given the total gradient g: whole-volume ops.
    gx = g * x
    dw = x.new_empty(5, length, n, c, 1, xs)
    dw[0, 1:] = gx[1:].sum(3, keepdim=True)
    dw[1, 1:] = (g[1:] * s[:-1]).sum(3, keepdim=True)
    dw[2, 1:] = (g[1:, :, :, 1:] * s[:-1, :, :, :-1]).sum(3, keepdim=True) + gx[1:, :, :, :1]
    dw[3, 1:] = (g[1:, :, :, :-1] * s[:-1, :, :, 1:]).sum(3, keepdim=True) + gx[1:, :, :, -1:]
    dw[4, 1:] = g[1:].sum(3, keepdim=True) * s[:-1].amax(3, keepdim=True)
    dw[:, 0] = gx[0].sum(2, keepdim=True)
    dx = g * w[0]
    dx[:, :, :, :1] += g[:, :, :, :1] * w[2]
    dx[:, :, :, -1:] += g[:, :, :, -1:] * w[3]
    dx[0] = g[0] * w[:, 0].sum(0)
    return dx, dw


# ---------------------------------------------------------------------------------------------
# Layout changes between (B, C, D, H, W) and the two scan layouts.


def _to_vertical(volume: Tensor, weights: Tensor) -> tuple[Tensor, Tensor]:
    """Down and up (flipped) stacked: x (H, 2B, C, D, W), w (5, H, 2B, C, 1, W)."""
    xv = volume.permute(3, 0, 1, 2, 4)
    x = torch.cat([xv, xv.flip(0)], dim=1)
    wd = weights[:, 0].permute(1, 3, 0, 2, 4)
    wu = weights[:, 1].permute(1, 3, 0, 2, 4).flip(1)
    return x, torch.cat([wd, wu], dim=2).unsqueeze(4)


def _to_horizontal(volume: Tensor, weights: Tensor) -> tuple[Tensor, Tensor]:
    """Right and left (flipped) stacked: x (W, 2B, C, D, H), w (5, W, 2B, C, 1, H)."""
    xh = volume.permute(4, 0, 1, 2, 3)
    x = torch.cat([xh, xh.flip(0)], dim=1)
    wr = weights[:, 2].permute(1, 4, 0, 2, 3)
    wl = weights[:, 3].permute(1, 4, 0, 2, 3).flip(1)
    return x, torch.cat([wr, wl], dim=2).unsqueeze(4)


def _from_vertical(sv: Tensor, b: int) -> tuple[Tensor, Tensor]:
    """(H, 2B, C, D, W) → down, up as (B, C, D, H, W) views."""
    return sv[:, :b].permute(1, 2, 3, 0, 4), sv[:, b:].flip(0).permute(1, 2, 3, 0, 4)


def _from_horizontal(sh: Tensor, b: int) -> tuple[Tensor, Tensor]:
    """(W, 2B, C, D, H) → right, left as (B, C, D, H, W) views."""
    return sh[:, :b].permute(1, 2, 3, 4, 0), sh[:, b:].flip(0).permute(1, 2, 3, 4, 0)


def _dw_from_vertical(dw: Tensor, b: int) -> tuple[Tensor, Tensor]:
    """(5, H, 2B, C, 1, W) → d(weights[:, 0]), d(weights[:, 1]) as (B, 5, C, H, W)."""
    dw = dw.squeeze(4)
    return dw[:, :, :b].permute(2, 0, 3, 1, 4), dw[:, :, b:].flip(1).permute(2, 0, 3, 1, 4)


def _dw_from_horizontal(dw: Tensor, b: int) -> tuple[Tensor, Tensor]:
    """(5, W, 2B, C, 1, H) → d(weights[:, 2]), d(weights[:, 3]) as (B, 5, C, H, W)."""
    dw = dw.squeeze(4)
    return dw[:, :, :b].permute(2, 0, 3, 4, 1), dw[:, :, b:].flip(1).permute(2, 0, 3, 4, 1)


def _max_over_directions(parts: list[Tensor]) -> tuple[Tensor, Tensor]:
    """Element-wise max of four (B, C, D, H, W) tensors and the index (uint8) of the winner."""
    out = parts[0]
    idx = torch.zeros(out.shape, dtype=torch.uint8, device=out.device)
    for k, part in enumerate(parts[1:], start=1):
        better = part > out  # ties go to the earlier direction
        out = torch.where(better, part, out)
        idx.masked_fill_(better, k)
    return out, idx


def _sga_no_grad(volume: Tensor, weights: Tensor) -> Tensor:
    """Inference path: frees each axis' buffers before the next (≈ 5 volumes peak)."""
    b = volume.shape[0]
    x, w = _to_vertical(volume, weights)
    sv = _scan_forward(x, w)
    del x
    down, up = _from_vertical(sv, b)
    out = torch.maximum(down, up)
    del sv, down, up
    x, w = _to_horizontal(volume, weights)
    sh = _scan_forward(x, w)
    del x
    right, left = _from_horizontal(sh, b)
    out = torch.maximum(out, right)
    return torch.maximum(out, left, out=out)


class _SGAFunction(torch.autograd.Function):
    @staticmethod
    def forward(ctx, volume: Tensor, weights: Tensor) -> Tensor:  # noqa: D102
        b = volume.shape[0]
        xv, wv = _to_vertical(volume, weights)
        sv = _scan_forward(xv, wv)
        del xv
        xh, wh = _to_horizontal(volume, weights)
        sh = _scan_forward(xh, wh)
        del xh
        out, idx = _max_over_directions([*_from_vertical(sv, b), *_from_horizontal(sh, b)])
        ctx.save_for_backward(volume, weights, sv, sh, idx)
        return out

    @staticmethod
    @torch.autograd.function.once_differentiable
    def backward(ctx, grad_out: Tensor):  # noqa: D102
        volume, weights, sv, sh, idx = ctx.saved_tensors
        b = volume.shape[0]
        gdirs = [grad_out * (idx == k) for k in range(4)]
        dvol = dweights = None
        # Vertical pair.
        xv, wv = _to_vertical(volume, weights)
        gv = torch.cat([gdirs[0].permute(3, 0, 1, 2, 4), gdirs[1].permute(3, 0, 1, 2, 4).flip(0)], dim=1)
        dxv, dwv = _scan_backward(gv, xv, wv, sv)
        del xv, gv
        # Horizontal pair.
        xh, wh = _to_horizontal(volume, weights)
        gh = torch.cat([gdirs[2].permute(4, 0, 1, 2, 3), gdirs[3].permute(4, 0, 1, 2, 3).flip(0)], dim=1)
        dxh, dwh = _scan_backward(gh, xh, wh, sh)
        del xh, gh
        if ctx.needs_input_grad[0]:
            a, c = _from_vertical(dxv, b)
            e, f = _from_horizontal(dxh, b)
            dvol = a + c + e + f
        if ctx.needs_input_grad[1]:
            dweights = torch.stack([*_dw_from_vertical(dwv, b), *_dw_from_horizontal(dwh, b)], dim=1)
        return dvol, dweights


def sga(volume: Tensor, weights: Tensor, normalize: bool = True) -> Tensor:
    """Semi-global guided aggregation.

    Args:
        volume: ``(B, C, D, H, W)``.
        weights: ``(B, 4, 5, C, H, W)`` raw guidance weights (directions down, up, right, left;
            terms w0 … w4 of the module docstring).
        normalize: L1-normalise the weights over the five terms first (GANet); pass False if
            they are normalised already.

    Returns:
        ``(B, C, D, H, W)`` aggregated volume, same dtype as ``volume``.
    """
    _check(volume, weights)
    weights = weights.to(volume.dtype)
    if normalize:
        weights = normalize_sga_weights(weights)
    if torch.is_grad_enabled() and (volume.requires_grad or weights.requires_grad):
        return _SGAFunction.apply(volume, weights)
    return _sga_no_grad(volume, weights)


class SGA(nn.Module):
    """Module form of :func:`sga` (no parameters; the weights come from the guidance subnet).

    ``forward(volume (B, C, D, H, W), weights (B, 4, 5, C, H, W) or (B, 20C, H, W))``.
    """

    def __init__(self, normalize: bool = True) -> None:
        super().__init__()
        self.normalize = normalize

    def forward(self, volume: Tensor, weights: Tensor) -> Tensor:  # noqa: D102
        if weights.dim() == 4 and volume.dim() == 5:
            weights = weights_from_guidance(weights, volume.shape[1])
        return sga(volume, weights, self.normalize)
