"""Weights I/O in safetensors with one JSON metadata record. Nothing here ever unpickles a file."""
from __future__ import annotations

import json
import os
from pathlib import Path

import torch
from torch import nn

META_KEY = "frsnet"
BUNDLED_DIR = Path(__file__).resolve().parent / "weights"


def bundled_weights_path(name: str) -> Path | None:
    """The weights file shipped inside the package for model ``name``, or None."""
    p = BUNDLED_DIR / f"{name}.safetensors"
    return p if p.is_file() else None


def list_bundled() -> list[str]:
    return sorted(p.stem for p in BUNDLED_DIR.glob("*.safetensors")) if BUNDLED_DIR.is_dir() else []


def save_weights(model: nn.Module, path: str | os.PathLike, metadata: dict | None = None,
                 dtype: torch.dtype | None = torch.float16) -> None:
    """Write ``model.state_dict()`` (floating tensors cast to ``dtype``; None keeps them) atomically.

    ``metadata`` is merged over ``{"model": model.config["name"], "config": builder kwargs}``.
    """
    from safetensors.torch import save_file

    cfg = dict(getattr(model, "config", {}) or {})
    record = {"model": cfg.pop("name", None), "config": cfg, "format": 1}
    if hasattr(model, "max_disparity"):
        record["max_disparity"] = model.max_disparity
    record.update(metadata or {})
    tensors = {}
    for k, v in model.state_dict().items():
        v = v.detach().cpu()
        if dtype is not None and v.is_floating_point():
            v = v.to(dtype)
        tensors[k] = v.contiguous()
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    from .io.atomic import atomic_path

    with atomic_path(path) as tmp:  # the shared writer: temporary name, umask permissions, rename
        save_file(tensors, str(tmp), metadata={META_KEY: json.dumps(record, sort_keys=True)})


def read_metadata(path: str | os.PathLike) -> dict:
    """The JSON metadata record of a weights file (``{}`` if it has none)."""
    from safetensors import safe_open

    path = Path(path)
    if not path.is_file():
        raise FileNotFoundError(f"weights file not found: {path}")
    try:
        with safe_open(str(path), framework="pt") as f:
            meta = f.metadata() or {}
    except Exception as exc:  # safetensors raises its own error types
        raise ValueError(f"{path} is not a readable safetensors file: {exc}") from exc
    raw = meta.get(META_KEY)
    return json.loads(raw) if raw else {}


def load_weights(model: nn.Module, path: str | os.PathLike, allow_missing: tuple[str, ...] = ()) -> dict:
    """Load weights into ``model`` strictly; returns the metadata record.

    ``allow_missing``: state-dict key prefixes the file may lack (a warm start into a model with new
    modules that start as the identity, ``FRSNet.warm_start_missing``); those keep their initial values.

    Raises ``ValueError`` listing missing / unexpected keys or mismatched shapes, or naming the file
    when a tensor holds NaN or infinite values.
    """
    from safetensors.torch import load_file

    state = load_file(str(path))
    own = model.state_dict()
    missing = sorted(k for k in set(own) - set(state) if not k.startswith(tuple(allow_missing)))
    unexpected = sorted(set(state) - set(own))
    shapes = sorted(k for k in set(own) & set(state) if own[k].shape != state[k].shape)
    if missing or unexpected or shapes:
        parts = []
        if missing:
            parts.append(f"missing keys ({len(missing)}): {', '.join(missing[:20])}")
        if unexpected:
            parts.append(f"unexpected keys ({len(unexpected)}): {', '.join(unexpected[:20])}")
        if shapes:
            parts.append("shape mismatch: " + ", ".join(f"{k} {tuple(state[k].shape)} vs {tuple(own[k].shape)}" for k in shapes[:20]))
        raise ValueError(f"weights {path} do not fit {type(model).__name__}: " + "; ".join(parts))
    bad = sorted(k for k, v in state.items() if v.is_floating_point() and not bool(torch.isfinite(v).all()))
    if bad:  # a diverged run or a corrupt file: it would predict NaN everywhere
        raise ValueError(f"weights {path} contain NaN or infinite values in {len(bad)} tensor(s), e.g. {bad[0]}")
    converted = {k: v.to(own[k].dtype) for k, v in state.items()}
    model.load_state_dict(converted, strict=not allow_missing)  # missing keys were checked above
    return read_metadata(path)
