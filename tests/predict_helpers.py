"""What the ``frsnet predict`` tests share: a constant stand-in network and the fixture that puts it
behind ``frsnet.api.load_model``, a random pair on disk, the in-process CLI call, a tiny FRSNet that
records what each of its calls was given, and a stand-in FRSNet that records the passes run on it."""
from pathlib import Path

import numpy as np
import pytest
import torch
from PIL import Image
from torch import nn

import frsnet.api
from frsnet.cli.main import main

SRC = Path(__file__).resolve().parents[1] / "src"


class ConstModel(nn.Module):
    """Stand-in network: ``value`` px everywhere, records the resolution it ran at."""

    def __init__(self, value=4.0):
        super().__init__()
        self.value = value
        self.w = nn.Parameter(torch.ones(()))
        self.seen = []

    def forward(self, left, right):
        self.seen.append(tuple(left.shape[-2:]))
        return self.w * torch.full((left.shape[0], 1, *left.shape[-2:]), self.value)


@pytest.fixture
def fake_model(monkeypatch):
    m = ConstModel()
    monkeypatch.setattr(frsnet.api, "load_model", lambda model, weights, device: m.eval())
    return m


def make_pair(d: Path, name: str, h=40, w=60, ext="png"):
    d.mkdir(parents=True, exist_ok=True)
    rng = np.random.default_rng()
    img = rng.integers(0, 256, (h, w, 3), dtype=np.uint8)
    lp, rp = d / f"{name}_l.{ext}", d / f"{name}_r.{ext}"
    Image.fromarray(img).save(lp)
    Image.fromarray(np.roll(img, -3, axis=1)).save(rp)
    return lp, rp


def nothing_written(out: Path) -> bool:
    return not out.exists() or list(out.iterdir()) == []


def run_cli(args, capsys):
    rc = main(["predict", *map(str, args)])
    cap = capsys.readouterr()
    return rc, cap.out, cap.err


def recording_net(monkeypatch):
    """``frsnet_aa_fast_tiny`` that records ``(input size, init_scale)`` per call, what ``load_model`` returns."""
    net = frsnet.create_model("frsnet_aa_fast_tiny").eval()
    calls = []
    orig = net.forward

    def forward(left, right, init_disp=None, init_scale=None):
        calls.append((tuple(left.shape[-2:]), init_scale))
        return orig(left, right, init_disp=init_disp, init_scale=init_scale)

    net.forward = forward
    monkeypatch.setattr(frsnet.api, "load_model", lambda model, weights, device: net)
    return net, calls


class PassRecorder(nn.Module):
    """Stand-in FRSNet with FRSNet-AA's scales: records each call's (input size, seeded?); from zero it
    returns 1 px, seeded the seed + 1 px."""

    pad_multiple = 8
    max_disparity = 100.0
    scales = (24, 12, 6, 3)

    def __init__(self):
        super().__init__()
        self.calls = []

    def reach(self, init_scale=None):
        return (-1.0, 1.0)

    def forward(self, left, right, init_disp=None, init_scale=None):
        self.calls.append((tuple(left.shape[-2:]), init_disp is not None))
        b, _, h, w = left.shape
        return torch.ones(b, 1, h, w) if init_disp is None else init_disp + 1.0
