"""Resumable checkpoints: atomic ``torch.save`` files of plain tensors and data, and RNG state.

A checkpoint is a dict with ``format == CKPT_FORMAT``; it is written to a temporary name, fsynced and
renamed, and read back with ``torch.load(weights_only=True)`` — only ever files this program wrote.
"""
from __future__ import annotations

import os
import random
from pathlib import Path

import numpy as np
import torch

CKPT_FORMAT = 1


def _rng_state() -> dict:
    np_state = np.random.get_state()
    st = {
        "torch": torch.get_rng_state(),
        "numpy_keys": torch.from_numpy(np_state[1].astype(np.int64)),
        "numpy_pos": int(np_state[2]), "numpy_has_gauss": int(np_state[3]), "numpy_gauss": float(np_state[4]),
        "python": [list(x) if isinstance(x, tuple) else x for x in random.getstate()],
    }
    if torch.cuda.is_available() and torch.cuda.is_initialized():
        st["cuda"] = torch.cuda.get_rng_state()
    return st


def _set_rng_state(st: dict) -> None:
    torch.set_rng_state(st["torch"])
    np.random.set_state(("MT19937", st["numpy_keys"].numpy().astype(np.uint32), st["numpy_pos"],
                         st["numpy_has_gauss"], st["numpy_gauss"]))
    py = st["python"]
    random.setstate((py[0], tuple(py[1]), py[2]))
    if "cuda" in st and torch.cuda.is_available():
        torch.cuda.set_rng_state(st["cuda"])


def save_checkpoint(path: Path, payload: dict) -> None:
    """``torch.save`` to a temporary file in the same folder, fsync, then atomic rename."""
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(f".{path.name}.{os.getpid()}.tmp")
    try:
        with open(tmp, "wb") as f:
            torch.save(payload, f)
            f.flush()
            os.fsync(f.fileno())
        os.replace(tmp, path)
    finally:
        if tmp.exists():
            tmp.unlink()


def load_checkpoint(path: Path) -> dict:
    """Read a checkpoint written by :func:`save_checkpoint` (``weights_only=True``: no code runs)."""
    if not path.is_file():
        raise FileNotFoundError(f"checkpoint not found: {path}")
    try:
        ck = torch.load(path, map_location="cpu", weights_only=True)
    except Exception as exc:  # torch's message suggests weights_only=False: never do that here
        kind = "it holds objects other than tensors and plain data (a pickle we will not run)" \
            if "weights_only" in str(exc) or "Unpickl" in type(exc).__name__ else type(exc).__name__
        raise ValueError(f"{path} is not a readable frsnet checkpoint: {kind}") from None
    if not isinstance(ck, dict) or ck.get("format") != CKPT_FORMAT:
        raise ValueError(f"{path} is not a frsnet training checkpoint (format {CKPT_FORMAT})")
    return ck


def param_checksum(model: torch.nn.Module) -> str:
    """A hex digest of every parameter (bit-exact comparison across ranks).

    Buffers are left out on purpose: BatchNorm running statistics are updated from each rank's own
    batch (DDP re-broadcasts rank 0's before every forward, and rank 0's are the ones saved).
    """
    import hashlib

    h = hashlib.sha256()
    for k, v in sorted(model.named_parameters()):
        h.update(k.encode())
        h.update(v.detach().cpu().contiguous().view(-1).view(torch.uint8).numpy().tobytes()
                 if v.numel() else b"")
    return h.hexdigest()
