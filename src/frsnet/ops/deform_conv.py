"""Modulated deformable convolution (DCNv2) in pure PyTorch.

Why not torchvision: its CPU kernel is slow (measured in issue 2: ~41 % of AANet's
CPU time for ~9 % of its FLOPs) and has no bf16 kernel. Here the op is
*bilinear sampling* (one ``grid_sample`` call for all kernel taps, in float32) followed
by *one matrix product* with the weights (in the input dtype, so bf16 uses the matrix units). Rows of the output are processed in chunks so that the sampled
column buffer stays small at 4K–6K resolutions.

``torchvision.ops.deform_conv2d`` is used instead only when requested with
``backend="torchvision"`` and torchvision is importable (a test checks both agree).
"""
from __future__ import annotations

import math

import torch
import torch.nn.functional as F
from torch import Tensor, nn

# Upper bound on the elements of one chunk's column buffer (C_in·K·rows·W_out). With autograd the
# buffers of every chunk are kept for the backward pass anyway; without it one chunk lives at a time,
# so inference uses small chunks (same result; the matmul stays large enough to run at full speed).
_MAX_COLUMN_ELEMS = 1 << 25  # 32 Mi elements = 128 MiB in fp32
_MAX_COLUMN_ELEMS_NO_GRAD = 1 << 21  # 2 Mi elements = 8 MiB


def _pair(v) -> tuple[int, int]:
    return (v, v) if isinstance(v, int) else (int(v[0]), int(v[1]))


