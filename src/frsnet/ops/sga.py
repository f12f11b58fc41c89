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

import contextlib

import torch
from torch import Tensor, nn

#: Order of the directions in the weights' dim 1.
DIRECTIONS = ("down", "up", "right", "left")

_EPS = 1e-8

#: SGA whose per-step slices are smaller than this (elements) runs single-threaded: a step is a
#: handful of ~10 µs kernels, and splitting them (and the whole-volume ops around the scan, on
#: volumes of this size) over threads costs more in barriers than it saves — on a shared CPU
#: 10–20× more (measured in docs/ga.md). Larger slices (GANet-sized volumes) keep PyTorch's pool.
PARALLEL_STEP_NUMEL = 1 << 18


@contextlib.contextmanager
def _step_threads(step_numel: int):
    """Run the scan loop with one intra-op thread when its per-step slices are small."""
    old = torch.get_num_threads()
    if old == 1 or step_numel >= PARALLEL_STEP_NUMEL:
        yield
        return
    torch.set_num_threads(1)
    try:
        yield
    finally:
        torch.set_num_threads(old)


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


def _new_buffer(like: Tensor, length: int, n: int, c: int, d: int, xs: int) -> Tensor:
    """An uninitialised (L, N, C, D, X) scan buffer (every element is written before use)."""
    return like.new_empty(length, n, c, d, xs)


def _scan_forward(buf: Tensor, w: Tensor) -> Tensor:
    """Run the recursion in place.

    ``buf`` is ``(L, N, C, D, X)`` holding the input volume ``C`` in scan layout; ``w`` is
    ``(5, L, N, C, 1, X)``. On return ``buf`` holds the states ``C_r`` (and is returned).
    """
    s = buf
    d = s.shape[3]
    # Terms that do not depend on the previous row, in place: w0·C, plus w2·C at d = 0 and
    # w3·C at d = D−1 (the out-of-range d∓1 neighbours), and Σw·C on the first row.
    first = s[0] * w[:, 0].sum(0)
    if d == 1:
        s.mul_(w[0] + w[2] + w[3])
    else:
        s[:, :, :, 1:-1].mul_(w[0])
        s[:, :, :, :1].mul_(w[0] + w[2])
        s[:, :, :, -1:].mul_(w[0] + w[3])
    s[0] = first
    w1, w2, w3, w4 = w[1], w[2], w[3], w[4]
    with _step_threads(s[0].numel()):
        for t in range(1, s.shape[0]):
            prev = s[t - 1]
            dst = s[t]
            dst.addcmul_(w1[t], prev)
            if d > 1:  # d = 0 and d = D−1 got C(p, d) in place of the missing neighbour above
                dst[:, :, 1:].addcmul_(w2[t], prev[:, :, :-1])   # C_r(p−r, d−1)
                dst[:, :, :-1].addcmul_(w3[t], prev[:, :, 1:])   # C_r(p−r, d+1)
            dst.addcmul_(w4[t], prev.amax(dim=2, keepdim=True))
    return s


def _scan_backward(gbuf: Tensor, x: Tensor, w: Tensor, s: Tensor) -> tuple[Tensor, Tensor]:
    """Gradients ``(dx, dw)`` of one scan.

    ``gbuf`` is ``(L, N, C, D, X)`` holding ``dL/dS`` from the output (it is overwritten with
    the total gradient); ``x`` the scan input, ``s`` the forward states.
    Returns ``dx (L, N, C, D, X)`` and ``dw (5, L, N, C, 1, X)``.
    """
    g = gbuf
    length, d = x.shape[0], x.shape[3]
    arg = s.argmax(dim=3, keepdim=True)  # (L, N, C, 1, X): where each max term came from
    w1, w2, w3, w4 = w[1], w[2], w[3], w[4]
    # Transposed recursion: S_t depends on S_{t−1}, so dL/dS_{t−1} += A_tᵀ dL/dS_t.
    with _step_threads(g[0].numel()):
        for t in range(length - 1, 0, -1):
            gc = g[t]
            dst = g[t - 1]
            dst.addcmul_(w1[t], gc)
            if d > 1:
                dst[:, :, :-1].addcmul_(w2[t], gc[:, :, 1:])   # S_t(d+1) used S_{t−1}(d) through w2
                dst[:, :, 1:].addcmul_(w3[t], gc[:, :, :-1])   # S_t(d−1) used S_{t−1}(d) through w3
            dst.scatter_add_(2, arg[t - 1], gc.sum(dim=2, keepdim=True) * w4[t])
    # Everything else is local given the total gradient g: whole-volume ops.
    gx = g * x
    dw = x.new_empty(5, *x.shape[:3], 1, x.shape[4])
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
# Layout changes between (B, C, D, H, W) and the two scan layouts. The vertical layout
# (H, N, C, D, W) keeps W innermost, so its permutes are cheap views; the horizontal layout
# (W, N, C, D, H) is a 2D transpose of the (B·C·D·H, W) matrix, which we ask for explicitly
# because PyTorch copies a 2D transpose much faster than a general 5D permute.


