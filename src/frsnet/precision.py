"""Inference precisions: ``fp32``, ``bf16`` / ``fp16`` under autocast, and ``bf16-native``.

:func:`as_precision` readies a model for one (layout, conversion, fused activations) and
:func:`autocast` gives the context it runs in; :func:`frsnet.predict`, the CLI, the evaluator and
the benchmarks all go through these two, so each precision means the same everywhere
(docs/deploy.md measures them).
"""
from __future__ import annotations

import contextlib

import torch
from torch import nn

AUTOCAST_DTYPES = {"fp32": None, "bf16": torch.bfloat16, "fp16": torch.float16, "bf16-native": None}
"""The ``precision`` values and their autocast dtype: fp32 none; bf16 / fp16 under torch.autocast;
bf16-native none either — the model's weights and activations are bf16 (:func:`frsnet.models.lowp.to_native`)."""
PRECISIONS = tuple(AUTOCAST_DTYPES)


def autocast(device: torch.device, precision: str):
    """The context ``precision`` runs in on ``device``: ``torch.autocast`` for bf16 / fp16, none otherwise."""
    if precision not in AUTOCAST_DTYPES:
        raise ValueError(f"precision must be one of {list(PRECISIONS)}, got {precision!r}")
    if AUTOCAST_DTYPES[precision] is None:
        return contextlib.nullcontext()
    return torch.autocast(device_type=device.type, dtype=AUTOCAST_DTYPES[precision])


def is_native(model) -> bool:
    """Whether ``model`` (or a module inside it) was converted by :func:`frsnet.models.lowp.to_native`."""
    from .models.lowp import native_dtype

    return isinstance(model, nn.Module) and any(native_dtype(m) is not None for m in model.modules())


LOW_PRECISIONS = ("bf16", "fp16", "bf16-native")


def as_precision(model: nn.Module, precision: str) -> nn.Module:
    """``model`` ready for ``precision``, in place: in bf16 / fp16 (autocast or native) its weights in
    the channels_last layout (NHWC: 1.5x faster in bf16 on an AVX-512 BF16 CPU, while fp32 gains
    nothing there, docs/deploy.md; same results), and for ``"bf16-native"`` converted by
    :func:`~frsnet.models.lowp.to_native` (unless it already is), an ``eval()`` one with each
    convolution's LeakyReLU fused into it (:func:`~frsnet.models.fuse.fuse_activations`; the same
    numbers up to rounding); in fp32 as is. On a CPU without bf16 arithmetic a bf16 precision warns
    (:class:`frsnet.cpu.SlowPrecisionWarning`: emulated, ~11x slower than fp32 there)."""
    if precision not in LOW_PRECISIONS:
        return model
    from .cpu import warn_if_emulated

    param = next(model.parameters(), None)
    warn_if_emulated(precision, param.device if param is not None else "cpu", stacklevel=2)
    model = model.to(memory_format=torch.channels_last)
    if precision == "bf16-native" and not is_native(model):
        from .models.fuse import fuse_activations
        from .models.lowp import to_native

        if not model.training:  # each convolution's LeakyReLU as its oneDNN post-op (docs/deploy.md, session 33)
            fuse_activations(model)
        return to_native(model, torch.bfloat16)
    return model
