"""``frsnet predict --passes 1|2|3|auto``, ``--seed sgbm`` and ``--max-disp``: which network calls a
prediction makes (input size, seeded scale), in the CLI and in ``frsnet.predict``."""
import numpy as np
import pytest
import torch

import frsnet
import frsnet.api
from frsnet.io.pfm import read_pfm
from predict_helpers import ConstModel, make_pair, nothing_written, recording_net, run_cli

H, W = 100, 130  # a pair whose quarter (25 px) covers the coarsest iCFR scale (24 px): every pass runs


def test_two_passes_run_the_seeded_model(tmp_path, capsys, monkeypatch):
    """``--passes 2`` runs a half-size pass, then the full-size pass seeded at --init-scale."""
    net, calls = recording_net(monkeypatch)
    lp, rp = make_pair(tmp_path / "in", "p", H, W)
    out = tmp_path / "out"
    rc, so, se = run_cli([lp, rp, "-o", out, "--passes", 2, "--init-scale", 6], capsys)
    assert rc == 0, se
    # the first pass sees exactly half of the pair padded to twice the pad multiple (96 px here):
    # 100x130 -> 192x192 -> 96x192, what FRSNet would pad the 50x65 half to anyway
    m2 = 2 * net.pad_multiple
    assert calls == [((-(-H // m2) * m2 // 2, -(-W // m2) * m2 // 2), None), ((H, W), 6)]
    assert np.isfinite(read_pfm(out / "p_l_disp.pfm")).all()
    # a network that cannot be seeded gets a one-line error
    monkeypatch.setattr(frsnet.api, "load_model", lambda model, weights, device: ConstModel().eval())
    rc, so, se = run_cli([lp, rp, "-o", tmp_path / "out2", "--passes", 2], capsys)
    assert rc == 2 and se.count("\n") == 1 and "seeded iCFR" in se


def test_three_passes_run_two_at_half_size_then_the_full_one(tmp_path, capsys, monkeypatch):
    """``--passes 3``: quarter-size pass, the half-size pass seeded by it, the full-size pass seeded."""
    net, calls = recording_net(monkeypatch)
    lp, rp = make_pair(tmp_path / "in", "p", H, W)
    out = tmp_path / "out"
    rc, so, se = run_cli([lp, rp, "-o", out, "--passes", 3, "--init-scale", 6], capsys)
    assert rc == 0, se
    m4 = 4 * net.pad_multiple  # 100x130 -> 384x384 -> 192x192 (two passes there: 96x96, then 192x192)
    half = (-(-H // m4) * m4 // 2, -(-W // m4) * m4 // 2)
    assert calls == [((half[0] // 2, half[1] // 2), None), (half, 6), ((H, W), 6)]
    assert np.isfinite(read_pfm(out / "p_l_disp.pfm")).all()


def test_four_passes_run_three_at_half_size_then_the_full_one(tmp_path, capsys, monkeypatch):
    """``--passes 4``: an eighth-size pass from zero, then the quarter, half and full sizes, each seeded."""
    net, calls = recording_net(monkeypatch)
    lp, rp = make_pair(tmp_path / "in", "p", 2 * H, 2 * W)
    rc, so, se = run_cli([lp, rp, "-o", tmp_path / "out", "--passes", 4, "--init-scale", 6], capsys)
    assert rc == 0, se
    m = net.pad_multiple
    sizes = [(2 * H, 2 * W)]
    for k in (4 * m, 4 * m, 2 * m):  # each level padded to a multiple of k, then halved
        sizes.append(tuple(-(-v // k) * k // 2 for v in sizes[-1]))
    assert calls == [(sizes[3], None), (sizes[2], 6), (sizes[1], 6), (sizes[0], 6)]


def test_passes_value_outside_1_to_8_auto_is_a_usage_error(tmp_path, capsys):
    lp, rp = make_pair(tmp_path / "in", "p")
    rc, so, se = run_cli([lp, rp, "-o", tmp_path / "out", "--passes", 9], capsys)
    assert rc == 2 and se.count("\n") == 1 and "choose 1 ... 8 or auto" in se
    assert nothing_written(tmp_path / "out")


@pytest.mark.parametrize("first, seeded", [(10.0, False), (50.0, True)])
def test_auto_passes_let_the_half_size_pass_decide(tmp_path, capsys, monkeypatch, first, seeded):
    """``--passes auto``: the half-size pass runs; the full-size pass starts from zero where that
    pass (up-sampled: twice its values) stays within 64 px, else it is seeded."""
    net = frsnet.create_model("frsnet_aa_fast_tiny").eval()
    calls = []

    def forward(left, right, init_disp=None, init_scale=None):
        calls.append((tuple(left.shape[-2:]), init_scale))
        return torch.full((left.shape[0], 1, *left.shape[-2:]), first)  # px of the input it saw

    net.forward = forward
    monkeypatch.setattr(frsnet.api, "load_model", lambda model, weights, device: net)
    lp, rp = make_pair(tmp_path / "in", "p", H, W)
    rc, so, se = run_cli([lp, rp, "-o", tmp_path / "out", "--passes", "auto"], capsys)
    assert rc == 0, se
    m2 = 2 * net.pad_multiple
    assert len(calls) == 2 and calls[0] == ((-(-H // m2) * m2 // 2, -(-W // m2) * m2 // 2), None)
    assert calls[1][0] == (H, W) and (calls[1][1] is not None) == seeded


def test_sgbm_seed_starts_the_network_at_the_init_scale(tmp_path, capsys, monkeypatch):
    pytest.importorskip("cv2")
    net = frsnet.create_model("frsnet_aa_fast_tiny").eval()
    calls = []
    orig = net.forward

    def forward(left, right, init_disp=None, init_scale=None):
        calls.append((init_disp is not None, init_scale))
        return orig(left, right, init_disp=init_disp, init_scale=init_scale)

    net.forward = forward
    monkeypatch.setattr(frsnet.api, "load_model", lambda model, weights, device: net)
    lp, rp = make_pair(tmp_path / "in", "s")
    rc, so, se = run_cli([lp, rp, "-o", tmp_path / "out", "--seed", "sgbm", "--seed-max-disp", 16], capsys)
    assert rc == 0, se
    assert calls == [(True, net.scales[-2])]


@pytest.mark.parametrize("hint, extra, calls_expected", [("30", [], 1), ("120", [], 3), ("120", ["--passes", "1"], 1),
                                                         ("120", ["--passes", "2"], 2)])
def test_max_disp_hint_picks_the_passes(tmp_path, capsys, monkeypatch, hint, extra, calls_expected):
    net = frsnet.create_model("frsnet_aa_fast_tiny").eval()
    calls = []
    orig = net.forward

    def forward(left, right, init_disp=None, init_scale=None):
        calls.append(init_scale)
        return orig(left, right, init_disp=init_disp, init_scale=init_scale)

    net.forward = forward
    monkeypatch.setattr(frsnet.api, "load_model", lambda model, weights, device: net)
    lp, rp = make_pair(tmp_path / "in", "p", H, W)
    rc, so, se = run_cli([lp, rp, "-o", tmp_path / "out", "--max-disp", hint, *extra], capsys)
    assert rc == 0, se
    assert len(calls) == calls_expected  # one network call per pass (above 64 px: the default three)
    rc, so, se = run_cli([lp, rp, "-o", tmp_path / "bad", "--max-disp", "-4"], capsys)
    assert rc == 2 and "--max-disp" in se and se.count("\n") == 1


def test_api_max_disp_hint_matches_explicit_passes():
    net = frsnet.create_model("frsnet_aa_fast_tiny").eval()
    rng = np.random.default_rng(0)
    left = rng.integers(0, 256, (40, 60, 3), dtype=np.uint8)
    right = np.roll(left, -3, axis=1)
    for hint, passes in ((20.0, 1), (100.0, 2)):
        got = frsnet.predict(left, right, model=net, device="cpu", max_disp=hint)
        np.testing.assert_array_equal(got, frsnet.predict(left, right, model=net, device="cpu", passes=passes))
