"""Training configuration: defaults, a YAML file over them, then ``key=value`` overrides (dotted keys).

The resolved config is a plain nested dict (JSON-ready); it is stored in checkpoints and, as the
``recipe``, in exported weights. Only this module and the CLI read it; the trainer's parts take
explicit arguments. See docs/training.md for every key.
"""
from __future__ import annotations

import copy
import math
import os
import re
from pathlib import Path

from .schedule import SCHEDULES
from .seeding import DEFAULTS as SEEDING_DEFAULTS

DEFAULTS: dict = {
    "model": {"name": "frsnet_aa", "overrides": {}},
    "init_weights": None,          # None | "default" | path to .safetensors (warm start)
    "data": {
        "name": "synthetic",       # synthetic | sceneflow | kitti2012 | kitti2015 | kitti | middlebury | folder | pseudo_gt
        "root": None,              # dataset root (real data sets)
        "split": "train",
        "size": [96, 192],         # synthetic: rendered (H, W)
        "mode": "mixed",           # synthetic: layers | photo | mixed
        "length": 10000,           # synthetic: pairs per epoch
        "seed": 0,                 # synthetic: generator seed
        "max_disp": None,          # synthetic: px; None = the generator's default for the width
        "crop": None,              # [H, W] random crop (real data sets)
        "crops": None,             # [[H, W], ...]: each batch cut to one of these shapes, drawn per batch (data.py)
        "color_jitter": None,      # asymmetric colour jitter; null: on for real data, off for synthetic
        "vflip": 0.0,              # probability of flipping both views vertically
        "limit": None,             # real data sets: use at most this many pairs (evenly spaced)
        "options": {},             # extra keyword arguments for build_dataset
        "real": None,              # {sources: [auto], prob: 0.2, scale: [0.25, 0.6], max_disp: null, jitter: true}:
                                   # windows of real pairs with ground truth mixed in (frsnet/data/mix.py)
    },
    "val": {
        "name": "synthetic",       # same keys as data; None disables validation
        "root": None,
        "split": "val",
        "size": [96, 192],
        "mode": "mixed",
        "length": 16,
        "seed": 100000,            # a different seed: held-out pairs
        "max_disp": None,
        "crop": None,
        "limit": None,             # real data sets: validate on at most this many pairs (evenly spaced)
        "options": {},
        "every": 500,              # steps between validations (0: only at the end)
        "batch_size": 1,
    },
    # a second validation on real pairs listed in an index manifest (frsnet.data.index), at every
    # validation (val.every) and at the end; validation only, never trained on. root: null disables it.
    "val_real": {
        "root": None,              # data root holding the manifest, e.g. ../shared/devval
        "manifest": "INDEX.tsv",   # manifest file name in root
        "limit": 8,                # at most this many pairs (shared out between dataset groups); null: all
        "max_side": 384,           # the network sees each pair scaled to this longer side; null: full size
        "passes": 1,               # 2: two-pass inference (what frsnet predict ships) for FRSNets
    },
    "train": {
        "steps": 1000,             # total optimiser steps (wins over epochs when both are set)
        "epochs": None,
        "batch_size": 4,
        "accumulate": 1,           # micro-batches of batch_size per optimiser step (effective batch = product)
        "lr": 1e-3,                # paper §4
        "betas": [0.9, 0.999],
        "weight_decay": 0.0,
        "adam": "auto",            # auto (fused: one kernel over all tensors, where torch has it for the device:
                                   # 4x faster than the loop on the CPU, ~2.5 % of a campaign step) | loop
        "milestones": [],          # steps at which the lr is multiplied by gamma
        "milestone_epochs": [],    # the same in epochs (converted to steps)
        "gamma": 0.5,              # paper: halving
        "schedule": "step",        # step (milestones x gamma) | cosine (frsnet.train.schedule)
        "warmup": 0,               # steps of linear warm-up to lr (either schedule)
        "min_lr": 0.0,             # cosine: the floor, as a fraction of lr
        "precision": "auto",       # auto (fp16 on CUDA; on a CPU bf16 where it has AVX-512 BF16 / AMX, else fp32) | fp32 | bf16 | fp16
        "grad_clip": 10.0,         # max global grad norm; 0/None disables
        "max_nonfinite": 20,       # stop after this many consecutive non-finite losses
        "num_threads": None,       # torch.set_num_threads
        "tune_malloc": True,       # glibc malloc keeps freed memory (frsnet/allocator.py): ~1.25x pairs/s on a CPU
        "channels_last": False,    # model and images in channels_last memory (NHWC): 1.06-1.19x pairs/s of the
                                   # campaign recipe on the AMD CPU (docs/training.md); same numbers up to rounding
        "num_workers": 0,
        "seed": 0,
        "device": "auto",          # auto | cpu | cuda
        "sync_bn": False,          # SyncBatchNorm under DDP
        "log_every": 10,
        "checkpoint_every": 100,
        "keep_checkpoints": 2,     # step-numbered checkpoints kept besides last.pt
        "max_seconds": None,       # wall-clock budget: checkpoint, validate and export, then stop
        "freeze_bn": False,        # BatchNorm in eval mode throughout (fixed statistics; affine still learns)
        "recalibrate_bn": 0,       # N > 0: validate and export a copy whose BatchNorm statistics are the mean
                                   # over N training batches (frsnet.train.batchnorm), not the running average
        "trainable": None,         # parameter-name prefixes (or patterns: *offset_mask*) to train, e.g. [refinement]
        "lr_mult": {},             # {name prefix or pattern: factor} on lr, e.g. {upsamplers.: 10} (trainable.py)
        "ema": 0.0,                # decay of a weight EMA (frsnet.train.ema), e.g. 0.99; 0 disables it.
                                   # Every export also writes <stem>_ema[_step<N>].safetensors
    },
    # edge_weight: pixels within edge_radius px of a ground-truth depth edge weigh 1 + edge_weight (0: off)
    # ce_weight: cross-entropy of each head's hypothesis scores against the two-hot true residual,
    # times the output's own weight (0: off; frsnet.train.loss)
    "loss": {"weights": {}, "max_disp": None, "gt_resize": "auto", "beta": 1.0, "edge_weight": 0.0, "edge_radius": 8,
             "ce_weight": 0.0},
    # seeded training (frsnet.train.seeding): with probability prob a batch starts the iCFR loop at
    # init_scale from a corrupted ground truth, so the finer heads learn to correct a prior
    "seeding": dict(SEEDING_DEFAULTS),
    "out_dir": "runs/train",
    "resume": False,               # False | "auto" | path to a checkpoint
    "log": {"tensorboard": True, "csv": True, "progress": True},
    # name: file of the exported weights (default <model>.safetensors); snapshots: also keep
    # <stem>_step<N>.safetensors at every validation (checkpoints chosen later on real pairs)
    "export": {"name": None, "dtype": "float16", "snapshots": False},
    "debug": {"checksum_file": None},  # tests: each rank writes its parameter checksum here ({rank} is expanded)
}


