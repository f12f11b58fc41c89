"""Run ``frsnet`` subcommands in this process (no interpreter start-up per call).

A subprocess costs a few seconds of ``import torch`` per call; the tests that check many error
cases of one subcommand call :func:`frsnet.cli.main.main` directly and read what it printed. Each
test file keeps at least one real subprocess run of the console entry point.
"""
from __future__ import annotations

import contextlib
import io
from types import SimpleNamespace


def run_inprocess(*argv) -> SimpleNamespace:
    """``frsnet ARGV...`` in this process -> ``(returncode, stdout, stderr)``, like ``subprocess.run``."""
    from frsnet.cli.main import main

    out, err = io.StringIO(), io.StringIO()
    with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
        rc = main([str(a) for a in argv])
    return SimpleNamespace(returncode=rc, stdout=out.getvalue(), stderr=err.getvalue())