def deform_conv2d(
    x: Tensor,
    offset: Tensor,
    weight: Tensor,
    bias: Tensor | None = None,
    mask: Tensor | None = None,
    stride=1,
    padding=0,
    dilation=1,
    backend: str = "torch",
) -> Tensor:
    """Modulated deformable convolution.

    Args:
        x: ``(B, C_in, H, W)`` input.
        offset: ``(B, 2·G·kh·kw, H_out, W_out)`` sampling offsets in input pixels, laid out
            as torchvision's: for group ``g`` and tap ``k`` the channels ``2(g·K+k)`` (dy) and
            ``2(g·K+k)+1`` (dx).
        weight: ``(C_out, C_in, kh, kw)``.
        bias: ``(C_out,)`` or None.
        mask: ``(B, G·kh·kw, H_out, W_out)`` modulation, or None (all ones).
        stride, padding, dilation: as for ``F.conv2d``.
        backend: ``"torch"`` (this file) or ``"torchvision"``.

    Returns:
        ``(B, C_out, H_out, W_out)``. Samples outside the input are zero (bilinear per corner).
    """
    if x.dim() != 4 or weight.dim() != 4:
        raise ValueError(f"deform_conv2d expects x (B, C, H, W) and weight (O, C, kh, kw), got "
                         f"{tuple(x.shape)} and {tuple(weight.shape)}")
    b, c_in, h, w = x.shape
    c_out, c_w, kh, kw = weight.shape
    if c_w != c_in:
        raise ValueError(f"weight expects {c_w} input channels, x has {c_in}")
    sh, sw = _pair(stride)
    ph, pw = _pair(padding)
    dh, dw = _pair(dilation)
    k = kh * kw
    h_out = (h + 2 * ph - dh * (kh - 1) - 1) // sh + 1
    w_out = (w + 2 * pw - dw * (kw - 1) - 1) // sw + 1
    if offset.shape[0] != b or offset.shape[1] % (2 * k) or offset.shape[-2:] != (h_out, w_out):
        raise ValueError(f"offset must be (B, 2·G·{k}, {h_out}, {w_out}), got {tuple(offset.shape)}")
    g = offset.shape[1] // (2 * k)
    if c_in % g:
        raise ValueError(f"{c_in} input channels are not divisible into {g} offset groups")
    if mask is not None and tuple(mask.shape) != (b, g * k, h_out, w_out):
        raise ValueError(f"mask must be (B, {g * k}, {h_out}, {w_out}), got {tuple(mask.shape)}")

    if backend == "torchvision":
        import torchvision.ops  # optional: only when asked for

        return torchvision.ops.deform_conv2d(x, offset, weight, bias, (sh, sw), (ph, pw), (dh, dw), mask)
    if backend != "torch":
        raise ValueError(f"unknown backend {backend!r}")

    # Rows per chunk so that the (B·G, C/G, K·rows, W_out) buffer stays bounded.
    graph = torch.is_grad_enabled() and any(t is not None and t.requires_grad for t in (x, offset, weight, mask))
    budget = _MAX_COLUMN_ELEMS if graph else _MAX_COLUMN_ELEMS_NO_GRAD
    rows = max(1, min(h_out, budget // max(1, b * c_in * k * w_out)))
    chunk = (lambda r0: _deform_rows(x, offset, weight, mask, g, (kh, kw), (sh, sw), (ph, pw), (dh, dw),
                                     r0, min(h_out, r0 + rows)))
    if graph or rows >= h_out:
        outs = [chunk(r0) for r0 in range(0, h_out, rows)]
        out = outs[0] if len(outs) == 1 else torch.cat(outs, dim=2)
    else:  # no graph: write each chunk into the output (no list of chunks plus their concatenation)
        out = None
        for r0 in range(0, h_out, rows):
            y = chunk(r0)
            if out is None:
                out = y.new_empty(b, c_out, h_out, w_out)
            out[:, :, r0: r0 + y.shape[2]] = y
    if bias is not None:
        out = out + bias.view(1, -1, 1, 1).to(out.dtype)
    return out


def _deform_rows(x, offset, weight, mask, g, ksize, stride, padding, dilation, r0, r1):
    """Output rows ``r0:r1`` of the deformable convolution (no bias).

    One ``grid_sample`` call gathers all ``K`` taps of all output pixels (its bilinear weights are
    shared across channels), then one matrix product applies the weights. Sampling runs in float32
    even for bf16 inputs: bf16 cannot represent sub-pixel positions beyond a few hundred pixels, and
    a row-gather alternative measured 5-10x slower than grid_sample on this CPU. The columns are cast
    back to the input dtype, so under bf16 autocast the matrix product runs on the bf16 matrix units.
    """
    b, c_in, h, w = x.shape
    kh, kw = ksize
    k = kh * kw
    rows = r1 - r0
    w_out = offset.shape[-1]
    dev = x.device
    pos_dtype = torch.float64 if x.dtype == torch.float64 else torch.float32
    off = offset[:, :, r0:r1].reshape(b, g, k, 2, rows, w_out).to(pos_dtype)
    # Regular grid positions p0 + pk of every tap, in input pixels: (K, rows, W_out).
    ky, kx = torch.meshgrid(
        torch.arange(kh, device=dev, dtype=pos_dtype) * dilation[0],
        torch.arange(kw, device=dev, dtype=pos_dtype) * dilation[1],
        indexing="ij",
    )
    oy = torch.arange(r0, r1, device=dev, dtype=pos_dtype) * stride[0] - padding[0]
    ox = torch.arange(w_out, device=dev, dtype=pos_dtype) * stride[1] - padding[1]
    base_y = ky.reshape(k, 1, 1) + oy.view(1, rows, 1)
    base_x = kx.reshape(k, 1, 1) + ox.view(1, 1, w_out)
    # Normalise for align_corners=True: pixel 0 -> -1, pixel W-1 -> +1.
    gx = (base_x + off[:, :, :, 1]) * (2.0 / max(w - 1, 1)) - 1.0  # (B, G, K, rows, W_out)
    gy = (base_y + off[:, :, :, 0]) * (2.0 / max(h - 1, 1)) - 1.0
    grid = torch.stack([gx, gy], dim=-1).reshape(b * g, k * rows, w_out, 2)
    xg = x.reshape(b * g, c_in // g, h, w).to(pos_dtype)
    cols = F.grid_sample(xg, grid, mode="bilinear", padding_mode="zeros", align_corners=True)
    cols = cols.reshape(b, g, c_in // g, k, rows, w_out)
    if mask is not None:
        cols = cols * mask[:, :, r0:r1].reshape(b, g, 1, k, rows, w_out).to(pos_dtype)
    # (B, C_in·K, rows·W_out) in the weight's (C_in, kh, kw) order, then one matmul.
    cols = cols.reshape(b, c_in * k, rows * w_out).to(x.dtype)
    out = torch.matmul(weight.reshape(weight.shape[0], c_in * k).to(cols.dtype), cols)
    return out.reshape(b, weight.shape[0], rows, w_out)


class ModulatedDeformConv2d(nn.Module):
    """DCNv2 layer: a plain conv predicts offsets and masks from the input.

    Offsets are zero-initialised and the mask is ``2·sigmoid(·)`` of a zero-initialised
    conv, so at initialisation the layer equals an ordinary convolution (AANet's choice).

    Shapes: ``(B, C_in, H, W) -> (B, C_out, H_out, W_out)``.
    """

    def __init__(
        self,
        in_channels: int,
        out_channels: int,
        kernel_size: int = 3,
        stride: int = 1,
        padding: int | None = None,
        dilation: int = 1,
        groups: int = 1,
        bias: bool = False,
        backend: str = "torch",
    ) -> None:
        super().__init__()
        if padding is None:
            padding = dilation * (kernel_size - 1) // 2
        self.in_channels, self.out_channels = in_channels, out_channels
        self.kernel_size, self.stride, self.padding, self.dilation = kernel_size, stride, padding, dilation
        self.groups = groups  # deformable (offset) groups
        self.backend = backend
        self.weight = nn.Parameter(torch.empty(out_channels, in_channels, kernel_size, kernel_size))
        self.bias = nn.Parameter(torch.zeros(out_channels)) if bias else None
        nn.init.kaiming_uniform_(self.weight, a=math.sqrt(5))
        k = kernel_size * kernel_size
        self.offset_mask = nn.Conv2d(
            in_channels, 3 * groups * k, kernel_size, stride, padding, dilation, bias=True
        )
        nn.init.zeros_(self.offset_mask.weight)
        nn.init.zeros_(self.offset_mask.bias)

    def forward(self, x: Tensor) -> Tensor:
        om = self.offset_mask(x)
        n_off = 2 * self.groups * self.kernel_size * self.kernel_size
        offset, mask = om[:, :n_off], 2.0 * torch.sigmoid(om[:, n_off:])
        return deform_conv2d(
            x, offset, self.weight, self.bias, mask, self.stride, self.padding, self.dilation, self.backend
        )

    def extra_repr(self) -> str:
        return (f"{self.in_channels}, {self.out_channels}, k={self.kernel_size}, s={self.stride}, "
                f"p={self.padding}, d={self.dilation}, groups={self.groups}")