_OPEN = ("overrides", "weights", "options")  # mappings that accept any key


def deep_update(base: dict, other: dict, path: str = "") -> dict:
    """Merge ``other`` into a copy of ``base``; unknown keys raise ``ValueError`` (typos fail loudly).

    Dict-valued keys that are open mappings (``overrides``, ``weights``, ``options``) accept any key.
    """
    out = copy.deepcopy(base)
    for k, v in (other or {}).items():
        key = f"{path}{k}"
        if k not in out and path.rstrip(".").split(".")[-1] not in _OPEN:
            raise ValueError(f"unknown config key {key!r}")
        if isinstance(out.get(k), dict) and isinstance(v, dict) and k not in _OPEN:
            out[k] = deep_update(out[k], v, key + ".")
        else:
            out[k] = copy.deepcopy(v)
    return out


_FLOAT = re.compile(r"^[-+]?(\d+\.?\d*|\.\d+)([eE][-+]?\d+)?$")


def _numbers(value):
    """YAML 1.1 reads ``1e-3`` (no dot) as a string; such strings become floats, recursively."""
    if isinstance(value, str) and _FLOAT.match(value.strip()):
        return float(value)
    if isinstance(value, dict):
        return {k: _numbers(v) for k, v in value.items()}
    if isinstance(value, list):
        return [_numbers(v) for v in value]
    return value


def parse_value(text: str):
    """A ``key=value`` value as YAML (``3`` → int, ``[1, 2]`` → list, ``null`` → None, else str)."""
    import yaml

    try:
        return _numbers(yaml.safe_load(text))
    except yaml.YAMLError:
        return text


def apply_override(cfg: dict, item: str) -> None:
    """Apply one ``dotted.key=value`` in place (unknown keys raise ``ValueError``)."""
    if "=" not in item:
        raise ValueError(f"override {item!r} is not of the form key=value")
    key, text = item.split("=", 1)
    parts = key.strip().split(".")
    if not all(parts):
        raise ValueError(f"bad override key {key!r}")
    node, is_open = cfg, False
    for i, p in enumerate(parts[:-1]):
        if isinstance(node.get(p), dict):
            node = node[p]
        elif is_open:
            node = node.setdefault(p, {})
        else:
            raise ValueError(f"unknown config key {'.'.join(parts[: i + 1])!r} in override {item!r}")
        is_open = is_open or p in _OPEN
    if parts[-1] not in node and not is_open:
        raise ValueError(f"unknown config key {key.strip()!r} in override {item!r}")
    node[parts[-1]] = parse_value(text)


