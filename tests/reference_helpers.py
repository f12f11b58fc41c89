"""Pieces that several test files share: of the explicit-loop references, and loading a script."""
from __future__ import annotations

import math


def sample_row(row, x):
    """Linear interpolation of ``row`` along its last axis at ``x`` (a 1-D list, or a ``(W,)`` / ``(C, W)``
    tensor); ``None`` outside ``[0, W-1]`` (the warp's convention: no extrapolation)."""
    w = len(row) if isinstance(row, list) else row.shape[-1]
    if x < 0 or x > w - 1:
        return None
    x0 = min(int(math.floor(x)), w - 1)
    x1 = min(x0 + 1, w - 1)
    t = x - x0
    a, b = (row[x0], row[x1]) if isinstance(row, list) else (row[..., x0], row[..., x1])
    return a * (1 - t) + b * t


def load_script(name: str):
    """``scripts/<name>.py`` imported as a module (the scripts folder is not a package)."""
    import importlib.util
    from pathlib import Path

    path = Path(__file__).resolve().parents[1] / "scripts" / f"{name}.py"
    spec = importlib.util.spec_from_file_location(name, path)
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod
