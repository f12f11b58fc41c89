"""Left-right check at inference (frsnet/models/left_right.py) against per-row loops and its composition."""
from __future__ import annotations

import math

import numpy as np
import pytest
import torch

import frsnet
from cli_helpers import run_inprocess, spy_load_model, varied_tiny_net, write_pair
from frsnet.models.confidence import WithConfidence, lr_difference, right_disparity
from frsnet.models.left_right import MAX_DIFF_PX, LeftRightCheck, find_frsnet, lr_fill, lr_weight
from frsnet.models.passes import without_postprocessing


def _net(bias):
    """The varied tiny FRSNet with the three final steps on, as load_model gives them."""
    from frsnet.api import set_final_steps

    return set_final_steps(varied_tiny_net(bias))


def _maps(seed, h=6, w=24):
    g = torch.Generator().manual_seed(seed)
    dl = torch.rand(1, 1, h, w, generator=g, dtype=torch.float64) * 8
    dr = dl + (torch.rand(1, 1, h, w, generator=g, dtype=torch.float64) < 0.3) * torch.rand(
        1, 1, h, w, generator=g, dtype=torch.float64) * 10  # about 30 % disagree by up to 10 px
    return dl, dr


def _fill_loops(dl, diff, margin, tol, dilation):
    """Per row: the border band (left of the first x with x − d ≥ margin) takes d there; then each pixel
    within ``dilation`` of one with diff > tol takes the smaller of the nearest unmasked values."""
    d = dl.clone()
    _, _, h, w = d.shape
    for y in range(h):
        x0 = next((x for x in range(w) if x - float(dl[0, 0, y, x]) >= margin), None)
        if x0 is not None:
            for x in range(x0):
                d[0, 0, y, x] = dl[0, 0, y, x0]
        bad = [float(diff[0, 0, y, x]) > tol for x in range(w)]
        mask = [any(bad[j] for j in range(max(0, x - dilation), min(w, x + dilation + 1))) for x in range(w)]
        row = d[0, 0, y].clone()
        for x in range(w):
            if not mask[x]:
                continue
            cands = [float(row[j]) for j in range(x - 1, -1, -1) if not mask[j]][:1]
            cands += [float(row[j]) for j in range(x + 1, w) if not mask[j]][:1]
            if cands:
                d[0, 0, y, x] = min(cands)
    return d


@pytest.mark.parametrize("tol,dilation", [(3.0, 1), (1.0, 0), (5.0, 2)])
def test_fill_matches_loops(tol, dilation):
    for seed in range(3):
        dl, dr = _maps(seed)
        diff, _ = lr_difference(dl, dr)
        got = lr_fill(dl, dr, margin=4.0, tol=tol, dilation=dilation)
        torch.testing.assert_close(got, _fill_loops(dl, diff, 4.0, tol, dilation))


def test_weight_is_the_capped_exponential():
    dl, dr = _maps(5)
    diff, inside = lr_difference(dl, dr)
    w = lr_weight(dl, dr, scale=8.0)
    for y, x in [(0, 0), (2, 7), (5, 23), (3, 12)]:
        want = math.exp(-min(float(diff[0, 0, y, x]), MAX_DIFF_PX) / 8.0)
        assert float(w[0, 0, y, x]) == pytest.approx(want, rel=1e-5)  # lr_difference runs in float32
    assert torch.allclose(w[~inside], torch.tensor(math.exp(-MAX_DIFF_PX / 8.0)))  # a match off the image: the floor
    assert float(w.max()) <= 1 and float(w.min()) > 0


def test_steps_switched_off_come_back_even_on_error():
    net = _net(3.0)
    fill, median = net.occlusion_fill, net.guided_median
    assert fill is not None and median is not None
    with pytest.raises(RuntimeError):
        with without_postprocessing(net, ("occlusion_fill", "guided_median")):
            assert net.occlusion_fill is None and net.guided_median is None
            raise RuntimeError
    assert net.occlusion_fill is fill and net.guided_median is median


