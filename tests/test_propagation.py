"""Candidate propagation between iCFR scales (frsnet/models/propagation.py) against explicit loops."""
from __future__ import annotations

import pytest
import torch

import frsnet
from cli_helpers import spy_load_model, write_pair
from reference_helpers import sample_row
from frsnet.models.propagation import (INVALID, Propagation, match_scores, match_scores_at, propagate,
                                       window_candidates)
from frsnet.models.refinement import upsample_disparity


def _candidates_loops(disp, size, k):
    b, _, h, w = disp.shape
    H, W = size
    f = W / w
    up = upsample_disparity(disp, size)
    out = torch.zeros(b, 1 + k * k, H, W, dtype=disp.dtype)
    for n in range(b):
        for y in range(H):
            for x in range(W):
                out[n, 0, y, x] = up[n, 0, y, x]
                cy, cx = min(int(y * h / H), h - 1), min(int(x * w / W), w - 1)  # nearest coarse cell
                i = 1
                for dy in range(-(k // 2), k // 2 + 1):
                    for dx in range(-(k // 2), k // 2 + 1):
                        yy, xx = min(max(cy + dy, 0), h - 1), min(max(cx + dx, 0), w - 1)
                        out[n, i, y, x] = disp[n, 0, yy, xx] * f
                        i += 1
    return out


def _scores_loops(left, right, cand, box):
    b, c, h, w = left.shape
    corr = torch.zeros(b, cand.shape[1], h, w, dtype=torch.float64)
    ok = torch.zeros_like(corr, dtype=torch.bool)
    for n in range(b):
        for i in range(cand.shape[1]):
            for y in range(h):
                for x in range(w):
                    r = sample_row(right[n, :, y].double(), x - float(cand[n, i, y, x]))
                    if r is not None:
                        corr[n, i, y, x] = (left[n, :, y, x].double() * r).mean()
                        ok[n, i, y, x] = True
                    # outside: the warp's zeros (the box mean counts them as 0, like the layer)
    out = torch.zeros_like(corr)
    rad = box // 2
    for n in range(b):
        for i in range(cand.shape[1]):
            for y in range(h):
                for x in range(w):
                    ys = range(max(y - rad, 0), min(y + rad + 1, h))
                    xs = range(max(x - rad, 0), min(x + rad + 1, w))
                    vals = [corr[n, i, yy, xx] for yy in ys for xx in xs]
                    out[n, i, y, x] = sum(vals) / len(vals) if ok[n, i, y, x] else INVALID
    return out


@pytest.mark.parametrize("k", [1, 3, 5])
def test_window_candidates_match_loops(k):
    torch.manual_seed(k)
    disp = torch.rand(2, 1, 3, 4) * 5
    got = window_candidates(disp, (6, 8), k)
    ref = _candidates_loops(disp, (6, 8), k)
    torch.testing.assert_close(got, ref)


@pytest.mark.parametrize("box", [1, 3])
def test_match_scores_match_loops(box):
    torch.manual_seed(box)
    left, right = torch.randn(1, 3, 4, 7), torch.randn(1, 3, 4, 7)
    cand = torch.rand(1, 3, 4, 7) * 4 - 0.5  # some matches leave the image
    got = match_scores(left, right, cand, box)
    ref = _scores_loops(left, right, cand, box)
    torch.testing.assert_close(got.double(), ref, atol=1e-5, rtol=1e-5)


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_propagate_matches_loops(seed):
    torch.manual_seed(seed)
    disp = torch.rand(1, 1, 3, 5) * 3
    left, right = torch.randn(1, 4, 6, 10), torch.randn(1, 4, 6, 10)
    k, tau, box = 3, 1.0, 3
    got = propagate(disp, left, right, k, tau, box)
    cand = _candidates_loops(disp, (6, 10), k)
    scores = _scores_loops(left, right, cand, box)
    ref = torch.zeros(1, 1, 6, 10)
    for y in range(6):
        for x in range(10):
            window = cand[0, 1:, y, x]
            if float(window.max() - window.min()) > tau:
                best = max(range(cand.shape[1]), key=lambda i: (float(scores[0, i, y, x]), -i))
                ref[0, 0, y, x] = cand[0, best, y, x]
            else:
                ref[0, 0, y, x] = cand[0, 0, y, x]
    torch.testing.assert_close(got, ref)
    assert (got != cand[:, :1]).any()  # the test exercises the choice


def test_propagate_recovers_an_edge():
    """A step edge blurred by the coarse grid: propagation gives the fine pixels the true side's value,
    bilinear up-sampling invents values between the two."""
    torch.manual_seed(0)
    h, w, c = 8, 48, 16
    right = torch.randn(1, c, h, w)
    true = torch.full((1, 1, h, w), 4.0)
    true[..., 24:] = 12.0  # fine-scale disparity, px
    xs = torch.arange(w).view(1, 1, 1, w).float() - true
    from frsnet.ops.warp import warp

    left, _ = warp(right, true)  # left features = right ones at x - d: exact matches
    coarse = torch.nn.functional.avg_pool2d(true, 2) / 2  # 2 | 6 px at half resolution
    coarse[..., 11], coarse[..., 12] = 3.0, 5.0  # blurred across the edge, as a coarse head leaves it
    bil = upsample_disparity(coarse, (h, w))
    got = propagate(coarse, left, right, k=5, tau=2.0, box=3)
    inside = (xs >= 0) & (torch.arange(w).view(1, 1, 1, w) >= 8)
    assert (got - true).abs()[inside].mean() < (bil - true).abs()[inside].mean() / 4


def test_gradient_flows_to_the_chosen_values():
    torch.manual_seed(1)
    disp = (torch.rand(1, 1, 3, 4, dtype=torch.float64) * 3).requires_grad_()
    left, right = torch.randn(1, 2, 6, 8, dtype=torch.float64), torch.randn(1, 2, 6, 8, dtype=torch.float64)
    # the choice is piecewise constant in disp: away from ties the map is linear in disp
    torch.autograd.gradcheck(lambda d: propagate(d, left, right, 3, 0.5, 3), (disp,), eps=1e-7, atol=1e-5)


def test_module_checks_its_arguments():
    with pytest.raises(ValueError, match="odd"):
        Propagation(k=4)
    with pytest.raises(ValueError, match="tau"):
        Propagation(tau=-1)


def test_frsnet_with_propagation():
    torch.manual_seed(0)
    left, right = torch.rand(1, 3, 96, 96), torch.rand(1, 3, 96, 96)
    plain = frsnet.create_model("frsnet_aa_fast_tiny").eval()
    prop = frsnet.create_model("frsnet_aa_fast_tiny", propagate=[6, 3]).eval()
    prop.load_state_dict(plain.state_dict())  # no parameters of its own: strict loading works
    assert sorted(prop.propagation) == ["3", "6"] and prop.config["propagate"] == [6, 3]
    with torch.no_grad():
        a, b = plain(left, right), prop(left, right)
        for m in prop.propagation.values():
            m.tau = 1e9  # never propagates: the bilinear network
        c = prop(left, right)
    assert b.shape == a.shape and torch.isfinite(b).all()
    torch.testing.assert_close(c, a)
    prop.train()
    preds = prop(left.repeat(2, 1, 1, 1), right.repeat(2, 1, 1, 1))
    preds[-1].disp.mean().backward()  # trains through it


def test_frsnet_propagation_rejects_bad_scales():
    with pytest.raises(ValueError, match="coarsest"):
        frsnet.create_model("frsnet_aa_fast_tiny", propagate=[24])
    with pytest.raises(ValueError, match="bilinear"):
        frsnet.create_model("frsnet_aa_fast_tiny", propagate=[6], upsample="guided")


def test_saved_weights_rebuild_with_propagation(tmp_path):
    from frsnet.weights_io import save_weights

    net = frsnet.create_model("frsnet_aa_fast_tiny", propagate=[3])
    path = tmp_path / "w.safetensors"
    save_weights(net, path)
    again = frsnet.create_model("frsnet_aa_fast_tiny", weights=str(path))
    assert again.propagation is not None and sorted(again.propagation) == ["3"]


def test_extremes_scores_only_the_window_ends():
    torch.manual_seed(3)
    disp = torch.rand(1, 1, 3, 5) * 3
    left, right = torch.randn(1, 4, 6, 10), torch.randn(1, 4, 6, 10)
    got = propagate(disp, left, right, 3, 0.5, 3, candidates="extremes")
    cand = _candidates_loops(disp, (6, 10), 3)
    three = torch.cat([cand[:, :1], cand[:, 1:].amin(1, keepdim=True), cand[:, 1:].amax(1, keepdim=True)], 1)
    scores = _scores_loops(left, right, three, 3)
    for y in range(6):
        for x in range(10):
            if float(three[0, 2, y, x] - three[0, 1, y, x]) > 0.5:
                best = max(range(3), key=lambda i: (float(scores[0, i, y, x]), -i))
                assert float(got[0, 0, y, x]) == pytest.approx(float(three[0, best, y, x]))
            else:
                assert float(got[0, 0, y, x]) == pytest.approx(float(three[0, 0, y, x]))
    with pytest.raises(ValueError, match="candidates"):
        Propagation(candidates="all")


def test_cli_propagate_flag(tmp_path, capsys, monkeypatch):
    import frsnet.api
    from frsnet.cli.main import main

    real = frsnet.api.load_model
    calls = spy_load_model(monkeypatch)
    left, right = write_pair(tmp_path)
    rc = main(["predict", left, right, "-o", str(tmp_path / "out"), "--propagate", "--weights", "none"])
    assert rc == 0, capsys.readouterr().err
    assert calls == [{"propagate": (6, 3)}]
    with pytest.raises(ValueError, match="propagation"):
        real("frsnet_ga_tiny", None, "cpu", propagate=(6, 3))


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_sparse_scores_equal_the_dense_ones(seed):
    torch.manual_seed(seed)
    b, c, h, w = 2, 5, 9, 13
    left, right = torch.randn(b, c, h, w), torch.randn(b, c, h, w)
    cand = torch.rand(b, 4, h, w) * 6 - 1  # some matches leave the image (both sides)
    active = torch.rand(b, 1, h, w) < 0.3
    for box in (1, 3, 5):
        dense = match_scores(left, right, cand, box)  # checked against loops above
        sparse = match_scores_at(left, right, cand, box, active)
        ref = dense.permute(0, 2, 3, 1).reshape(-1, 4)[active.flatten()]
        torch.testing.assert_close(sparse, ref, atol=1e-5, rtol=1e-5)


@pytest.mark.parametrize("candidates", ["window", "extremes"])
def test_sparse_propagate_equals_dense(candidates):
    torch.manual_seed(4)
    disp = torch.rand(2, 1, 6, 8) * 6
    left, right = torch.randn(2, 8, 12, 16), torch.randn(2, 8, 12, 16)
    a = propagate(disp, left, right, 5, 1.5, 3, candidates, sparse=True)
    d = propagate(disp, left, right, 5, 1.5, 3, candidates, sparse=False)
    torch.testing.assert_close(a, d)
    assert (a != upsample_disparity(disp, (12, 16))).any()
    none = propagate(disp, left, right, 5, 1e9, 3, candidates, sparse=True)  # nothing active
    torch.testing.assert_close(none, upsample_disparity(disp, (12, 16)))


def test_onnx_export_with_propagation(tmp_path):
    """The exported graph (dense scoring) equals torch (sparse scoring) at the traced size and another."""
    import torch.nn.functional as F

    from frsnet.api import with_passes
    from frsnet.deploy.onnx_export import export_onnx, size_multiple
    from frsnet.deploy.runtimes import OnnxStereo

    torch.manual_seed(0)
    m = frsnet.create_model("frsnet_aa_fast_tiny", propagate=[6, 3]).eval()
    with torch.no_grad():
        m.refinement.stages[-1].final.bias.add_(5.0)
        for head in m.heads.values():  # the heads start at a zero residual: make the maps vary
            for conv in head.final:
                conv.weight.normal_(0, 50.0)
    for p in m.propagation.values():
        p.tau = 0.0  # propagate wherever the maps vary at all
    path = tmp_path / "prop.onnx"
    export_onnx(m, path, passes=2)
    assert all(p.sparse for p in m.propagation.values())  # restored after the trace
    runner = OnnxStereo(path, "onnxruntime")
    mult = size_multiple(m, 2)
    net = with_passes(m, 2)
    for h, w in [(mult, 2 * mult), (150, 260)]:
        g = torch.Generator().manual_seed(h)
        left, right = torch.rand(1, 3, h, w, generator=g), torch.rand(1, 3, h, w, generator=g)
        ph, pw = (-h) % mult, (-w) % mult
        lp, rp = (F.pad(x, (0, pw, 0, ph), mode="replicate") for x in (left, right))
        with torch.no_grad():
            want = net(lp, rp)[..., :h, :w]
            for p in m.propagation.values():
                p.tau = 1e9
            plain = net(lp, rp)[..., :h, :w]
            for p in m.propagation.values():
                p.tau = 0.0
        assert (want - plain).abs().max() > 1e-3  # propagation changed the map (a little: random heads)
        # an argmax between near-equal scores may flip between runtimes: a few pixels by a few 1e-3 px
        diff = (runner(left, right) - want).abs()
        assert float(diff.mean()) < 1e-4 and float(diff.max()) < 0.05


def test_onnx_propagation_module_equals_torch(tmp_path):
    """The module alone, traced on the dense path, at two sizes (dynamic), against the sparse torch path
    on inputs where it changes most pixels."""
    import onnxruntime as ort

    from frsnet.deploy.onnx_export import OPSET

    class Wrap(torch.nn.Module):
        def __init__(self):
            super().__init__()
            self.p = Propagation(k=5, tau=1.0, box=3, sparse=False)

        def forward(self, disp, left, right):
            return self.p(disp, left, right)

    path = tmp_path / "p.onnx"
    torch.manual_seed(0)
    ex = (torch.rand(1, 1, 6, 8) * 6, torch.randn(1, 4, 12, 16), torch.randn(1, 4, 12, 16))
    axes = {"disp": {2: "h", 3: "w"}, "left": {2: "H", 3: "W"}, "right": {2: "H", 3: "W"}}
    import warnings

    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # the TorchScript exporter's deprecation and tracer notes
        torch.onnx.export(Wrap().eval(), ex, str(path), dynamo=False, opset_version=OPSET,
                          input_names=["disp", "left", "right"], output_names=["out"], dynamic_axes=axes)
    sess = ort.InferenceSession(str(path), providers=["CPUExecutionProvider"])
    for h, w in [(6, 8), (9, 13)]:
        disp, left, right = torch.rand(1, 1, h, w) * 6, torch.randn(1, 4, 2 * h, 2 * w), torch.randn(1, 4, 2 * h, 2 * w)
        want = propagate(disp, left, right, 5, 1.0, 3, sparse=True)
        got = sess.run(None, {"disp": disp.numpy(), "left": left.numpy(), "right": right.numpy()})[0]
        assert (want != upsample_disparity(disp, (2 * h, 2 * w))).float().mean() > 0.2
        torch.testing.assert_close(torch.from_numpy(got), want, atol=1e-4, rtol=1e-4)
