"""3D (transposed) convolutions computed as 2D convolutions over disparity slices.

PyTorch's CPU ``conv3d`` / ``conv_transpose3d`` take the slow im2col path in our builds, while 2D
convolutions go to oneDNN; on a ``(1, 16, 4, 128, 416)`` volume the 2D form is about 5× faster.
A ``k_d × k_h × k_w`` conv is the sum over ``k_d`` of 2D convs of the input's disparity slices with the
weight slice ``weight[:, :, k]``:

    out[:, :, o] = Σ_k conv2d(x_pad[:, :, s·o + k], weight[:, :, k])           (conv)
    out_full[:, :, s·i + k] += conv_transpose2d(x[:, :, i], weight[:, :, k])   (transposed)

The modules subclass ``nn.Conv3d`` / ``nn.ConvTranspose3d`` (same parameters and state dict) and fall
back to the parent's forward for anything this path does not cover (groups, dilation, non-zero
padding modes, non-CPU devices where cuDNN's 3D kernels are the better choice).
"""
from __future__ import annotations

import torch.nn.functional as F
from torch import Tensor, nn


class Conv3dAs2d(nn.Conv3d):
    """``nn.Conv3d`` whose CPU forward runs as ``k_d`` batched 2D convs. ``(B, Cin, D, H, W) → (B, Cout, D', H', W')``."""

    def _fast_ok(self, x: Tensor) -> bool:
        return (x.device.type == "cpu" and self.groups == 1 and self.dilation == (1, 1, 1)
                and self.padding_mode == "zeros" and isinstance(self.padding, tuple))

    def forward(self, x: Tensor) -> Tensor:  # noqa: D102
        if x.dim() != 5 or not self._fast_ok(x):
            return super().forward(x)
        b, c, d, h, w = x.shape
        kd, sd, pd = self.kernel_size[0], self.stride[0], self.padding[0]
        dout = (d + 2 * pd - kd) // sd + 1
        xt = F.pad(x.transpose(1, 2), (0, 0, 0, 0, 0, 0, pd, pd))  # (B, D + 2p, C, H, W), contiguous copy
        out = None
        for k in range(kd):
            xs = xt[:, k : k + sd * (dout - 1) + 1 : sd].reshape(b * dout, c, h, w)
            y = F.conv2d(xs, self.weight[:, :, k], None, self.stride[1:], self.padding[1:])
            out = y if out is None else out.add_(y)
        if self.bias is not None:
            out = out + self.bias.view(1, -1, 1, 1)
        return out.view(b, dout, *out.shape[1:]).transpose(1, 2).contiguous()


class ConvTranspose3dAs2d(nn.ConvTranspose3d):
    """``nn.ConvTranspose3d`` whose CPU forward runs as ``k_d`` batched 2D transposed convs."""

    def forward(self, x: Tensor, output_size=None) -> Tensor:  # noqa: D102
        if (x.dim() != 5 or output_size is not None or x.device.type != "cpu" or self.groups != 1
                or self.dilation != (1, 1, 1) or self.padding_mode != "zeros"):
            return super().forward(x, output_size)
        b, c, d, h, w = x.shape
        kd, sd, pd = self.kernel_size[0], self.stride[0], self.padding[0]
        dout = (d - 1) * sd - 2 * pd + kd + self.output_padding[0]
        xs = x.transpose(1, 2).reshape(b * d, c, h, w)
        full = None
        span = sd * (d - 1) + kd + self.output_padding[0]
        for k in range(kd):
            y = F.conv_transpose2d(xs, self.weight[:, :, k], None, self.stride[1:], self.padding[1:],
                                   self.output_padding[1:])
            y = y.view(b, d, *y.shape[1:])
            if full is None:
                full = y.new_zeros(b, span, *y.shape[2:])
            full[:, k : k + sd * (d - 1) + 1 : sd] += y
        out = full[:, pd : pd + dout]
        if self.bias is not None:
            out = out + self.bias.view(1, 1, -1, 1, 1)
        return out.transpose(1, 2).contiguous()