def _t2d(a: Tensor, rows: int) -> Tensor:
    """Contiguous transpose of ``a`` seen as a ``(rows, numel / rows)`` matrix, flat result."""
    return a.reshape(rows, -1).t().contiguous()


def _fill_vertical(dst: Tensor, vol: Tensor, b: int) -> None:
    """dst (H, 2B, C, D, W) ← down (as is) and up (flipped in H) copies of vol (B, C, D, H, W)."""
    dst[:, :b] = vol.permute(3, 0, 1, 2, 4)
    dst[:, b:] = dst[:, :b].flip(0)


def _fill_horizontal(dst: Tensor, vol: Tensor, b: int) -> None:
    """dst (W, 2B, C, D, H) ← right (as is) and left (flipped in W) copies of vol."""
    bb, c, d, h, w = vol.shape
    dst[:, :b] = _t2d(vol, bb * c * d * h).view(w, bb, c, d, h)
    dst[:, b:] = dst[:, :b].flip(0)


def _weights_vertical(weights: Tensor) -> Tensor:
    """(B, 4, 5, C, H, W) → down and up (flipped) stacked: (5, H, 2B, C, 1, W)."""
    wd = weights[:, 0].permute(1, 3, 0, 2, 4)
    wu = weights[:, 1].permute(1, 3, 0, 2, 4).flip(1)
    return torch.cat([wd, wu], dim=2).unsqueeze(4)


def _weights_horizontal(weights: Tensor) -> Tensor:
    """(B, 4, 5, C, H, W) → right and left (flipped) stacked: (5, W, 2B, C, 1, H)."""
    wr = weights[:, 2].permute(1, 4, 0, 2, 3)
    wl = weights[:, 3].permute(1, 4, 0, 2, 3).flip(1)
    return torch.cat([wr, wl], dim=2).unsqueeze(4)


def _run_scans(volume: Tensor, weights: Tensor) -> tuple[Tensor, Tensor]:
    """States of the vertical (H, 2B, C, D, W) and horizontal (W, 2B, C, D, H) scans."""
    b, c, d, h, w = volume.shape
    buf = _new_buffer(volume, h, 2 * b, c, d, w)
    _fill_vertical(buf, volume, b)
    sv = _scan_forward(buf, _weights_vertical(weights))
    buf = _new_buffer(volume, w, 2 * b, c, d, h)
    _fill_horizontal(buf, volume, b)
    sh = _scan_forward(buf, _weights_horizontal(weights))
    return sv, sh


def _combine(sv: Tensor, sh: Tensor, b: int, with_index: bool):
    """Element-wise max over the four directions, as a contiguous (B, C, D, H, W) tensor.

    With ``with_index`` also returns the masks that say which direction won (ties go to the
    earlier of down, up, right, left): ``up_wins (H, B, C, D, W)``, ``left_wins (W, B, C, D, H)``,
    ``horizontal_wins (B, C, D, H, W)``.
    """
    h, w = sv.shape[0], sh.shape[0]
    c, d = sv.shape[2], sv.shape[3]
    down, up = sv[:, :b], sv[:, b:].flip(0)
    right, left = sh[:, :b], sh[:, b:].flip(0)
    vert = torch.maximum(down, up)                       # (H, B, C, D, W)
    horiz = torch.maximum(right, left)                   # (W, B, C, D, H)
    horiz = _t2d(horiz, w).view(b, c, d, h, w)           # → (B, C, D, H, W)
    vert = vert.permute(1, 2, 3, 0, 4)
    out = torch.maximum(vert, horiz)
    if not with_index:
        return out
    return out, up > down, left > right, horiz > vert


