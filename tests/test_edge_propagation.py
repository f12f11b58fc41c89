"""Edge propagation on the full-resolution images (frsnet/models/edge_propagation.py) against explicit loops."""
from __future__ import annotations

import numpy as np
import pytest
import torch

import frsnet
from cli_helpers import check_full_size_pass_only, check_load_model_on_and_cli_off, spy_load_model, varied_tiny_net
from reference_helpers import sample_row
from frsnet.models.edge_propagation import (EdgePropagation, dilated_window, local_zscore, plane_residual,
                                            propagate_edges)
from frsnet.models.propagation import INVALID


def _zscore_loops(img, radius, eps):
    b, c, h, w = img.shape
    out = torch.zeros_like(img, dtype=torch.float64)
    for n in range(b):
        for ch in range(c):
            for y in range(h):
                for x in range(w):
                    patch = img[n, ch, max(y - radius, 0):y + radius + 1, max(x - radius, 0):x + radius + 1].double()
                    mu = patch.mean()
                    sd = ((patch - mu) ** 2).mean().sqrt()
                    out[n, ch, y, x] = (img[n, ch, y, x] - mu) / (sd + eps)
    return out


def _window_loops(disp, k, dil):
    b, _, h, w = disp.shape
    out = torch.zeros(b, k * k, h, w, dtype=disp.dtype)
    for n in range(b):
        for y in range(h):
            for x in range(w):
                i = 0
                for dy in range(-(k // 2), k // 2 + 1):
                    for dx in range(-(k // 2), k // 2 + 1):
                        yy, xx = min(max(y + dy * dil, 0), h - 1), min(max(x + dx * dil, 0), w - 1)
                        out[n, i, y, x] = disp[n, 0, yy, xx]
                        i += 1
    return out


def _propagate_loops(disp, left, right, k, dil, tau, box, radius, eps):
    """One iteration, pixel by pixel: the plane residual by least squares (numpy), the ZNCC-like
    scores by explicit sums over the box."""
    b, _, h, w = disp.shape
    fl, fr = _zscore_loops(left, radius, eps), _zscore_loops(right, radius, eps)
    win = _window_loops(disp.double(), k, dil)
    cand = torch.cat([disp.double(), win], 1)
    offs = [(dy * dil, dx * dil) for dy in range(-(k // 2), k // 2 + 1) for dx in range(-(k // 2), k // 2 + 1)]
    a = np.array([[1.0, dx, dy] for dy, dx in offs])
    nc = cand.shape[1]
    corr = torch.zeros(b, nc, h, w, dtype=torch.float64)
    for n in range(b):
        for i in range(nc):
            for y in range(h):
                for x in range(w):
                    r = sample_row(fr[n, :, y], x - float(cand[n, i, y, x]))
                    corr[n, i, y, x] = 0.0 if r is None else float((fl[n, :, y, x] * r).mean())
    out = disp.double().clone()
    rad = box // 2
    for n in range(b):
        for y in range(h):
            for x in range(w):
                vals = win[n, :, y, x].numpy()
                coef, *_ = np.linalg.lstsq(a, vals, rcond=None)
                if np.abs(vals - a @ coef).max() <= tau:
                    continue
                scores = []
                for i in range(nc):
                    xm = x - float(cand[n, i, y, x])
                    if xm < 0 or xm > w - 1:
                        scores.append(INVALID)
                        continue
                    ys = range(max(y - rad, 0), min(y + rad + 1, h))
                    xs = range(max(x - rad, 0), min(x + rad + 1, w))
                    s = [float(corr[n, i, yy, xx]) for yy in ys for xx in xs]
                    scores.append(sum(s) / len(s))
                best = max(range(nc), key=lambda i: (scores[i], -i))  # the first of equal maxima
                out[n, 0, y, x] = cand[n, best, y, x]
    return out


@pytest.mark.parametrize("radius", [1, 2])
def test_local_zscore_matches_loops(radius):
    torch.manual_seed(radius)
    img = torch.rand(2, 3, 7, 9)
    torch.testing.assert_close(local_zscore(img.double(), radius, 0.02), _zscore_loops(img, radius, 0.02))


@pytest.mark.parametrize("k,dil", [(3, 1), (5, 2), (3, 3)])
def test_dilated_window_matches_loops(k, dil):
    torch.manual_seed(k + dil)
    disp = torch.rand(2, 1, 6, 8) * 9
    torch.testing.assert_close(dilated_window(disp, k, dil), _window_loops(disp, k, dil))


@pytest.mark.parametrize("k,dil", [(3, 1), (5, 2)])
def test_plane_residual_matches_least_squares_and_ignores_planes(k, dil):
    torch.manual_seed(k)
    disp = torch.randn(1, 1, 7, 9, dtype=torch.float64) * 3
    win = _window_loops(disp, k, dil)
    offs = [(dy * dil, dx * dil) for dy in range(-(k // 2), k // 2 + 1) for dx in range(-(k // 2), k // 2 + 1)]
    a = np.array([[1.0, dx, dy] for dy, dx in offs])
    got = plane_residual(disp, k, dil)
    for y in range(7):
        for x in range(9):
            v = win[0, :, y, x].numpy()
            coef, *_ = np.linalg.lstsq(a, v, rcond=None)
            assert float(got[0, 0, y, x]) == pytest.approx(float(np.abs(v - a @ coef).max()))
    # a slanted plane (a road: disparity grows by 0.8 px per row) has no residual, however steep
    ys, xs = torch.meshgrid(torch.arange(20.0), torch.arange(30.0), indexing="ij")
    road = (40 + 0.8 * ys + 0.1 * xs).view(1, 1, 20, 30)
    res = plane_residual(road, 5, 3)[..., 6:-6, 6:-6]  # away from the replicated borders
    assert float(res.max()) < 1e-4


@pytest.mark.parametrize("seed", [0, 1])
def test_propagate_edges_matches_loops(seed):
    torch.manual_seed(seed)
    disp = torch.rand(1, 1, 8, 12) * 4
    disp[..., 6:] += 3.0  # an edge, so some pixels are active
    left, right = torch.rand(1, 3, 8, 12), torch.rand(1, 3, 8, 12)
    got = propagate_edges(disp, left, right, k=3, dilation=2, tau=0.5, box=3, radius=1, eps=0.05, iters=1)
    ref = _propagate_loops(disp, left, right, 3, 2, 0.5, 3, 1, 0.05)
    torch.testing.assert_close(got.double(), ref)
    assert (got != disp).any()  # the test exercises the choice


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_sparse_equals_dense(seed):
    torch.manual_seed(seed)
    disp = torch.rand(2, 1, 16, 24) * 6
    left, right = torch.rand(2, 3, 16, 24), torch.rand(2, 3, 16, 24)
    a = propagate_edges(disp, left, right, k=5, dilation=2, tau=1.0, box=5, iters=2, sparse=True)
    b = propagate_edges(disp, left, right, k=5, dilation=2, tau=1.0, box=5, iters=2, sparse=False)
    torch.testing.assert_close(a, b)


def test_recovers_a_blurred_depth_edge():
    """A textured pair with a step edge; the map blurred across it (as the network leaves it): the
    propagation gives the blurred pixels their true side's value back (a 6 px ramp: all of them; the
    window reaches 6 px either side, so wider ramps recover partly: 8 px, about 2/3 of them)."""
    rng = np.random.default_rng(0)
    h, w = 24, 96
    tex = torch.from_numpy(rng.random((1, 3, h, w + 40))).float()
    true = torch.full((1, 1, h, w), 6.0)
    true[..., 48:] = 18.0
    # left pixel x shows the texture at x + 20 - d: the right view shows it at x + 20
    xs = torch.arange(w).float()
    left = torch.stack([torch.from_numpy(np.stack([np.interp((xs + 20 - true[0, 0, y]).numpy(), np.arange(w + 40),
                                                             tex[0, c, y].numpy()) for y in range(h)]))
                        for c in range(3)])[None].float()
    right = tex[..., 20:20 + w]
    blur = true.clone()
    for i, x in enumerate(range(45, 51)):
        blur[..., x] = 6.0 + 12.0 * (i + 0.5) / 6  # a 6 px ramp between the two sides
    got = propagate_edges(blur, left, right)
    zone = slice(45, 51)
    before = (blur - true).abs()[..., 4:-4, zone]
    after = (got - true).abs()[..., 4:-4, zone]
    assert float((before > 1).float().mean()) > 0.6
    assert float((after > 1).float().mean()) < 0.05


def test_gradient_flows_to_the_chosen_values():
    torch.manual_seed(1)
    disp = torch.rand(1, 1, 6, 8, dtype=torch.float64) * 3
    disp[..., 4:] += 4
    disp.requires_grad_()
    left, right = torch.rand(1, 3, 6, 8, dtype=torch.float64), torch.rand(1, 3, 6, 8, dtype=torch.float64)
    torch.autograd.gradcheck(lambda d: propagate_edges(d, left, right, 3, 1, 0.5, 3, 1, 0.05, 1), (disp,),
                             eps=1e-7, atol=1e-5)


def test_module_checks_its_arguments():
    with pytest.raises(ValueError, match="odd"):
        EdgePropagation(k=4)
    with pytest.raises(ValueError, match="tau"):
        EdgePropagation(tau=-1)
    with pytest.raises(ValueError, match="iters"):
        EdgePropagation(iters=0)


def test_frsnet_applies_it_in_eval_only_and_not_to_the_seed_pass():
    torch.manual_seed(0)
    left, right = torch.rand(1, 3, 96, 96), torch.rand(1, 3, 96, 96)
    net = varied_tiny_net(5.0)
    with torch.no_grad():
        plain = net(left, right)
        edges = net.edge_propagation = EdgePropagation(tau=0.0)
        got = net(left, right)
        # the network hands the propagation its [0, 1] views back from its normalised ones
        back = [(x - net.mean) / net.std * net.std + net.mean for x in (left, right)]
        want = propagate_edges(plain, *back, tau=0.0)
        torch.testing.assert_close(got, want)
        assert (got != plain).any()
    check_full_size_pass_only(net, "edge_propagation", left, right)
    assert not any(p.requires_grad for p in edges.parameters())


def test_load_model_turns_it_on_and_the_cli_off(tmp_path, capsys, monkeypatch):
    check_load_model_on_and_cli_off(tmp_path, capsys, monkeypatch, "edge_propagation", EdgePropagation, "edges", "--no-edges")


def test_onnx_module_equals_torch(tmp_path):
    """The module traced on its dense path (as ``frsnet export`` does), at two sizes (dynamic), against
    the sparse torch path on inputs where it changes many pixels."""
    import warnings

    import onnxruntime as ort

    from frsnet.deploy.onnx_export import OPSET

    path = tmp_path / "e.onnx"
    torch.manual_seed(0)
    ex = (torch.rand(1, 1, 12, 16) * 6, torch.rand(1, 3, 12, 16), torch.rand(1, 3, 12, 16))
    axes = {n: {2: "H", 3: "W"} for n in ("disp", "left", "right")}
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # the TorchScript exporter's deprecation and tracer notes
        torch.onnx.export(EdgePropagation(k=3, dilation=2, tau=0.5, sparse=False).eval(), ex, str(path),
                          dynamo=False, opset_version=OPSET, input_names=["disp", "left", "right"],
                          output_names=["out"], dynamic_axes=axes)
    sess = ort.InferenceSession(str(path), providers=["CPUExecutionProvider"])
    for h, w in [(12, 16), (19, 27)]:
        disp, left, right = torch.rand(1, 1, h, w) * 6, torch.rand(1, 3, h, w), torch.rand(1, 3, h, w)
        want = propagate_edges(disp, left, right, k=3, dilation=2, tau=0.5)
        got = sess.run(None, {"disp": disp.numpy(), "left": left.numpy(), "right": right.numpy()})[0]
        assert (want != disp).float().mean() > 0.2
        torch.testing.assert_close(torch.from_numpy(got), want, atol=1e-4, rtol=1e-4)


def test_export_leaves_it_out_unless_asked(tmp_path, capsys, monkeypatch):
    from frsnet.cli.main import main

    calls = spy_load_model(monkeypatch)
    for extra in ([], ["--edges"]):
        rc = main(["export", "--model", "frsnet_aa_fast_tiny", "--weights", "none", "-o", str(tmp_path / "m.onnx"),
                   "--passes", "1", *extra])
        assert rc == 0, capsys.readouterr().err
    assert [c.get("edges", True) for c in calls] == [False, True]