def load_config(path: str | os.PathLike | None = None, overrides: list[str] | None = None) -> dict:
    """Defaults ← YAML file (may ``base: other.yaml``, relative to it) ← ``key=value`` overrides."""
    cfg = copy.deepcopy(DEFAULTS)
    if path is not None:
        cfg = deep_update(cfg, _read_yaml(Path(path)))
    for item in overrides or []:
        apply_override(cfg, item)
    validate(cfg)
    return cfg


def _read_yaml(path: Path, depth: int = 0) -> dict:
    try:
        import yaml
    except ModuleNotFoundError:  # pragma: no cover
        raise ModuleNotFoundError("training configs need PyYAML: pip install pyyaml") from None
    if not path.is_file():
        raise FileNotFoundError(f"config file not found: {path}")
    with open(path, encoding="utf-8") as f:
        try:
            data = yaml.safe_load(f) or {}
        except yaml.YAMLError as exc:
            raise ValueError(f"{path}: not valid YAML: {exc}") from exc
        except UnicodeDecodeError:
            raise ValueError(f"{path}: not a text file (a config is YAML text)") from None
    if not isinstance(data, dict):
        raise ValueError(f"{path}: a config must be a mapping, got {type(data).__name__}")
    data = _numbers(data)
    base = data.pop("base", None)
    if base is not None:
        if depth > 8:
            raise ValueError(f"{path}: 'base' chain too deep")
        parent = _read_yaml((path.parent / base).resolve(), depth + 1)
        return deep_update(deep_update(DEFAULTS, parent), data)
    return data


