"""What this CPU's arithmetic can do, for choosing a precision.

bf16 pays on a CPU only where it has bf16 instructions (AVX-512 BF16, or AMX tiles): there bf16 autocast
trains 1.35-1.38x faster than fp32 and native bf16 inference runs 2.2x faster (docs/training.md,
docs/deploy.md). Without them (an AVX2-only CPU) PyTorch emulates bf16 by converting around fp32 kernels:
training 1.2x slower, inference ~11x slower (docs/deploy.md, session 34).
"""
from __future__ import annotations

import torch


def cpu_has_bf16() -> bool:
    """Whether this CPU has bf16 arithmetic (AVX-512 BF16 or AMX tiles)."""
    cpu = getattr(torch, "cpu", None)
    for probe in ("_is_avx512_bf16_supported", "_is_amx_tile_supported"):
        try:
            if getattr(cpu, probe)():
                return True
        except (AttributeError, RuntimeError):  # older torch, or not an x86 build
            continue
    return False


class SlowPrecisionWarning(UserWarning):
    """A precision was asked for that this CPU can only emulate (bf16 without bf16 instructions)."""


def warn_if_emulated(precision: str, device: torch.device | str = "cpu", stacklevel: int = 2) -> bool:
    """Warn (:class:`SlowPrecisionWarning`) when ``precision`` is a bf16 one and ``device`` a CPU without
    bf16 arithmetic, and say so: returns whether it warned."""
    if not str(precision).startswith("bf16") or torch.device(device).type != "cpu" or cpu_has_bf16():
        return False
    import warnings

    warnings.warn(f"precision {precision}: this CPU has no bf16 arithmetic (AVX-512 BF16 or AMX), so bf16 is "
                  "emulated and runs several times slower than fp32 here (~11x for inference on an AVX2 CPU, "
                  "docs/deploy.md); fp32 is the fast choice on this machine", SlowPrecisionWarning,
                  stacklevel=stacklevel + 1)
    return True
