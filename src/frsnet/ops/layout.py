"""Memory layout (NCHW / channels_last) helpers that keep a whole graph in one layout.

The CPU's elementwise kernels (LeakyReLU backward, add, mul) are 5-70x slower when their operands
differ in layout, e.g. an NHWC activation and the gradient slice that ``torch.cat``'s backward hands
it (a channel slice of an NHWC tensor is neither NCHW- nor NHWC-contiguous). Measured on the
session-32 host (AMD EPYC, AVX-512 BF16, one thread), ``leaky_relu_backward`` on a
``(4, 16, 96, 192)`` bf16 NHWC activation: 0.20 ms with an NHWC gradient, 13.8 ms with such a slice,
0.74 ms for copying the slice into NHWC first (docs/training.md, "Layouts that match").
"""
from __future__ import annotations

from collections.abc import Sequence

import torch
from torch import Tensor


def is_channels_last(x: Tensor) -> bool:
    """``x`` ``(B, C, H, W)`` is stored channels_last (NHWC) and not also plain-contiguous (which it
    is too when ``C = 1`` or ``H = W = 1``)."""
    return x.dim() == 4 and x.is_contiguous(memory_format=torch.channels_last) and not x.is_contiguous()


def records_grad(*xs: Tensor) -> bool:
    """Whether an op on ``xs`` goes into an autograd graph that a custom ``autograd.Function`` may join:
    gradients are on, one of ``xs`` requires them, and no TorchScript trace or script is being made
    (export keeps the plain ops)."""
    return (torch.is_grad_enabled() and any(x.requires_grad for x in xs)
            and not torch.jit.is_tracing() and not torch.jit.is_scripting())


class _CatChannelsLast(torch.autograd.Function):
    """``torch.cat(xs, dim=1)`` whose backward returns each input's gradient channels_last-contiguous
    (autograd's own hands back strided channel slices)."""

    @staticmethod
    def forward(ctx, *xs: Tensor) -> Tensor:
        ctx.sizes = [x.shape[1] for x in xs]
        return torch.cat(xs, dim=1)

    @staticmethod
    def backward(ctx, grad: Tensor) -> tuple[Tensor, ...]:
        return tuple(g.contiguous(memory_format=torch.channels_last) for g in grad.split(ctx.sizes, dim=1))


def cat_channels(xs: Sequence[Tensor]) -> Tensor:
    """Concatenate ``(B, C_i, H, W)`` tensors along channels → ``(B, ΣC_i, H, W)``, as ``torch.cat``.

    When gradients flow and every input is channels_last (channels_last training), their gradients
    come back channels_last too, so the layers before the concatenation run their backward in one
    layout. Otherwise (inference, tracing and export, NCHW) it is ``torch.cat`` itself.
    """
    xs = list(xs)
    if records_grad(*xs) and all(is_channels_last(x) for x in xs):
        return _CatChannelsLast.apply(*xs)
    return torch.cat(xs, dim=1)


class _GradChannelsLast(torch.autograd.Function):
    """Identity whose backward makes the gradient channels_last-contiguous."""

    @staticmethod
    def forward(ctx, x: Tensor) -> Tensor:
        return x.view_as(x)

    @staticmethod
    def backward(ctx, grad: Tensor) -> Tensor:
        return grad.contiguous(memory_format=torch.channels_last)


def channels_last_grad(x: Tensor) -> Tensor:
    """``x`` itself; if ``x`` is channels_last and gradients flow, its gradient comes back channels_last
    whatever layout the op after it produces (``grid_sample``'s backward, for one, returns NCHW)."""
    if records_grad(x) and is_channels_last(x):
        return _GradChannelsLast.apply(x)
    return x


def like(x: Tensor, ref: Tensor) -> Tensor:
    """``x`` ``(B, C, H, W)`` in ``ref``'s layout: channels_last if ``ref`` is, else unchanged."""
    return x.contiguous(memory_format=torch.channels_last) if is_channels_last(ref) else x
