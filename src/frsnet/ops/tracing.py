"""Whether the current call is being traced or compiled (torch.compile, torch.export, the ONNX exporter).

Code that is plain Python over shapes or values — the strip loop of :mod:`frsnet.ops.strips`, the
models' data-dependent input checks — takes its traceable path while this is true.
"""
from __future__ import annotations

import torch


def is_tracing() -> bool:
    """True inside ``torch.compile`` / ``torch.export`` / ``torch.onnx.export`` / ``torch.jit.trace``."""
    return torch.compiler.is_compiling() or torch.jit.is_tracing()
