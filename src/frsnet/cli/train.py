"""``frsnet train --config FILE.yaml [key=value ...]``: train (or resume) a model.

The YAML file is read first, then each ``dotted.key=value`` override (values parsed as YAML) wins.
Flags and overrides may come in any order. For several GPUs / processes launch through torchrun:
``torchrun --nproc_per_node N -m frsnet.cli.main train ...`` (docs/training.md).
"""
from __future__ import annotations

import argparse
import json
import os
import sys

from .common import CLIError, OneLineParser, fail


def _add_flags(p: argparse.ArgumentParser) -> None:
    p.add_argument("--config", default=None, metavar="FILE.yaml", help="training config (configs/*.yaml)")
    p.add_argument("--resume", action="store_true", default=None,
                   help="continue from OUT_DIR/checkpoints/last.pt (error if there is none; the config key "
                        "'resume: auto' continues when there is one and starts afresh otherwise)")
    p.add_argument("--resume-from", default=None, metavar="CKPT", help="continue from this checkpoint")
    p.add_argument("--out-dir", default=None, metavar="DIR", help="shortcut for out_dir=DIR")
    p.add_argument("--print-config", action="store_true", default=None,
                   help="print the resolved config and exit")


def add_parser(sub) -> None:
    p = sub.add_parser(
        "train",
        help="train a model from a YAML config (resumable, multi-GPU with torchrun)",
        description="Train a model. The YAML config is read first; key=value overrides (dotted keys, "
                    "e.g. train.steps=2000 'data.size=[96, 192]') win. See docs/training.md.",
    )
    _add_flags(p)
    p.add_argument("overrides", nargs=argparse.REMAINDER, metavar="KEY=VALUE",
                   help="config overrides, e.g. train.lr=5e-4 out_dir=runs/x")
    p.set_defaults(func=run)


def _split(args) -> tuple[argparse.Namespace, list[str]]:
    """Flags given after the first override land in ``overrides`` (REMAINDER): parse them here."""
    flags = OneLineParser(prog="frsnet train", add_help=False)
    _add_flags(flags)
    ns, rest = flags.parse_known_args(args.overrides)
    for k, v in vars(ns).items():
        if v is not None:
            setattr(args, k, v)
    bad = [x for x in rest if "=" not in x]
    if bad:
        raise ValueError(f"unrecognised argument(s) {' '.join(bad)} (overrides are KEY=VALUE)")
    return args, rest


def _preflight(cfg: dict, config_path) -> None:
    """Before building anything: the numbers, the output folder, and no export over an input file."""
    from pathlib import Path

    from .guards import check_output_dir, check_train_config, refuse_overwriting_inputs

    check_train_config(cfg)
    out = Path(str(cfg["out_dir"]))
    check_output_dir(out, "out_dir")
    export = cfg["export"].get("name") or f"{cfg['model']['name']}.safetensors"
    init = cfg.get("init_weights")
    inputs = [config_path, init if init not in (None, "none", "default") else None]
    refuse_overwriting_inputs([out / export, out / "best.safetensors", out / "train.csv", out / "val.csv",
                               out / "val_real.csv"], inputs, hint="choose another out_dir or export.name")


def run(args) -> int:
    from frsnet.train.config import load_config

    try:
        args, overrides = _split(args)
        cfg = load_config(args.config, overrides)
        if args.out_dir is not None:
            cfg["out_dir"] = args.out_dir
        if args.resume:
            cfg["resume"] = True
        if args.resume_from is not None:
            cfg["resume"] = args.resume_from
        if not args.print_config:
            _preflight(cfg, args.config)
    except (ValueError, FileNotFoundError, ModuleNotFoundError, CLIError) as exc:
        return fail(str(exc))
    if args.print_config:
        print(json.dumps(cfg, indent=2))
        return 0
    from frsnet.train.trainer import TrainingError, train

    try:
        summary = train(cfg)
    except (ValueError, FileNotFoundError) as exc:
        return fail(str(exc))
    except TrainingError as exc:
        print(f"frsnet: training stopped: {exc}", file=sys.stderr)
        return 1
    if int(os.environ.get("RANK", 0)) == 0:
        print(json.dumps(summary, default=str))
    return 0
