"""Guided median (frsnet/models/guided_median.py) against per-pixel loops with an explicit sort."""
from __future__ import annotations

import math

import pytest
import torch

import frsnet
from cli_helpers import check_full_size_pass_only, check_load_model_on_and_cli_off, varied_tiny_net
from frsnet.models.guided_median import GuidedMedian, guided_median, weighted_median, window_weights


def _inputs(seed, h=9, w=13, c=3):
    g = torch.Generator().manual_seed(seed)
    return (torch.rand(1, 1, h, w, generator=g, dtype=torch.float64) * 40,
            torch.rand(1, c, h, w, generator=g, dtype=torch.float64))


def _loops(disp, image, radius, dilation, sc, ss, nw=None):
    """Per pixel: the window (edges replicated), its weights (times ``nw`` at the neighbour, if given),
    an explicit sort, the first value whose cumulative weight reaches half the total."""
    _, _, h, w = disp.shape
    out = torch.zeros_like(disp)
    for y in range(h):
        for x in range(w):
            pairs = []
            for dy in range(-radius, radius + 1):
                for dx in range(-radius, radius + 1):
                    yy = min(max(y + dy * dilation, 0), h - 1)
                    xx = min(max(x + dx * dilation, 0), w - 1)
                    colour = float(((image[0, :, yy, xx] - image[0, :, y, x]) ** 2).sum())
                    space = (dy * dilation) ** 2 + (dx * dilation) ** 2
                    wt = math.exp(-colour / (2 * sc * sc) - space / (2 * ss * ss))
                    if nw is not None:
                        wt *= float(nw[0, 0, yy, xx])
                    pairs.append((float(disp[0, 0, yy, xx]), wt))
            pairs.sort()
            total, acc = sum(p[1] for p in pairs), 0.0
            for v, wt in pairs:
                acc += wt
                if acc >= total / 2:
                    out[0, 0, y, x] = v
                    break
    return out


@pytest.mark.parametrize("radius,dilation", [(1, 1), (2, 1), (1, 3)])
def test_matches_loops(radius, dilation):
    for seed in range(2):
        disp, image = _inputs(seed)
        got = guided_median(disp, image, radius, dilation, 0.3, 4.0, precision=1e-9, strip=4)
        torch.testing.assert_close(got, _loops(disp, image, radius, dilation, 0.3, 4.0))


def test_neighbour_weights_match_loops():
    for seed in range(2):
        disp, image = _inputs(seed + 10)
        nw = torch.rand(disp.shape, generator=torch.Generator().manual_seed(seed), dtype=torch.float64) + 0.01
        got = guided_median(disp, image, 2, 1, 0.3, 4.0, precision=1e-9, strip=3, neighbour_weight=nw)
        torch.testing.assert_close(got, _loops(disp, image, 2, 1, 0.3, 4.0, nw))
        assert not torch.equal(got, guided_median(disp, image, 2, 1, 0.3, 4.0, precision=1e-9))
    with pytest.raises(ValueError, match="neighbour_weight"):
        guided_median(disp, image, neighbour_weight=nw[..., :-1])


def test_weights_match_loops():
    disp, image = _inputs(3, h=5, w=6)
    wts = window_weights(image, 1, 2, 0.2, 3.0)
    assert wts.shape == (9, 1, 1, 5, 6)
    y, x = 2, 1
    for k, (dy, dx) in enumerate((a, b) for a in (-2, 0, 2) for b in (-2, 0, 2)):
        yy, xx = min(max(y + dy, 0), 4), min(max(x + dx, 0), 5)
        want = math.exp(-float(((image[0, :, yy, xx] - image[0, :, y, x]) ** 2).sum()) / 0.08 - (dy * dy + dx * dx) / 18)
        assert float(wts[k, 0, 0, y, x]) == pytest.approx(want, rel=1e-9)


def test_weighted_median_within_precision_and_a_window_value():
    g = torch.Generator().manual_seed(5)
    vals = torch.rand(25, 400, generator=g, dtype=torch.float64) * 100
    wts = torch.rand(25, 400, generator=g, dtype=torch.float64) + 0.01
    exact = weighted_median(vals, wts, 1e-10)
    coarse = weighted_median(vals, wts, 0.5)
    assert ((coarse - exact).abs() <= 0.5 + 1e-9).all()
    assert (vals == coarse.unsqueeze(0)).any(0).all()  # always one of the window's own values


