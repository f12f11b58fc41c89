"""Inference-time fusion: BatchNorm folded into the preceding convolution, and a convolution with the
LeakyReLU after it run as one oneDNN call."""
from __future__ import annotations

import functools

import torch


def fuse_batchnorm(model: torch.nn.Module) -> int:
    """Fold every eval ``BatchNorm2d`` that directly follows a ``Conv2d``/``ConvTranspose2d`` inside an
    ``nn.Sequential`` into that convolution (in place; same outputs up to rounding). Returns the count.

    Unfused eval BN is a full extra memory pass per convolution (~18 % of FRSNet-AA's CPU time,
    docs/benchmarks.md), so :func:`frsnet.api.load_model` folds it for inference. A folded model
    cannot be trained any more (its BN layers are gone).
    """
    from torch.nn.utils.fusion import fuse_conv_bn_eval

    if model.training:
        raise ValueError("fuse_batchnorm needs an eval() model (BN running statistics are folded)")
    fused = 0
    for seq in [m for m in model.modules() if isinstance(m, torch.nn.Sequential)]:
        for i in range(len(seq) - 1):
            conv, bn = seq[i], seq[i + 1]
            if type(bn) is torch.nn.BatchNorm2d and type(conv) in (torch.nn.Conv2d, torch.nn.ConvTranspose2d):
                seq[i] = fuse_conv_bn_eval(conv, bn, transpose=type(conv) is torch.nn.ConvTranspose2d)
                seq[i + 1] = torch.nn.Identity()
                fused += 1
    return fused


# --------------------------------------------------------------------------- convolution + activation
@functools.lru_cache(maxsize=4)
def _fused_available(dtype: torch.dtype = torch.float32) -> bool:
    """Whether this torch has oneDNN's fused convolution ops for ``dtype`` on this CPU and they compute what
    the plain ops do (a probe on a tiny input, once per process and dtype: the ops are private, so a torch
    that changed them falls back to the plain path instead of failing; and oneDNN's bf16 kernels need
    AVX-512 BW/VL/DQ or AVX-NE-CONVERT, so on an AVX2-only CPU bf16 takes the plain ops, which work there)."""
    ops = getattr(torch.ops, "mkldnn", None)
    if not (torch.backends.mkldnn.is_available() and hasattr(ops, "_convolution_pointwise")
            and hasattr(ops, "_convolution_transpose_pointwise")):
        return False
    try:
        g = torch.Generator().manual_seed(0)
        x, w = (torch.randn(1, 2, 5, 5, generator=g).to(dtype),
                torch.randn(3, 2, 3, 3, generator=g).to(dtype))
        y = ops._convolution_pointwise(x, w, None, [1, 1], [1, 1], [1, 1], 1, "leaky_relu", [0.2], "")
        wt = torch.randn(2, 3, 4, 4, generator=g).to(dtype)
        yt = ops._convolution_transpose_pointwise(x, wt, None, [1, 1], [0, 0], [2, 2], [1, 1], 1, "leaky_relu",
                                                  [0.2], "")
    except (RuntimeError, TypeError):
        return False
    f, tol = torch.nn.functional, (1e-4 if dtype == torch.float32 else 5e-2)
    x, w, wt, y, yt = (t.float() for t in (x, w, wt, y, yt))
    return (torch.allclose(y, f.leaky_relu(f.conv2d(x, w, None, 1, 1), 0.2), atol=tol, rtol=tol)
            and torch.allclose(yt, f.leaky_relu(f.conv_transpose2d(x, wt, None, 2, 1), 0.2), atol=tol, rtol=tol))


def _plain_path(layer: torch.nn.Module, x: torch.Tensor) -> bool:
    """Whether a fused layer must run as convolution then activation: off the CPU, on an input of another
    dtype than its weights (autocast: the op does not take part in it), while autograd records (the oneDNN
    op has no backward), or while tracing / exporting (nor an ONNX form)."""
    records = torch.is_grad_enabled() and (x.requires_grad or any(p.requires_grad for p in layer.parameters()))
    return (x.device.type != "cpu" or x.dtype != layer.weight.dtype or records or torch.jit.is_tracing()
            or torch.onnx.is_in_onnx_export() or not _fused_available(x.dtype))