def test_check_is_the_documented_composition():
    """Both views with the fill and median off, then the left-right fill and the weighted median,
    with the wrapped FRSNet's own settings; its steps are back on afterwards."""
    from frsnet.api import with_passes

    net = _net(4.0)
    two = with_passes(net, 2)
    assert find_frsnet(two) is net
    g = torch.Generator().manual_seed(0)
    left, right = torch.rand(1, 3, 48, 96, generator=g), torch.rand(1, 3, 48, 96, generator=g)
    with torch.no_grad():
        got, seed, got_right = LeftRightCheck(two, tol=2.0, scale=5.0).forward_all(left, right)
        fill, median = net.occlusion_fill, net.guided_median
        net.occlusion_fill = net.guided_median = None
        dl, want_seed = two.forward_with_seed(left, right)
        dr = right_disparity(two, left, right)
        net.occlusion_fill, net.guided_median = fill, median
        want = lr_fill(dl, dr, fill.margin, 2.0, fill.dilation)
        want = median(want, left, neighbour_weight=lr_weight(want, dr, 5.0))
    torch.testing.assert_close(got, want)
    torch.testing.assert_close(got_right, dr)
    torch.testing.assert_close(seed, want_seed)
    assert net.occlusion_fill is fill and net.guided_median is median
    assert not torch.equal(got, dl)  # the steps did something on this map


def test_steps_off_in_the_model_stay_off():
    net = _net(4.0)
    net.occlusion_fill = net.guided_median = None
    left, right = torch.rand(1, 3, 48, 96), torch.rand(1, 3, 48, 96)
    with torch.no_grad():
        torch.testing.assert_close(LeftRightCheck(net)(left, right), net(left, right))


def test_a_model_without_final_steps_returns_its_map_and_the_right_one():
    class Shift(torch.nn.Module):
        calls = 0

        def forward(self, left, right):
            Shift.calls += 1
            return left[:, :1] * 10

    left, right = torch.rand(1, 3, 8, 16), torch.rand(1, 3, 8, 16)
    disp, seed, dr = LeftRightCheck(Shift()).forward_all(left, right)
    torch.testing.assert_close(disp, left[:, :1] * 10)
    torch.testing.assert_close(dr, right[:, :1] * 10)
    assert seed is None and Shift.calls == 2
    with pytest.raises(ValueError, match="tol > 0"):
        LeftRightCheck(Shift(), tol=0)


def test_confidence_reuses_the_checked_views():
    """WithConfidence(lr_check=True) wraps the model in the check and takes the right view from it:
    two predictions per pair, not three; its disparity is the checked one."""
    net = _net(4.0)
    calls = []
    net.register_forward_hook(lambda *a: calls.append(1))
    left, right = torch.rand(1, 3, 48, 96), torch.rand(1, 3, 48, 96)
    with torch.no_grad():
        model = WithConfidence(net, lr_check=True)
        assert isinstance(model.model, LeftRightCheck)
        disp, conf, terms = model(left, right, cues=True)
        assert len(calls) == 2 and "left_right" in terms
        torch.testing.assert_close(disp, LeftRightCheck(net)(left, right))
        assert WithConfidence(LeftRightCheck(net)).lr_check  # a check given already implies it


def test_api_and_cli(tmp_path, monkeypatch):
    """``frsnet.predict(lr_check=True)`` and ``frsnet predict --lr-check`` alone run the check."""
    net = _net(3.0)
    rng = np.random.default_rng(0)
    img = rng.random((48, 96, 3)).astype(np.float32)
    right = np.roll(img, -3, axis=1)
    got = frsnet.predict(img, right, model=net, lr_check=True, passes=1)
    with torch.no_grad():
        t = lambda a: torch.from_numpy(a).permute(2, 0, 1)[None]  # noqa: E731
        want = LeftRightCheck(net)(t(img), t(right))[0, 0].numpy()
    np.testing.assert_allclose(got, want, atol=1e-5)
    spy_load_model(monkeypatch)
    lp, rp = write_pair(tmp_path)
    seen = []
    real = LeftRightCheck.forward_all
    monkeypatch.setattr(LeftRightCheck, "forward_all", lambda self, l, r: seen.append(1) or real(self, l, r))
    r = run_inprocess("predict", lp, rp, "-o", tmp_path / "out", "--lr-check", "--weights", "none")
    assert r.returncode == 0, r.stderr
    assert seen and (tmp_path / "out" / "l_disp.pfm").exists()
