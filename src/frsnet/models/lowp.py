"""Native low precision: a model's parameters and activations in bf16, not under autocast.

Autocast keeps fp32 weights and casts every convolution's input and weight on each call (about a fifth
of a bf16 forward on the CPU, docs/benchmarks.md). :func:`to_native` instead stores the weights of every
layer with parameters in ``dtype`` and gives each such layer a forward pre-hook that casts a floating
input of another dtype to the layer's, once, where it enters: activations then flow from layer to layer
in bf16, and only the glue between them — the disparity maps, warps, soft-argmin, the final steps,
which compute in float32 themselves (``frsnet.ops.warp``, ``frsnet.ops.regression``,
``Prediction``s are ``.float()``-ed) — stays float32. Modules without parameters of their own keep
their buffers in float32 (the input normalisation's ``mean`` / ``std``, the final steps' kernels), so
the parameter-free final steps see the input's own pixels.

Use it on an ``eval()`` model with BatchNorm folded (:func:`frsnet.models.fuse.fuse_batchnorm`, as
:func:`frsnet.load_model` does); ``frsnet predict --precision bf16-native`` and ``frsnet.predict(...,
precision="bf16-native")`` do all of it. Inference only: training keeps fp32 master weights
(``train.precision``).
"""
from __future__ import annotations

import torch
from torch import nn

NATIVE_ATTR = "_frsnet_native_dtype"
"""Set on a model converted by :func:`to_native` (its dtype)."""

def _cast_inputs(module: nn.Module, args: tuple, kwargs: dict):
    dtype = module.weight.dtype

    def cast(x):
        if isinstance(x, torch.Tensor) and x.is_floating_point() and x.dtype != dtype:
            return x.to(dtype)
        return x

    return tuple(cast(a) for a in args), {k: cast(v) for k, v in kwargs.items()}


def to_native(model: nn.Module, dtype: torch.dtype = torch.bfloat16) -> nn.Module:
    """Convert ``model`` in place to parameters and activations in ``dtype`` (see the module doc); returns it.

    Idempotent for the same ``dtype``; a model converted to another dtype raises ``ValueError``."""
    done = getattr(model, NATIVE_ATTR, None)
    if done is not None:
        if done != dtype:
            raise ValueError(f"model is already native {done}, not {dtype}")
        return model
    if dtype not in (torch.bfloat16, torch.float16):
        raise ValueError(f"native low precision is bf16 or fp16, got {dtype}")
    for module in model.modules():
        params = dict(module.named_parameters(recurse=False))
        if not params:  # parameter-free parts (the final steps, the normalisation's mean / std) keep float32
            continue
        for p in params.values():
            if p.is_floating_point():
                p.data = p.data.to(dtype)
        for name, buf in module.named_buffers(recurse=False):
            if buf.is_floating_point():
                module._buffers[name] = buf.to(dtype)
        weight = params.get("weight")
        if weight is not None and weight.is_floating_point():  # a layer: cast what enters it
            module.register_forward_pre_hook(_cast_inputs, with_kwargs=True)
    setattr(model, NATIVE_ATTR, dtype)
    return model


def native_dtype(model: nn.Module) -> torch.dtype | None:
    """The dtype :func:`to_native` converted ``model`` to, or ``None``."""
    return getattr(model, NATIVE_ATTR, None)