def _step_numel(volume: Tensor) -> int:
    b, c, d, h, w = volume.shape
    return 2 * b * c * d * max(h, w)


def _sga_no_grad(volume: Tensor, weights: Tensor) -> Tensor:
    with _step_threads(_step_numel(volume)):
        sv, sh = _run_scans(volume, weights)
        return _combine(sv, sh, volume.shape[0], with_index=False)


class _SGAFunction(torch.autograd.Function):
    @staticmethod
    def forward(ctx, volume: Tensor, weights: Tensor) -> Tensor:  # noqa: D102
        with _step_threads(_step_numel(volume)):
            sv, sh = _run_scans(volume, weights)
            out, up_wins, left_wins, h_wins = _combine(sv, sh, volume.shape[0], with_index=True)
        ctx.save_for_backward(volume, weights, sv, sh, up_wins, left_wins, h_wins)
        return out

    @staticmethod
    @torch.autograd.function.once_differentiable
    def backward(ctx, grad_out: Tensor):  # noqa: D102
        with _step_threads(_step_numel(ctx.saved_tensors[0])):
            return _SGAFunction._backward(ctx, grad_out)

    @staticmethod
    def _backward(ctx, grad_out: Tensor):
        volume, weights, sv, sh, up_wins, left_wins, h_wins = ctx.saved_tensors
        b, c, d, h, w = volume.shape
        grad_out = grad_out.contiguous()
        # Vertical pair: the gradient goes to the winning direction only.
        gvert = grad_out.masked_fill(h_wins, 0).permute(3, 0, 1, 2, 4)      # (H, B, C, D, W)
        gbuf = _new_buffer(volume, h, 2 * b, c, d, w)
        gbuf[:, :b] = gvert.masked_fill(up_wins, 0)
        gbuf[:, b:] = gvert.masked_fill(~up_wins, 0).flip(0)
        del gvert
        x = volume.new_empty(h, 2 * b, c, d, w)
        _fill_vertical(x, volume, b)
        dxv, dwv = _scan_backward(gbuf, x, _weights_vertical(weights), sv)
        del gbuf, x
        # Horizontal pair.
        ghor = _t2d(grad_out.masked_fill(~h_wins, 0), b * c * d * h).view(w, b, c, d, h)
        gbuf = _new_buffer(volume, w, 2 * b, c, d, h)
        gbuf[:, :b] = ghor.masked_fill(left_wins, 0)
        gbuf[:, b:] = ghor.masked_fill(~left_wins, 0).flip(0)
        del ghor
        x = volume.new_empty(w, 2 * b, c, d, h)
        _fill_horizontal(x, volume, b)
        dxh, dwh = _scan_backward(gbuf, x, _weights_horizontal(weights), sh)
        del gbuf, x
        dvol = dweights = None
        if ctx.needs_input_grad[0]:
            dh = dxh[:, :b] + dxh[:, b:].flip(0)                            # (W, B, C, D, H)
            dvol = _t2d(dh, w).view(b, c, d, h, w)
            dv = dxv[:, :b] + dxv[:, b:].flip(0)                            # (H, B, C, D, W)
            dvol += dv.permute(1, 2, 3, 0, 4)
        if ctx.needs_input_grad[1]:
            dwv, dwh = dwv.squeeze(4), dwh.squeeze(4)  # (5, H, 2B, C, W), (5, W, 2B, C, H)
            dweights = torch.stack([
                dwv[:, :, :b].permute(2, 0, 3, 1, 4),
                dwv[:, :, b:].flip(1).permute(2, 0, 3, 1, 4),
                dwh[:, :, :b].permute(2, 0, 3, 4, 1),
                dwh[:, :, b:].flip(1).permute(2, 0, 3, 4, 1),
            ], dim=1)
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
    with _step_threads(_step_numel(volume)):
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
