"""Entry point of the ``frsnet`` console script.

Each subcommand lives in its own module exposing ``add_parser(subparsers)`` and
``run(args) -> int``. Modules are imported lazily so that ``frsnet --help`` stays
fast and an optional dependency of one subcommand never breaks the others.
"""
from __future__ import annotations

import argparse
import contextlib
import importlib
import signal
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
    "export": "export",
    "calibrate": "calibrate",
}


def build_parser() -> argparse.ArgumentParser:
    from frsnet.cli.common import OneLineParser

    parser = OneLineParser(
        prog="frsnet",
        description="FRSNet: fast, memory-lean, scalable deep stereo matching (iCFR).",
    )
    from frsnet import __version__

    parser.add_argument("--version", action="version", version=f"frsnet {__version__}")
    parser.add_argument("--debug", action="store_true",
                        help="show the Python traceback of an internal error (default: one line, exit 1)")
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


class Terminated(KeyboardInterrupt):
    """SIGTERM, raised like Ctrl-C so that every ``finally`` / ``except BaseException`` removes its
    temporary files (Python's default for SIGTERM is to die on the spot)."""


def _on_sigterm(signum, frame):
    raise Terminated()


@contextlib.contextmanager
def _sigterm_raises():
    try:
        previous = signal.signal(signal.SIGTERM, _on_sigterm)
    except ValueError:  # not the main thread: leave signals alone
        yield
        return
    try:
        yield
    finally:
        signal.signal(signal.SIGTERM, previous)


@contextlib.contextmanager
def _one_line_warnings():
    """The library's advice to the user (:class:`frsnet.cpu.SlowPrecisionWarning`) as one ``frsnet: warning:``
    line on stderr, not Python's two-line file:line form; every other warning as Python shows it."""
    import warnings

    from frsnet.cpu import SlowPrecisionWarning

    shown = warnings.showwarning

    def show(message, category, filename, lineno, file=None, line=None):
        if issubclass(category, SlowPrecisionWarning):
            print(f"frsnet: warning: {message}", file=sys.stderr)
        else:
            shown(message, category, filename, lineno, file, line)

    warnings.showwarning = show
    try:
        yield
    finally:
        warnings.showwarning = shown


def main(argv: list[str] | None = None) -> int:
    parser = build_parser()
    try:
        args = parser.parse_args(argv)
    except SystemExit as exc:  # --help, --version, usage errors (one line, exit 2)
        return exc.code if isinstance(exc.code, int) else (0 if exc.code is None else 2)
    if not getattr(args, "func", None):
        parser.print_help()
        return 2
    from frsnet.cli.common import CLIError, fail
    from frsnet.io.atomic import remove_own_temps

    try:
        with _sigterm_raises(), _one_line_warnings():
            return int(args.func(args) or 0)
    except CLIError as exc:  # user errors from any subcommand: one line on stderr, exit 2
        return fail(str(exc))
    except Terminated:
        remove_own_temps()  # what a writer staged but had not yet put in its own clean-up (io/atomic.py)
        print("frsnet: terminated", file=sys.stderr)
        return 143
    except KeyboardInterrupt:
        remove_own_temps()
        print("frsnet: interrupted", file=sys.stderr)
        return 130
    except Exception as exc:  # a bug or an unforeseen failure: one line and a hint, not a traceback
        if args.debug:
            raise
        msg = " ".join(str(exc).split()) or "no message"
        print(f"frsnet: internal error: {type(exc).__name__}: {msg} (rerun with `frsnet --debug "
              f"{args.command} ...` for the traceback, and please report it)", file=sys.stderr)
        return 1


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
