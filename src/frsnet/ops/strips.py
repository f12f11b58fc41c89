"""Run a local function over row strips with halos and stitch the strips: same result, less memory.

The full-resolution parts of the network (the extractor's first convolutions, the last refinement
stage) hold a handful of tensors with 16-32 channels per input pixel; whole, they are the peak of an
eval forward (docs/scaling.md). Their operations are local, so the output rows ``[r0, r1)`` depend only on
the input rows ``[r0 - halo, r1 + halo)``: computing the output a strip at a time needs the memory of
one strip, and equals the whole computation exactly whenever ``halo`` covers the function's
receptive field (at the image's top and bottom the strip is clipped, as the whole computation's
zero padding is).

Inputs may live at different resolutions of one grid: ``factor`` f means the tensor has ``H / f``
rows of the reference height ``H``. Strip edges and halos are multiples of every factor so that
each strip maps to whole rows at every resolution (strided convolutions and transposed convolutions
stay on the whole computation's grid).
"""
from __future__ import annotations

import math
from collections.abc import Callable, Sequence

import torch
from torch import Tensor

from .tracing import is_tracing

#: Pixels of the reference grid per strip by default (64 k: the temporaries of one strip of the last
#: refinement stage of ``frsnet_aa`` stay near 20 MB; smaller strips saved little more at KITTI size,
#: docs/scaling.md).
STRIP_PIXELS = 1 << 16
#: Default strips are at least this many halos tall (wide images would otherwise get strips of a few
#: rows, most of them halo).
MIN_ROWS_PER_HALO = 6
#: In bf16 / fp16 (autocast, or a model converted by :func:`frsnet.models.lowp.to_native`) a default call
#: on at most this many reference pixels runs whole: there the strips cost 1.2x at KITTI size (many
#: small oneDNN calls and reorders; fp32 loses nothing) while the whole pass holds under 1 GiB
#: (docs/deploy.md, session 31). Larger images keep their strips in every precision.
LOW_PRECISION_WHOLE_PIXELS = 1 << 20

_LOW = (torch.bfloat16, torch.float16)


def low_precision(fn: Callable, tensors: Sequence[Tensor]) -> bool:
    """Whether ``fn`` on ``tensors`` runs in bf16 / fp16: autocast is on for their device, a tensor is
    bf16 / fp16, or ``fn`` (a module, or a bound method of one) has bf16 / fp16 parameters."""
    if any(t.dtype in _LOW for t in tensors):
        return True
    dev = tensors[0].device.type if tensors else "cpu"
    try:
        if torch.is_autocast_enabled(dev) and torch.get_autocast_dtype(dev) in _LOW:
            return True
    except RuntimeError:  # a device type without autocast (meta: the FLOP count)
        pass
    owner = fn if isinstance(fn, torch.nn.Module) else getattr(fn, "__self__", None)
    if isinstance(owner, torch.nn.Module):
        p = next(owner.parameters(), None)
        return p is not None and p.dtype in _LOW
    return False


def strip_rows(height: int, width: int, align: int, pixels: int | None = None) -> int:
    """Rows per strip: about ``pixels / width`` (default :data:`STRIP_PIXELS`), a positive multiple of
    ``align``, at most ``height``."""
    pixels = STRIP_PIXELS if pixels is None else pixels
    rows = max(align, (pixels // max(width, 1)) // align * align)
    return min(rows, -(-height // align) * align)


def map_row_strips(fn: Callable[..., Tensor], inputs: Sequence[tuple[Tensor, int]], out_factor: int,
                   halo: int, rows: int | None = None) -> Tensor:
    """``fn(*strips)`` evaluated strip by strip; the results written into one output tensor.

    Args:
        fn: maps the strips of ``inputs`` (same order) to a ``(B, C, h / out_factor, W')`` tensor, where
            ``h`` is the strip's height on the reference grid. Must be local in rows (convolutions,
            point-wise ops, per-row warps) with a receptive field of at most ``halo`` reference rows.
        inputs: ``(tensor (B, C_i, H / f_i, W_i), f_i)`` pairs.
        out_factor: the output has ``H / out_factor`` rows.
        halo: reference rows added above and below every strip (rounded up to the alignment).
        rows: reference rows per strip (default :func:`strip_rows`).

    Returns the output ``(B, C, H / out_factor, W')``, equal to ``fn(*inputs)`` when ``halo`` covers the
    receptive field. Meant for eval (no autograd through the stitching copies).
    """
    if not inputs:
        raise ValueError("map_row_strips needs at least one input")
    align = math.lcm(out_factor, *(f for _, f in inputs))
    height = inputs[0][0].shape[-2] * inputs[0][1]
    for t, f in inputs:
        if t.shape[-2] * f != height:
            raise ValueError(f"inputs disagree on the reference height: {t.shape[-2]} rows at factor {f} "
                             f"vs {height} reference rows")
    if height % align:
        raise ValueError(f"reference height {height} is not a multiple of the strips' alignment {align}")
    width = max(t.shape[-1] * f for t, f in inputs)
    halo = -(-int(halo) // align) * align
    if rows is None and height * width <= LOW_PRECISION_WHOLE_PIXELS \
            and low_precision(fn, [t for t, _ in inputs]):
        return fn(*(t for t, _ in inputs))
    if rows is None:  # at least 6 halos per strip: recomputed rows stay within a third of the work
        step = max(strip_rows(height, width, align), -(-MIN_ROWS_PER_HALO * halo // align) * align)
    else:
        step = -(-int(rows) // align) * align
    if step >= height:
        return fn(*(t for t, _ in inputs))
    out: Tensor | None = None
    for r0 in range(0, height, step):
        r1 = min(height, r0 + step)
        a, b = max(0, r0 - halo), min(height, r1 + halo)
        y = fn(*(t[..., a // f: b // f, :] for t, f in inputs))
        if out is None:
            out = y.new_empty(*y.shape[:-2], height // out_factor, y.shape[-1])
        out[..., r0 // out_factor: r1 // out_factor, :] = y[..., (r0 - a) // out_factor: (r1 - a) // out_factor, :]
        del y
    assert out is not None
    return out


def use_strips(module: torch.nn.Module) -> bool:
    """True where ``module`` may take the strip path: eval mode (BatchNorm statistics are fixed), no
    autograd graph wanted, and not being traced or compiled (the strip loop is Python over shapes)."""
    if module.training or torch.is_grad_enabled():
        return False
    return not is_tracing()
