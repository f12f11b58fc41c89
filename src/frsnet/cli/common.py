"""Options shared by ``predict``, ``train``, ``evaluate`` and ``bench`` (defined once, here)."""
from __future__ import annotations

import argparse
import sys

import torch


class CLIError(Exception):
    """A user-facing error: printed as one line on stderr, exit status 2."""


def fail(message: str, code: int = 2) -> int:
    print(f"frsnet: error: {message}", file=sys.stderr)
    return code


def add_model_options(parser: argparse.ArgumentParser, default_weights: str | None = "default") -> None:
    g = parser.add_argument_group("model")
    from frsnet.registry import DEFAULT_MODEL

    g.add_argument("--model", default=DEFAULT_MODEL, help=f"registered model name (default {DEFAULT_MODEL}; see `frsnet models`)")
    g.add_argument(
        "--weights",
        default=default_weights,
        help="'default' (bundled), 'none' (random init) or a .safetensors path",
    )


def add_device_options(parser: argparse.ArgumentParser) -> None:
    g = parser.add_argument_group("device")
    g.add_argument("--device", default="auto", choices=["auto", "cpu", "cuda"], help="where to run")
    g.add_argument(
        "--precision",
        default="fp32",
        choices=["fp32", "bf16", "fp16"],
        help="autocast precision (bf16 on CPU uses AMX/AVX-512 matrix units where present)",
    )


def add_resize_options(parser: argparse.ArgumentParser) -> None:
    parser.add_argument(
        "--max-side",
        type=int,
        default=None,
        metavar="N",
        help="downscale inputs whose longer side exceeds N, predict, scale disparity back",
    )


def resolve_device(name: str) -> torch.device:
    if name == "auto":
        return torch.device("cuda" if torch.cuda.is_available() else "cpu")
    if name == "cuda" and not torch.cuda.is_available():
        raise CLIError("--device cuda requested but no CUDA device is available")
    return torch.device(name)


def autocast_dtype(precision: str) -> torch.dtype | None:
    return {"fp32": None, "bf16": torch.bfloat16, "fp16": torch.float16}[precision]


def resolve_weights(value: str | None) -> str | None:
    if value is None or str(value).lower() in ("none", "random", ""):
        return None
    return value
