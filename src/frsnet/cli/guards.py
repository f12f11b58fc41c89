"""Checks the writing subcommands make before any work (one-line :class:`CLIError`, exit 2).

* :func:`check_number`: a numeric option is finite and in range (NaN compares false with
  everything, so ``x <= 0`` alone lets it through).
* :func:`check_output_dir`: an output folder is, or can be created as, a writable directory.
* :func:`refuse_overwriting_inputs`: no destination is the same file as an input, whether by name,
  through a symbolic link or as a hard link (``st_dev``/``st_ino`` of existing files and resolved
  paths are compared).
* :func:`check_train_config`: the numbers of a resolved training config.
"""
from __future__ import annotations

import math
import os
from pathlib import Path
from typing import Iterable

from .common import CLIError


def check_number(option: str, value, *, low=None, low_open: bool = False, high=None, integer: bool = False,
                 allow_none: bool = True) -> None:
    """``CLIError`` naming ``option`` unless ``value`` is a finite number in ``[low, high]``
    (``(low, high]`` with ``low_open``); ``None`` passes when ``allow_none``."""
    if value is None and allow_none:
        return
    kind = "an integer" if integer else "a finite number"
    ok = isinstance(value, (int, float)) and not isinstance(value, bool)
    ok = ok and (isinstance(value, int) if integer else math.isfinite(value))
    rng = ""
    if low is not None:
        rng = f" > {low:g}" if low_open else f" >= {low:g}"
        ok = ok and (value > low if low_open else value >= low)
    if high is not None:
        rng += f"{' and' if rng else ''} <= {high:g}"
        ok = ok and value <= high
    if not ok:
        raise CLIError(f"{option} must be {kind}{rng}, got {value!r}")


def check_output_dir(path: str | os.PathLike, option: str) -> None:
    """``CLIError`` unless ``path`` is a writable directory or can be created as one (nothing is created)."""
    path = Path(path)
    if path.exists():
        if not path.is_dir():
            raise CLIError(f"{option} {path}: exists and is not a directory")
        if not os.access(path, os.W_OK | os.X_OK):
            raise CLIError(f"{option} {path}: directory is not writable")
        return
    parent = path.absolute().parent
    while not parent.exists():
        if parent.is_symlink():
            raise CLIError(f"{option} {path}: {parent} is a dangling symbolic link")
        parent = parent.parent
    if not parent.is_dir():
        raise CLIError(f"{option} {path}: {parent} is a file, not a directory")
    if not os.access(parent, os.W_OK | os.X_OK):
        raise CLIError(f"{option} {path}: cannot create it, {parent} is not writable")


def _identities(path: Path) -> set:
    ids = set()
    for stat in (os.stat, os.lstat):
        try:
            st = stat(path)
        except OSError:
            continue
        ids.add((st.st_dev, st.st_ino))
    return ids


def refuse_overwriting_inputs(destinations: Iterable[str | os.PathLike], inputs: Iterable[str | os.PathLike],
                              hint: str = "choose another output folder") -> None:
    """``CLIError`` naming the first destination that is (or would replace) one of ``inputs``."""
    by_id: dict = {}
    by_real: dict = {}
    for p in inputs:
        if p is None:
            continue
        p = Path(p)
        try:
            st = os.stat(p)
        except OSError:
            continue
        by_id.setdefault((st.st_dev, st.st_ino), p)
        by_real.setdefault(os.path.realpath(p), p)
    if not by_id:
        return
    for d in destinations:
        d = Path(d)
        hit = by_real.get(os.path.realpath(d))
        if hit is None and os.path.lexists(d):
            hit = next((by_id[i] for i in _identities(d) if i in by_id), None)
        if hit is not None:
            same = "" if os.path.abspath(hit) == os.path.abspath(d) else f" (the same file as {hit})"
            raise CLIError(f"{d}: output would replace an input{same}; {hint}")


def check_train_config(cfg: dict) -> None:
    """Range checks the config loader leaves out: NaN/inf, booleans and negatives in the numbers."""
    t = cfg.get("train", {})
    check_number("train.lr", t.get("lr"), low=0, low_open=True, allow_none=False)
    for key in ("steps", "batch_size", "log_every", "checkpoint_every", "epochs"):
        check_number(f"train.{key}", t.get(key), low=1, integer=True)
    for key in ("max_nonfinite", "num_workers", "keep_checkpoints", "seed"):
        check_number(f"train.{key}", t.get(key), low=0, integer=True)
    check_number("train.num_threads", t.get("num_threads"), low=1, integer=True)
    check_number("train.weight_decay", t.get("weight_decay"), low=0)
    check_number("train.gamma", t.get("gamma"), low=0, low_open=True)
    check_number("train.grad_clip", t.get("grad_clip"), low=0)
    betas = t.get("betas")
    if not (isinstance(betas, (list, tuple)) and len(betas) == 2):
        raise CLIError(f"train.betas must be [beta1, beta2], got {betas!r}")
    for b in betas:
        check_number("train.betas", b, low=0, high=1, allow_none=False)
    for key in ("milestones", "milestone_epochs"):
        for m in t.get(key) or []:
            check_number(f"train.{key}", m, low=0, integer=True, allow_none=False)
    for sect in ("data", "val"):
        d = cfg.get(sect) or {}
        check_number(f"{sect}.length", d.get("length"), low=1, integer=True)
        check_number(f"{sect}.seed", d.get("seed"), low=0, integer=True)
        md = d.get("max_disp")
        for x in (md if isinstance(md, (list, tuple)) else [md]):
            check_number(f"{sect}.max_disp", x, low=0, low_open=True)
        check_number(f"{sect}.limit", d.get("limit"), low=1, integer=True)
    v = cfg.get("val") or {}
    check_number("val.every", v.get("every"), low=0, integer=True)
    check_number("val.batch_size", v.get("batch_size"), low=1, integer=True)
    check_number("loss.max_disp", (cfg.get("loss") or {}).get("max_disp"), low=0, low_open=True)


def dataset_files(dataset) -> list[Path]:
    """The files a dataset's ``samples`` records name (images, ground truth, masks, calibration)."""
    files: list[Path] = []
    for rec in getattr(dataset, "samples", None) or []:
        fields = list(rec) if isinstance(rec, (tuple, list)) else [rec]
        for f in fields:
            if isinstance(f, dict):
                fields.extend(f.values())
            elif isinstance(f, Path):
                files.append(f)
    for attr in ("manifest",):
        p = getattr(dataset, attr, None)
        if isinstance(p, Path):
            files.append(p)
    return files
