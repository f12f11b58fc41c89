"""Entry point of the ``frsnet`` console script.

Each subcommand lives in its own module exposing ``add_parser(subparsers)`` and
``run(args) -> int``. Modules are imported lazily so that ``frsnet --help`` stays
fast and an optional dependency of one subcommand never breaks the others.
"""
from __future__ import annotations

import argparse
import importlib
import sys

# subcommand name -> module under frsnet.cli
SUBCOMMANDS = {
    "predict": "predict",
    "train": "train",
    "evaluate": "evaluate",
    "bench": "bench",
    "synth": "synth",
    "pseudo-gt": "pseudo_gt",
    "models": "models",
}


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="frsnet",
        description="FRSNet: fast, memory-lean, scalable deep stereo matching (iCFR).",
    )
    from frsnet import __version__

    parser.add_argument("--version", action="version", version=f"frsnet {__version__}")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")
    for name, module in SUBCOMMANDS.items():
        try:
            mod = importlib.import_module(f"frsnet.cli.{module}")
        except ModuleNotFoundError as exc:  # subcommand not built yet / optional dep missing
            if exc.name and exc.name.startswith("frsnet.cli."):
                continue
            raise
        mod.add_parser(sub)
    return parser


def main(argv: list[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    if not getattr(args, "func", None):
        parser.print_help()
        return 2
    from frsnet.cli.common import CLIError, fail

    try:
        return int(args.func(args) or 0)
    except CLIError as exc:  # user errors from any subcommand: one line on stderr, exit 2
        return fail(str(exc))
    except KeyboardInterrupt:
        print("frsnet: interrupted", file=sys.stderr)
        return 130


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