def validate(cfg: dict) -> None:
    """Type and range checks with messages naming the key."""
    t = cfg["train"]
    for key in ("steps", "batch_size", "accumulate", "log_every", "checkpoint_every"):
        v = t[key]
        if v is not None and (not isinstance(v, int) or v < 1):
            raise ValueError(f"train.{key} must be a positive integer, got {v!r}")
    if t["epochs"] is not None and (not isinstance(t["epochs"], int) or t["epochs"] < 1):
        raise ValueError(f"train.epochs must be a positive integer or null, got {t['epochs']!r}")
    for key in ("lr", "gamma"):
        v = t[key]
        if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v) or v <= 0:
            raise ValueError(f"train.{key} must be a positive finite number, got {v!r}")
    if t["schedule"] not in SCHEDULES:
        raise ValueError(f"train.schedule must be one of {'|'.join(SCHEDULES)}, got {t['schedule']!r}")
    w = t["warmup"]
    if isinstance(w, bool) or not isinstance(w, int) or w < 0:
        raise ValueError(f"train.warmup must be a number of steps >= 0, got {w!r}")
    mn = t["min_lr"]
    if isinstance(mn, bool) or not isinstance(mn, (int, float)) or not math.isfinite(mn) or not 0 <= mn <= 1:
        raise ValueError(f"train.min_lr must be a fraction of train.lr in [0, 1], got {mn!r}")
    ms = t.get("max_seconds")
    if ms is not None and (isinstance(ms, bool) or not isinstance(ms, (int, float)) or not math.isfinite(ms)
                           or ms <= 0):
        raise ValueError(f"train.max_seconds must be a positive number of seconds or null, got {ms!r}")
    if not isinstance(t.get("freeze_bn"), bool):
        raise ValueError(f"train.freeze_bn must be true or false, got {t.get('freeze_bn')!r}")
    if not isinstance(t.get("channels_last"), bool):
        raise ValueError(f"train.channels_last must be true or false, got {t.get('channels_last')!r}")
    rb = t.get("recalibrate_bn")
    if isinstance(rb, bool) or not isinstance(rb, int) or rb < 0:
        raise ValueError(f"train.recalibrate_bn must be a number of batches >= 0 (0: off), got {rb!r}")
    if rb and t["freeze_bn"]:
        raise ValueError("train.recalibrate_bn needs BatchNorm statistics that move: not with train.freeze_bn")
    tr = t.get("trainable")
    if tr is not None and (not isinstance(tr, (list, tuple)) or not tr
                           or not all(isinstance(x, str) and x for x in tr)):
        raise ValueError(f"train.trainable must be null or a non-empty list of parameter-name prefixes, got {tr!r}")
    lm = t.get("lr_mult")
    if lm is not None and (not isinstance(lm, dict) or not all(
            isinstance(k, str) and k and not isinstance(v, bool) and isinstance(v, (int, float))
            and math.isfinite(v) and v > 0 for k, v in lm.items())):
        raise ValueError(f"train.lr_mult must map parameter-name prefixes to positive factors, got {lm!r}")
    e = t.get("ema")
    if isinstance(e, bool) or not isinstance(e, (int, float)) or not math.isfinite(e) or not 0 <= e < 1:
        raise ValueError(f"train.ema must be a decay in [0, 1) (0 disables it), got {e!r}")
    if t["precision"] not in ("auto", "fp32", "bf16", "fp16"):
        raise ValueError(f"train.precision must be auto|fp32|bf16|fp16, got {t['precision']!r}")
    if t["device"] not in ("auto", "cpu", "cuda"):
        raise ValueError(f"train.device must be auto|cpu|cuda, got {t['device']!r}")
    if cfg["loss"]["gt_resize"] not in ("auto", "nearest", "area"):
        raise ValueError(f"loss.gt_resize must be auto|nearest|area, got {cfg['loss']['gt_resize']!r}")
    b = cfg["loss"]["beta"]
    if isinstance(b, bool) or not isinstance(b, (int, float)) or not math.isfinite(b) or b < 0:
        raise ValueError(f"loss.beta must be a finite number >= 0 (px of each scale; 0 = L1), got {b!r}")
    ew, er = cfg["loss"]["edge_weight"], cfg["loss"]["edge_radius"]
    if isinstance(ew, bool) or not isinstance(ew, (int, float)) or not math.isfinite(ew) or ew < 0:
        raise ValueError(f"loss.edge_weight must be a finite number >= 0 (0 = off), got {ew!r}")
    if isinstance(er, bool) or not isinstance(er, int) or er < 0:
        raise ValueError(f"loss.edge_radius must be an integer >= 0 (px), got {er!r}")
    cw = cfg["loss"]["ce_weight"]
    if isinstance(cw, bool) or not isinstance(cw, (int, float)) or not math.isfinite(cw) or cw < 0:
        raise ValueError(f"loss.ce_weight must be a finite number >= 0 (0 = off), got {cw!r}")
    for sect in ("data", "val"):
        d = cfg[sect]
        if d.get("name") in (None, "none") and sect == "data":
            raise ValueError("data.name is required")
        for key in ("size", "crop"):
            v = d.get(key)
            if v is not None and (not isinstance(v, (list, tuple)) or len(v) != 2
                                  or not all(isinstance(x, int) and x > 0 for x in v)):
                raise ValueError(f"{sect}.{key} must be [H, W] positive integers, got {v!r}")
    d = cfg["data"]
    crops = d.get("crops")
    if crops is not None:
        if (not isinstance(crops, (list, tuple)) or not crops
                or not all(isinstance(c, (list, tuple)) and len(c) == 2
                           and all(isinstance(x, int) and not isinstance(x, bool) and x > 0 for x in c) for c in crops)):
            raise ValueError(f"data.crops must be a non-empty list of [H, W] positive integers, got {crops!r}")
        bound = d.get("crop") or (d.get("size") if str(d.get("name")).lower() == "synthetic" else None)
        if bound is None:
            raise ValueError("data.crops needs items of one size to cut from: set data.crop=[H, W] "
                             "(at least every shape of data.crops)")
        if any(c[0] > bound[0] or c[1] > bound[1] for c in crops):
            raise ValueError(f"every shape of data.crops must fit the items ({list(bound)}), got {crops!r}")
    vr = cfg.get("val_real")
    if vr is not None:
        if not isinstance(vr, dict):
            raise ValueError(f"val_real must be a mapping (root, manifest, limit, max_side) or null, got {vr!r}")
        if vr.get("passes", 1) not in (1, 2, None):
            raise ValueError(f"val_real.passes must be 1 or 2, got {vr.get('passes')!r}")
        for key, lo in (("limit", 1), ("max_side", 16)):
            x = vr.get(key)
            if x is not None and (not isinstance(x, int) or isinstance(x, bool) or x < lo):
                raise ValueError(f"val_real.{key} must be an integer >= {lo} or null, got {x!r}")
        if vr.get("root") is not None and not isinstance(vr["root"], str):
            raise ValueError(f"val_real.root must be a directory path or null, got {vr['root']!r}")
    from .seeding import check_config as check_seeding

    check_seeding(cfg["seeding"])
    r = cfg["resume"]
    if not (r in (False, None, "auto", True) or isinstance(r, str)):
        raise ValueError(f"resume must be false, 'auto' or a checkpoint path, got {r!r}")
