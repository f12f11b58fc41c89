"""Run ``frsnet`` subcommands in this process (no interpreter start-up per call), and the helpers the
tests of FRSNet's final steps share.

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


def varied_tiny_net(bias: float):
    """``frsnet_aa_fast_tiny`` in eval mode, random weights, whose map varies (the heads start at a zero
    residual: their last convolutions get large weights) around ``bias`` px (the refinement's output)."""
    import torch

    import frsnet

    net = frsnet.create_model("frsnet_aa_fast_tiny").eval()
    with torch.no_grad():
        net.refinement.stages[-1].final.bias.add_(bias)
        for head in net.heads.values():
            for conv in head.final:
                conv.weight.normal_(0, 50.0)
    return net


def check_load_model_on_and_cli_off(tmp_path, capsys, monkeypatch, attr: str, cls: type, keyword: str,
                                    flag: str) -> None:
    """``load_model`` gives the tiny FRSNet a ``cls`` as ``attr`` and ``keyword=False`` none; ``frsnet
    predict FLAG`` asks ``load_model`` for ``{keyword: False}`` and nothing else."""
    import frsnet.api
    from frsnet.cli.main import main

    assert isinstance(getattr(frsnet.api.load_model("frsnet_aa_fast_tiny", None), attr), cls)
    assert getattr(frsnet.api.load_model("frsnet_aa_fast_tiny", None, **{keyword: False}), attr) is None
    calls = spy_load_model(monkeypatch)
    left, right = write_pair(tmp_path)
    rc = main(["predict", left, right, "-o", str(tmp_path / "out"), flag, "--weights", "none"])
    assert rc == 0, capsys.readouterr().err
    assert calls == [{keyword: False}]


def check_full_size_pass_only(net, attr: str, left, right) -> None:
    """``net.<attr>`` (a final step, set already) runs once in two passes, on the full-size map only (not
    the half-size seed pass), is restored after the seed pass, and training returns the network's own
    list of predictions."""
    import torch

    from frsnet.api import with_passes

    step = getattr(net, attr)
    calls = []
    handle = step.register_forward_hook(lambda m, i, o: calls.append(tuple(o.shape)))
    with torch.no_grad():
        with_passes(net, 2)(left, right)
    handle.remove()
    assert calls == [(1, 1, *left.shape[-2:])]  # the full-size pass only, not the half-size seed
    assert getattr(net, attr) is step  # restored after the seed pass
    net.train()
    assert isinstance(net(left.repeat(2, 1, 1, 1), right.repeat(2, 1, 1, 1)), list)  # training: no final step