class ConvLeakyReLU(torch.nn.Conv2d):
    """A ``Conv2d`` followed by ``LeakyReLU(negative_slope)``, run on the CPU as one oneDNN convolution with
    the activation as its post-op (no second pass over the output; :func:`fuse_activations`).

    Input ``(B, C_in, H, W)``, output ``(B, C_out, H', W')`` in the input's layout and dtype; the same
    numbers as ``F.leaky_relu(conv(x), negative_slope)`` up to rounding (the activation is applied before the
    result is rounded to bf16, not after). Elsewhere (CUDA, autograd, tracing) it runs the two ops."""

    negative_slope: float

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        if self.padding_mode != "zeros" or isinstance(self.padding, str) or _plain_path(self, x):
            return torch.nn.functional.leaky_relu(super().forward(x), self.negative_slope)
        return torch.ops.mkldnn._convolution_pointwise(
            x, self.weight, self.bias, list(self.padding), list(self.stride), list(self.dilation), self.groups,
            "leaky_relu", [self.negative_slope], "")


class ConvTransposeLeakyReLU(torch.nn.ConvTranspose2d):
    """A ``ConvTranspose2d`` followed by ``LeakyReLU(negative_slope)`` as one oneDNN call on the CPU (see
    :class:`ConvLeakyReLU`). Input ``(B, C_in, h, w)``, output ``(B, C_out, H, W)``."""

    negative_slope: float

    def forward(self, x: torch.Tensor, output_size=None) -> torch.Tensor:
        if output_size is not None or self.padding_mode != "zeros" or _plain_path(self, x):
            return torch.nn.functional.leaky_relu(super().forward(x, output_size), self.negative_slope)
        return torch.ops.mkldnn._convolution_transpose_pointwise(
            x, self.weight, self.bias, list(self.padding), list(self.output_padding), list(self.stride),
            list(self.dilation), self.groups, "leaky_relu", [self.negative_slope], "")


_FUSED = {torch.nn.Conv2d: ConvLeakyReLU, torch.nn.ConvTranspose2d: ConvTransposeLeakyReLU}


def fuse_activations(model: torch.nn.Module) -> int:
    """Fuse every ``Conv2d`` / ``ConvTranspose2d`` that a ``LeakyReLU`` follows inside an ``nn.Sequential``
    (``Identity`` layers between them, as :func:`fuse_batchnorm` leaves, are skipped) into one
    :class:`ConvLeakyReLU` / :class:`ConvTransposeLeakyReLU` (in place; the layer keeps its parameters
    and state-dict keys, the activation becomes ``Identity``). Returns the count.

    Run it after :func:`fuse_batchnorm` on an ``eval()`` model: a BatchNorm between the two stops the fusion.
    On the CPU, for a model in native bf16 and channels_last, this saves the activation's pass over every
    such output (1.04x at KITTI size, docs/deploy.md, session 33; no gain in fp32, and under autocast the
    layers run unfused); :func:`frsnet.api.as_precision` uses it for ``"bf16-native"``.
    """
    if model.training:
        raise ValueError("fuse_activations needs an eval() model")
    fused = 0
    for seq in [m for m in model.modules() if isinstance(m, torch.nn.Sequential)]:
        for i in range(len(seq)):
            conv, cls = seq[i], _FUSED.get(type(seq[i]))
            if cls is None:
                continue
            j = i + 1
            while j < len(seq) and type(seq[j]) is torch.nn.Identity:
                j += 1
            if j == len(seq) or type(seq[j]) is not torch.nn.LeakyReLU:
                continue
            conv.__class__ = cls  # the same module object: parameters, hooks, buffers and keys stay
            conv.negative_slope = float(seq[j].negative_slope)
            seq[j] = torch.nn.Identity()
            fused += 1
    return fused