def test_strips_do_not_change_the_result():
    disp, image = _inputs(7, h=23, w=17)
    whole = guided_median(disp, image, 2, 2, 0.2, 5.0, precision=1e-9, strip=1000)
    for strip in (1, 3, 8):
        torch.testing.assert_close(guided_median(disp, image, 2, 2, 0.2, 5.0, precision=1e-9, strip=strip), whole)


def test_a_disparity_edge_moves_to_the_colour_edge():
    """Colour edge at column 20, the map's edge 2 px to its right (the foreground bled over): the
    median puts the disparity edge on the colour edge."""
    h, w = 12, 40
    image = torch.zeros(1, 3, h, w)
    image[..., 20:] = 1.0
    disp = torch.full((1, 1, h, w), 10.0)
    disp[..., 22:] = 30.0
    out = guided_median(disp, image)
    want = torch.full((1, 1, h, w), 10.0)
    want[..., 20:] = 30.0
    torch.testing.assert_close(out, want)
    flat = torch.full((1, 1, h, w), 7.5)
    torch.testing.assert_close(guided_median(flat, torch.rand(1, 3, h, w)), flat)  # a constant map stays


def test_gradient_flows_to_the_chosen_value():
    disp, image = _inputs(9, h=5, w=6)
    disp.requires_grad_(True)
    fn = lambda d: guided_median(d, image, 1, 1, 0.3, 3.0, precision=1e-12)  # noqa: E731
    assert torch.autograd.gradcheck(fn, (disp,), eps=1e-7, atol=1e-6)
    out = fn(disp)
    out.sum().backward()
    assert float(disp.grad.sum()) == pytest.approx(out.numel())  # each output is one input value


def test_rejects_bad_input():
    with pytest.raises(ValueError, match="radius"):
        GuidedMedian(radius=0)
    with pytest.raises(ValueError, match="sigma"):
        GuidedMedian(sigma_color=0)
    with pytest.raises(ValueError, match="one size"):
        guided_median(torch.rand(1, 1, 8, 8), torch.rand(1, 3, 8, 9))


def test_frsnet_applies_it_last_in_eval_and_not_to_the_seed_pass():
    from frsnet.models.occlusion_fill import OcclusionFill, fill_occlusions

    torch.manual_seed(0)
    left, right = torch.rand(1, 3, 96, 96), torch.rand(1, 3, 96, 96)
    net = varied_tiny_net(5.0)
    with torch.no_grad():
        plain = net(left, right)
        net.occlusion_fill, net.guided_median = OcclusionFill(), GuidedMedian()
        got = net(left, right)
        back = (left - net.mean) / net.std * net.std + net.mean  # the network's [0, 1] view of the input
        torch.testing.assert_close(got, guided_median(fill_occlusions(plain), back))
        assert (got != fill_occlusions(plain)).any()
    check_full_size_pass_only(net, "guided_median", left, right)


def test_load_model_turns_it_on_and_the_cli_off(tmp_path, capsys, monkeypatch):
    check_load_model_on_and_cli_off(tmp_path, capsys, monkeypatch, "guided_median", GuidedMedian, "median", "--no-median")


def test_onnx_export_leaves_it_to_torch(tmp_path):
    pytest.importorskip("onnxruntime")
    from frsnet.deploy.onnx_export import export_onnx
    from frsnet.deploy.runtimes import OnnxStereo

    net = frsnet.api.load_model("frsnet_aa_fast_tiny", None, edges=False, occlusions=False)
    med = net.guided_median
    path = tmp_path / "m.onnx"
    export_onnx(net, path, passes=1)
    assert net.guided_median is med
    torch.manual_seed(1)
    left, right = torch.rand(1, 3, 48, 96), torch.rand(1, 3, 48, 96)
    raw = OnnxStereo(path)(left, right)
    torch.testing.assert_close(OnnxStereo(path, guided_median=GuidedMedian())(left, right), guided_median(raw, left))
