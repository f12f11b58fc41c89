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


def spy_load_model(monkeypatch) -> list[dict]:
    """Replace ``frsnet.api.load_model`` by one that records the keywords of each call (returned list)
    and builds ``frsnet_aa_fast_tiny`` without weights with them: what the CLI asks of the model."""
    import frsnet.api

    calls: list[dict] = []
    real = frsnet.api.load_model

    def spy(model, weights, device, **kw):
        calls.append(dict(kw))
        return real("frsnet_aa_fast_tiny", None, device, **kw)

    monkeypatch.setattr(frsnet.api, "load_model", spy)
    return calls


def write_pair(folder) -> tuple[str, str]:
    """A small random-texture pair (48×64, the right view shifted by 2 px) as ``l.png``, ``r.png`` in ``folder``."""
    import numpy as np
    from PIL import Image

    img = np.random.default_rng(0).integers(0, 256, (48, 64, 3), dtype=np.uint8)
    Image.fromarray(img).save(folder / "l.png")
    Image.fromarray(np.roll(img, -2, axis=1)).save(folder / "r.png")
    return str(folder / "l.png"), str(folder / "r.png")
